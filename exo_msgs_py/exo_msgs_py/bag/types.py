"""Message type lookup: the rosbags type store (definitions, hashes) and rclpy message classes."""
from __future__ import annotations

import functools
import importlib
from typing import Sequence

import numpy as np

from rosbags.typesys import Stores, get_typestore

from ..conversions import check_names, check_vector
from .errors import UnknownTypeError

__all__ = ['typestore', 'message_definition', 'message_class', 'joint_state_cdr']


@functools.lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Jazzy type store of rosbags (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(msgtype: str) -> tuple:
    """(msgdef text, RIHS01 hash) of `msgtype` ('pkg/msg/Name') as rosbag2 stores them."""
    store = typestore()
    if msgtype not in store.fielddefs:
        raise UnknownTypeError(f'message type {msgtype!r} is not in the ROS 2 Jazzy type store')
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    return msgdef, store.hash_rihs01(msgtype)


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' (imported on first use)."""
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise UnknownTypeError(f'message type {msgtype!r} is not of the form pkg/msg/Name')
    pkg, sub, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise UnknownTypeError(f'message type {msgtype!r} cannot be imported: {err}') from err


def joint_state_cdr(names: Sequence[str], position=None, velocity=None, effort=None,
                    stamp_ns: int = 0, frame_id: str = '') -> bytes:
    """A validated sensor_msgs/JointState as CDR bytes (rosbags serializer: exact length).

    (rclpy's `serialize_message` pads its buffer beyond the CDR end, which rosbags' strict
    reader rejects, so bags written by the suite use this serializer.)
    """
    store = typestore()
    check_names(names, None)
    empty = np.empty(0, dtype=np.float64)
    fields = {}
    for name, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        fields[name] = (empty if values is None
                        else np.ascontiguousarray(check_vector(values, len(names), name),
                                                  dtype=np.float64))
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
        frame_id=frame_id)
    msg = store.types['sensor_msgs/msg/JointState'](header=header, name=list(names), **fields)
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
