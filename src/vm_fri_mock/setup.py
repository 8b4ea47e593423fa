from setuptools import find_packages, setup

package_name = 'vm_fri_mock'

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
    description='FRI 1.x codec, KRC mock, FRI bridge, mobile-base mock.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'vm-fri-mock = vm_fri_mock.krc_mock_node:main',
            'vm-fri-bridge = vm_fri_mock.fri_bridge_node:main',
            'vm-base-mock = vm_fri_mock.base_mock_node:main',
        ],
    },
)
