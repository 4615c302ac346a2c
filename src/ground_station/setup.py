from glob import glob

from setuptools import find_packages, setup

package_name = 'ground_station'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        # the operator console's page (formation console serves it from here)
        ('share/' + package_name + '/console', sorted(glob('console/*.*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Formation ground station team',
    maintainer_email='formation@example.com',
    description='The formation ground station command line and tools',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'formation = ground_station.cli:main',
            'recorder = ground_station.recorder_node:main',
            'supervisor = ground_station.supervisor_node:main',
            'markers = ground_station.markers_node:main',
        ],
    },
)
