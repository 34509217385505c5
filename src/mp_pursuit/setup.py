"""Build script of the mp_pursuit ament_python package."""

from setuptools import find_packages, setup

package_name = 'mp_pursuit'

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
        'Marco Polo pursuit: minimal-time interception and trajectory tracking for a '
        'unicycle, publishing cmd_vel.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pursuit = mp_pursuit.pursuit_node:main',
        ],
    },
)
