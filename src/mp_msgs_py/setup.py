"""Build script of the mp_msgs_py ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'mp_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed', 'scenarios/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', glob(package_name + '/scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Marco Polo team',
    maintainer_email='marco-polo@example.com',
    description=(
        'Marco Polo contract: topic names, frames, QoS profiles, codecs between plain '
        'domain types and standard ROS messages, and the scenario format.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'check_scenario = mp_msgs_py.check_scenario:main',
        ],
    },
)
