from setuptools import find_packages, setup

package_name = 'rpt_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Formation ground station team',
    maintainer_email='formation@example.com',
    description='Robust Perfect Tracking outer loop per drone, with virtual-time actuator '
                'protection and frequency-response margins',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'rpt_controller = rpt_controller.rpt_controller_node:main',
            'team_controller = rpt_controller.team_controller_node:main',
            'rpt_margins = rpt_controller.margins_report:main',
        ],
    },
)
