"""What the suite's launch files share: required nodes and the controller's default law.

`required_node` needs `launch` and `launch_ros` (a ROS 2 install has them; the suite's nodes do
not use them, so they are imported when it is called): a node that fails to start or dies --
the hardware_bridge above all -- shuts every other process of the launch down, so no
controller keeps publishing torques to an arm whose bridge is gone.
"""
from __future__ import annotations

from pathlib import Path
import yaml

__all__ = ['required_node', 'controller_law']


def required_node(**kwargs):
    """A launch_ros Node (same arguments) whose exit, for any reason, shuts the launch down."""
    from launch.actions import Shutdown
    from launch_ros.actions import Node
    name = kwargs.get('name') or kwargs.get('executable', 'a node')
    return Node(on_exit=Shutdown(reason=f'{name} exited: a required process of this launch'),
                **kwargs)


def controller_law(robot: str, law: str, config_dir: Path) -> str:
    """The joint_controller's law: `law` if given, else the robot's default from
    `config_dir`/joint_controller_<robot>.yaml (the controller package's config folder)."""
    if law:
        return law
    doc = yaml.safe_load((Path(config_dir) / f'joint_controller_{robot}.yaml').read_text())
    for section in doc.values():          # '/**' or a node name: the one with ros__parameters
        if isinstance(section, dict) and 'law' in section.get('ros__parameters', {}):
            return section['ros__parameters']['law']
    raise KeyError(f'joint_controller_{robot}.yaml gives no law')
