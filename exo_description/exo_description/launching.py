"""What the suite's launch files share: nodes whose exit ends the whole launch.

Imported only by the launch files (it needs `launch` and `launch_ros`, which a ROS 2 install has
and the suite's nodes do not use): a node that fails to start or dies -- the hardware_bridge
above all -- shuts every other process of the launch down, so no controller keeps publishing
torques to an arm whose bridge is gone and no orphan is left behind.
"""
from __future__ import annotations

from launch.actions import Shutdown
from launch_ros.actions import Node

__all__ = ['required_node']


def required_node(**kwargs) -> Node:
    """A launch_ros Node (same arguments) whose exit, for any reason, shuts the launch down."""
    name = kwargs.get('name') or kwargs.get('executable', 'a node')
    return Node(on_exit=Shutdown(reason=f'{name} exited: a required process of this launch'),
                **kwargs)
