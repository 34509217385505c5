"""Build script of the mp_tracker ament_python package."""

from setuptools import find_packages, setup

package_name = 'mp_tracker'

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
        'Marco Polo tracker: track-before-detect association of disc-sensor detections '
        'into partially and fully observed tracks.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tracker = mp_tracker.tracker_node:main',
        ],
    },
)
