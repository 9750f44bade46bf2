"""Install exo_controller with pip or colcon (ament_python)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'exo_controller'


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
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + _tree('config'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo suite team',
    maintainer_email='exo-suite@example.org',
    description='Control laws (VSDH, PD+gravity, computed torque, position streaming), virtual spring-damper, HTF smoothing, cable tension allocation and joint reaction forces; the joint_controller and cable_allocator nodes and the offline bag_replay tool.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'joint_controller = exo_controller.nodes.joint_controller:main',
            'cable_allocator = exo_controller.nodes.cable_allocator:main',
            'bag_replay = exo_controller.replay_cli:main',
        ],
    },
)
