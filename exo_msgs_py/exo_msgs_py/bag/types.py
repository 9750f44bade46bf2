"""Message type lookup: the rosbags type store (definitions, hashes) and rclpy message classes."""
from __future__ import annotations

import functools
import importlib
import struct
from math import isfinite
from typing import Optional, Sequence

import numpy as np

from rosbags.typesys import Stores, get_typestore

from ..conversions import JointStateArrays, check_names, check_vector
from ..errors import MessageError
from .errors import UnknownTypeError

__all__ = ['typestore', 'message_definition', 'message_class', 'joint_state_cdr',
           'joint_state_arrays_from_cdr']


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
    """A validated sensor_msgs/JointState as CDR bytes (little endian, exact length).

    The same bytes as rosbags' serializer (rclpy's `serialize_message` pads its buffer beyond
    the CDR end, which rosbags' strict reader rejects), packed directly: about 4 us instead of
    20 us through rosbags' message objects, which matters to the offline replay (two per tick).
    """
    block = _name_block(names)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode()
    out = bytearray(_CDR_LE)
    out += _STAMP_LEN.pack(sec, nanosec, len(frame) + 1)
    out += frame
    out += b'\0' * (4 - len(frame) % 4)           # the terminating NUL, then pad to 4
    out += block
    n = len(names)
    for name, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if values is None:
            out += _ZERO_COUNT
            continue
        arr = np.asarray(values, dtype=float)
        if arr.shape != (n,) or not isfinite(sum(arr.tolist())):     # an overflowing sum too
            arr = check_vector(values, n, name)        # raises its MessageError
        out += _COUNT.pack(n)
        if n and (len(out) - 4) % 8:
            out += b'\0\0\0\0'
        out += arr.astype('<f8', copy=False).tobytes()
    return bytes(out)


def joint_state_arrays_from_cdr(data: bytes, expected_names: Sequence[str]
                                ) -> Optional[JointStateArrays]:
    """`joint_state_to_arrays(deserialized data, expected_names)` of a clean message, else None.

    Clean: little-endian CDR, `name` exactly `expected_names` in that order, position given and
    every array empty or one finite value per name. Then the fields are read in place (4 us
    instead of 21 us through rosbags' message objects and the checks); for anything else the
    caller takes that full path, which accepts or rejects it with its own errors.
    """
    try:
        if data[:4] != _CDR_LE:
            return None
        sec, nanosec, frame_len = _STAMP_LEN.unpack_from(data, 4)
        end = 16 + frame_len
        if frame_len == 0 or data[end - 1] != 0:
            return None
        bytes(data[16:end - 1]).decode()
        pos = 4 + ((end - 4 + 3) & ~3)
        block = _name_block(expected_names)
        if data[pos:pos + len(block)] != block:
            return None
        pos += len(block)
        n = len(expected_names)
        fields = []
        for _ in range(3):
            (count,) = _COUNT.unpack_from(data, pos)
            pos += 4
            if count == 0:
                fields.append(None)
                continue
            if count != n:
                return None
            pos += (pos - 4) % 8
            fields.append(np.frombuffer(data, '<f8', n, pos).astype(float))
            pos += 8 * n
        if fields[0] is None or not 0 <= len(data) - pos <= 3:
            return None
        if not all(isfinite(sum(f.tolist())) for f in fields if f is not None):   # else full path
            return None
    except (struct.error, ValueError, MessageError, IndexError):
        return None
    return JointStateArrays(names=tuple(expected_names), position=fields[0], velocity=fields[1],
                            effort=fields[2], stamp_ns=int(sec) * 1_000_000_000 + int(nanosec))


_CDR_LE = b'\x00\x01\x00\x00'
_STAMP_LEN = struct.Struct('<iII')
_COUNT = struct.Struct('<I')
_ZERO_COUNT = _COUNT.pack(0)


@functools.lru_cache(maxsize=64)
def _name_block_of(names: tuple) -> bytes:
    check_names(names, None)
    if not all(isinstance(name, str) for name in names):
        raise MessageError('name', f'joint names must be strings: {list(names)}')
    out = bytearray(_COUNT.pack(len(names)))
    for name in names:
        raw = name.encode()
        out += _COUNT.pack(len(raw) + 1) + raw + b'\0' * (4 - len(raw) % 4)
    return bytes(out)


def _name_block(names: Sequence[str]) -> bytes:
    """The CDR of the `name` sequence (count, then each string 4-aligned), validated once."""
    try:
        return _name_block_of(tuple(names))
    except TypeError as err:           # unhashable names: never valid
        raise MessageError('name', f'joint names must be strings: {list(names)}') from err
