from glob import glob

from setuptools import find_packages, setup

package_name = 'lidar_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='gait-lidar maintainers',
    maintainer_email='gait-lidar@example.org',
    description='RPLIDAR serial driver (protocol core, emulator) and a ground...',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'rplidar_node = lidar_driver.rplidar.node:main',
            'rplidar_emulator = lidar_driver.rplidar.emulator.server:main',
            'sim_lidar = lidar_driver.sim.node:main',
            'sim_record = lidar_driver.sim.record:main',
            'replay = lidar_driver.recording.replay_node:main',
            'record = lidar_driver.recording.record_node:main',
        ],
    },
)
