from setuptools import find_packages, setup

package_name = 'vm_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='vm developers',
    maintainer_email='vm@example.org',
    description='vm interface layer: topic table, conversions, MCAP schemas.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
