"""Install exo_description with pip or colcon (ament_python)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'exo_description'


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
    ] + _tree('urdf') + _tree('config') + _tree('launch') + _tree('rviz'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo suite team',
    maintainer_email='exo-suite@example.org',
    description='URDF models of the three exoskeletons, a pinocchio-backed model API, cable geometry, and the description_publisher node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'description_publisher = exo_description.nodes.description_publisher:main',
        ],
    },
)
