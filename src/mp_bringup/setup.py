"""Build script of the mp_bringup ament_python package."""

from setuptools import find_packages, setup

package_name = 'mp_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Marco Polo team',
    maintainer_email='marco-polo@example.com',
    description=(
        'Marco Polo bringup: the launcher, the in-process runner, the recorder, bag reading, '
        'run reports and the mission benchmark.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'marco_polo = mp_bringup.launcher:main',
            'recorder = mp_bringup.recorder_node:main',
            'bag_summary = mp_bringup.bag_summary:main',
            'bag_reindex = mp_bringup.bag_reindex:main',
            'mission_benchmark = mp_bringup.benchmark:main',
            'fault_relay = mp_bringup.fault_relay_node:main',
        ],
    },
)
