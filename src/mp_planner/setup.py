"""Build script of the mp_planner ament_python package."""

from setuptools import find_packages, setup

package_name = 'mp_planner'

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
        'Marco Polo planner: C-obstacles, C-targets, sweep-line cell decomposition, track '
        'coverage, rewards, A* channels and pursuer assignment.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner = mp_planner.planner_node:main',
            'place_sensors = mp_planner.place_cli:main',
        ],
    },
)
