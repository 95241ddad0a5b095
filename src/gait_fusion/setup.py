from glob import glob

from setuptools import find_packages, setup

package_name = 'gait_fusion'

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
    description='Fusion of leg observations from N LiDARs into leg trajectori...',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'gait_fusion_node = gait_fusion.ros.node:main',
            'gait_offline = gait_fusion.offline.gait_offline:main',
            'gait_graph = gait_fusion.graph.cli:main',
            'gait_echo = gait_fusion.ros.echo:main',
        ],
    },
)
