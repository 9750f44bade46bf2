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
    the CDR end, which rosbags' strict reader rejects), packed directly: the part after the
    stamp (frame id, names) is kept per (names, frame id), the values go through one
    `struct.pack` each (about 3 us instead of 20 us through rosbags' message objects, which
    matters to the offline replay: two per tick).
    """
    if type(frame_id) is not str:
        _name_block(names)                        # the names' errors first, as before
        frame_id = frame_id.encode().decode()     # what `.encode()` rejects stays rejected
    try:
        tail, n, layouts = _head_of(names if type(names) is tuple else _names_key(names),
                                    frame_id)
    except TypeError as err:                      # unhashable names: never valid
        raise MessageError('name', f'joint names must be strings: {list(names)}') from err
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    args = [_CDR_LE, sec, nanosec, tail]
    given = 0
    for bit, name, values in ((1, 'position', position), (2, 'velocity', velocity),
                              (4, 'effort', effort)):
        if values is None:
            args.append(0)
            continue
        arr = np.asarray(values, dtype=float)
        if arr.shape == (n,):
            floats = arr.tolist()
            if not isfinite(sum(floats)):                   # an overflowing sum too
                floats = check_vector(values, n, name).tolist()   # raises its MessageError
        else:
            floats = check_vector(values, n, name).tolist()
        given |= bit
        args.append(n)
        args += floats
    return layouts[given].pack(*args)


def joint_state_arrays_from_cdr(data: bytes, expected_names: Sequence[str]
                                ) -> Optional[JointStateArrays]:
    """`joint_state_to_arrays(deserialized data, expected_names)` of a clean message, else None.

    Clean: little-endian CDR, `name` exactly `expected_names` in that order, position given and
    every array empty or one finite value per name. Then the fields are read in place (one
    `struct.unpack_from` each, about 3 us instead of 21 us through rosbags' message objects and
    the checks); for anything else the caller takes that full path, which accepts or rejects it
    with its own errors.
    """
    try:
        if data[:4] != _CDR_LE:
            return None
        sec, nanosec, frame_len = _STAMP_LEN.unpack_from(data, 4)
        end = 16 + frame_len
        if frame_len == 0 or data[end - 1] != 0:
            return None
        if frame_len > 1:
            bytes(data[16:end - 1]).decode()
        names = expected_names if type(expected_names) is tuple else _names_key(expected_names)
        block, n, values_of = _reader_of(names)
        pos = (end + 3) & ~3
        stop = pos + len(block)
        if data[pos:stop] != block:
            return None
        pos = stop
        fields = [None, None, None]
        for i in (0, 1, 2):
            (count,) = _COUNT.unpack_from(data, pos)
            pos += 4
            if count == 0:
                continue
            if count != n:
                return None
            pos += (pos - 4) % 8
            values = values_of.unpack_from(data, pos)
            if not isfinite(sum(values)):           # else the full path decides
                return None
            fields[i] = values
            pos += 8 * n
        position, velocity, effort = fields
        if position is None or not 0 <= len(data) - pos <= 3:
            return None
    except (struct.error, ValueError, MessageError, IndexError, TypeError):
        return None
    return JointStateArrays(names, np.array(position),                 # positional: faster
                            None if velocity is None else np.array(velocity),
                            None if effort is None else np.array(effort),
                            sec * 1_000_000_000 + nanosec)


_CDR_LE = b'\x00\x01\x00\x00'
_STAMP_LEN = struct.Struct('<iII')
_COUNT = struct.Struct('<I')
_ZERO_COUNT = _COUNT.pack(0)


def _names_key(names: Sequence[str]) -> tuple:
    try:
        return tuple(names)
    except TypeError as err:
        raise MessageError('name', f'joint names must be strings: {names!r}') from err


@functools.lru_cache(maxsize=64)
def _head_of(names: tuple, frame_id: str) -> tuple:
    """(the CDR from the frame id's length to the end of `name`, n, the struct of the whole
    message for each set of given fields, bit 1 position, 2 velocity, 4 effort): CDR header,
    sec, nanosec, that part, then per field its count, the padding to 8 and n doubles."""
    block = _name_block(names)
    frame = frame_id.encode()
    head = (_COUNT.pack(len(frame) + 1) + frame + b'\0' * (4 - len(frame) % 4) + block)
    n = len(names)
    layouts = []
    for given in range(8):
        fmt, pos = f'<4siI{len(head)}s', 12 + len(head)
        for bit in (1, 2, 4):
            fmt, pos = fmt + 'I', pos + 4
            if given & bit:
                if n and (pos - 4) % 8:
                    fmt, pos = fmt + '4x', pos + 4
                fmt, pos = fmt + f'{n}d', pos + 8 * n
        layouts.append(struct.Struct(fmt))
    return head, n, tuple(layouts)


@functools.lru_cache(maxsize=64)
def _reader_of(names: tuple) -> tuple:
    """(the CDR of `name`, n, the struct of n doubles) for `joint_state_arrays_from_cdr`."""
    return _name_block(names), len(names), struct.Struct(f'<{len(names)}d')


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
