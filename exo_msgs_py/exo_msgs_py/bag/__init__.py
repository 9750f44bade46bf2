"""rosbag2 record, play, info and repair, built on rosbags.

Bags are ordinary rosbag2 bags (metadata version 9, as Jazzy writes; mcap or sqlite3 storage,
CDR, offered QoS and type hashes per topic). `writer`, `repair` and `info` need no ROS graph
(no rclpy.init, no DDS) and are re-exported here; `record` and `play` hold the ROS nodes;
`*_cli` are the executables bag_record, bag_play, bag_info, bag_repair. The offline replay
through a controller, `bag_replay`, lives in the controller package, above this one.
"""
from .errors import (BagBeingWrittenError, BagCorruptError, BagError, BagExistsError,
                     BagMetadataMissingError, BagNotFoundError, TopicNotFoundError,
                     UnknownTypeError)
from .info import BagInfo, TopicInfo, bag_info, format_info, open_bag, read_messages
from .repair import RepairReport, repair_bag
from .writer import BagWriter

__all__ = [
    'BagError', 'BagNotFoundError', 'BagExistsError', 'BagCorruptError',
    'BagMetadataMissingError', 'TopicNotFoundError', 'UnknownTypeError', 'BagBeingWrittenError',
    'BagInfo', 'TopicInfo', 'bag_info', 'format_info', 'open_bag', 'read_messages',
    'RepairReport', 'repair_bag', 'BagWriter',
]
