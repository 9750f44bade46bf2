"""rosbag2 record, play, info, repair and offline controller replay, built on rosbags.

Bags are ordinary rosbag2 bags (metadata version 9, as Jazzy writes; mcap or sqlite3 storage,
CDR, offered QoS and type hashes per topic). The modules without rclpy (`writer`, `repair`,
`info`, `replay`) are importable here; `record` and `play` hold the ROS nodes.
"""
from .errors import (BagCorruptError, BagError, BagExistsError, BagMetadataMissingError,
                     BagNotFoundError, TopicNotFoundError, UnknownTypeError)
from .info import BagInfo, TopicInfo, bag_info, format_info, open_bag, read_messages
from .repair import RepairReport, repair_bag
from .writer import BagWriter

__all__ = [
    'BagError', 'BagNotFoundError', 'BagExistsError', 'BagCorruptError',
    'BagMetadataMissingError', 'TopicNotFoundError', 'UnknownTypeError',
    'BagInfo', 'TopicInfo', 'bag_info', 'format_info', 'open_bag', 'read_messages',
    'RepairReport', 'repair_bag', 'BagWriter',
]
