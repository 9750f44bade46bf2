"""Install exo_msgs_py with pip or colcon (ament_python)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'exo_msgs_py'


def _tree(folder: str) -> list:
    """Data files of one folder, installed under share/<package>/<folder> keeping sub-folders."""
    found = {}
    for path in glob(os.path.join(folder, '**', '*'), recursive=True):
        if os.path.isfile(path):
            found.setdefault(os.path.dirname(path), []).append(path)
    return [(os.path.join('share', package_name, d), sorted(f)) for d, f in sorted(found.items())]


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'tests']),
    package_data={package_name: ['py.typed', 'fastdds_udp_user_data.xml', 'fastdds_udp_interfaces.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo suite team',
    maintainer_email='exo-suite@example.org',
    description='Topic names, QoS profiles, numpy <-> message converters and rosbag2 record/play/info/repair tools for the exo suite.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bag_record = exo_msgs_py.bag.record_cli:main',
            'bag_play = exo_msgs_py.bag.play_cli:main',
            'bag_info = exo_msgs_py.bag.info_cli:main',
            'bag_repair = exo_msgs_py.bag.repair_cli:main',
        ],
    },
)
