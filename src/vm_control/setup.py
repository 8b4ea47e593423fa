from glob import glob

from setuptools import find_packages, setup

package_name = 'vm_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        # config/ is the repository's (a symlink here): scenarios, parameter files (robots: vm_description)
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/params', glob('config/params/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='vm developers',
    maintainer_email='vm@example.org',
    description='Virtual-mechanism dual-arm control.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'vm-sim = vm_control.tools.sim_cli:main',
            'vm-controller = vm_control.nodes.controller_node:main',
            'vm-launch = vm_control.tools.launcher:main',
            'vm-record = vm_control.nodes.recorder_node:main',
            'vm-play = vm_control.nodes.player:main',
            'vm-plot = vm_control.view.plots:main',
            'vm-viz = vm_control.nodes.viz_node:main',
        ],
    },
)
