from glob import glob

from setuptools import find_packages, setup

package_name = 'vm_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # config/ is the repository's (a symlink here): the robots' URDFs
        ('share/' + package_name + '/config/robots', glob('config/robots/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='vm developers',
    maintainer_email='vm@example.org',
    description='vm robot descriptions: URDFs, robot models and limits, the base circle.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
