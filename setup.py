"""Package setup: an ament_python package, also pip-installable in editable mode."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'gear_kinematics'

# The venv install (make setup) sets GEAR_KINEMATICS_VENV_INSTALL=1 so that no console script
# named `node` lands in .venv/bin, where it would shadow Node.js. colcon builds install it in
# lib/gear_kinematics, where `ros2 run gear_kinematics node` looks.
console_scripts = ['gear-kinematics = gear_kinematics.cli.main:main']
if os.environ.get('GEAR_KINEMATICS_VENV_INSTALL') != '1':
    console_scripts.append('node = gear_kinematics.ros.node:main')
    console_scripts.append('managed_node = gear_kinematics.ros.managed:main')

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/msg_configs',
         glob('msg_configs/*.yaml') + glob('msg_configs/*.json')),
        ('share/' + PACKAGE + '/msg_configs/scenarios', glob('msg_configs/scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='gear_kinematics maintainers',
    maintainer_email='maintainers@gear-kinematics.invalid',
    description='Closed-form kinematics of a landing-gear retraction linkage as a ROS 2 node',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': console_scripts},
)
