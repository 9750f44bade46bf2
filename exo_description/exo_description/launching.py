"""What the suite's launch files share: required nodes and the controller's default law.

`required_node` needs `launch` and `launch_ros` (a ROS 2 install has them; the suite's nodes do
not use them, so they are imported when it is called): a node that fails to start or dies --
the hardware_bridge above all -- shuts every other process of the launch down, so no
controller keeps publishing torques to an arm whose bridge is gone. The managed nodes
(hardware_bridge, joint_controller) are launch_ros LifecycleNodes, so `ros2 launch` sees their
transitions and a launch file can drive them with ChangeState events.
"""
from __future__ import annotations

from pathlib import Path
import yaml

__all__ = ['LIFECYCLE_EXECUTABLES', 'required_node', 'controller_law']

# the executables that are rclpy lifecycle nodes (configure / activate / deactivate / cleanup)
LIFECYCLE_EXECUTABLES = ('hardware_bridge', 'joint_controller')


def required_node(**kwargs):
    """A launch_ros Node (same arguments) whose exit, for any reason, shuts the launch down; a
    LifecycleNode (namespace '' unless given) for the LIFECYCLE_EXECUTABLES."""
    from launch_ros.actions import LifecycleNode, Node
    name = kwargs.get('name') or kwargs.get('executable', 'a node')
    action = Node
    if kwargs.get('executable') in LIFECYCLE_EXECUTABLES:
        action = LifecycleNode
        kwargs.setdefault('namespace', '')
    return action(on_exit=_shut_down(f'{name} exited: a required process of this launch'),
                  **kwargs)


def _shut_down(reason: str):
    """on_exit of a required process: shut the launch down, unless it already is. (A Shutdown
    per process exiting in a shutdown made launch_ros log "Cannot shutdown a ROS adapter that
    is not running" once for each.)"""
    from launch.actions import Shutdown

    def on_exit(event, context):
        return None if context.is_shutdown else [Shutdown(reason=reason)]
    return on_exit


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
