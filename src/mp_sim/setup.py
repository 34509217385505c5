"""Build script of the mp_sim ament_python package."""

from setuptools import find_packages, setup

package_name = 'mp_sim'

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
        'Marco Polo simulator: unicycle pursuers, straight-line evaders, disc sensors, '
        'captures and the simulation clock.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim = mp_sim.sim_node:main',
        ],
    },
)
