"""The words between the exo suite's nodes: topic names, QoS, validated converters, bags.

Import the submodules you need: `exo_msgs_py.topics`, `exo_msgs_py.qos` (needs rclpy),
`exo_msgs_py.conversions` (needs the message packages), `exo_msgs_py.errors` (pure Python),
`exo_msgs_py.bag` (rosbags).
"""
from .errors import ExoError, MessageError

__all__ = ['ExoError', 'MessageError']
