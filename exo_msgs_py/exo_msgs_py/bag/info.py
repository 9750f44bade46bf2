"""What a bag holds, like `ros2 bag info`: files, size, storage, duration, topics and counts."""
from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator, Optional, Sequence

from rosbags.rosbag2 import Reader, ReaderError

from .errors import (BagCorruptError, BagMetadataMissingError, BagNotFoundError,
                     TopicNotFoundError)

__all__ = ['TopicInfo', 'BagInfo', 'open_bag', 'bag_info', 'format_info', 'read_messages']


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    count: int
    serialization_format: str
    offered_qos_profiles: tuple
    type_description_hash: str


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag; times in ns since the epoch (receive time)."""

    path: Path
    files: tuple
    size_bytes: int
    storage: str
    ros_distro: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicInfo:
        for t in self.topics:
            if t.name == name:
                return t
        raise TopicNotFoundError(f'topic {name!r} is not in {self.path}; it has '
                                 f'{[t.name for t in self.topics]}', self.path)


def open_bag(path: Path | str) -> Reader:
    """An opened rosbags Reader on a bag folder, with typed errors for every failure."""
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f'bag {path} does not exist', path)
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        raise BagMetadataMissingError(
            f'{path} has no metadata.yaml (was the recorder killed?); run bag_repair {path}', path)
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as err:
        raise BagCorruptError(f'cannot open bag {path}: {err} (bag_repair {path} may recover '
                              'it)', path) from err
    except (OSError, KeyError, ValueError, AssertionError) as err:
        raise BagCorruptError(f'cannot open bag {path}: {type(err).__name__}: {err} '
                              f'(bag_repair {path} may recover it)', path) from err
    return reader


def bag_info(path: Path | str) -> BagInfo:
    """Read the summary of a bag (metadata.yaml and the storage file's index)."""
    path = Path(path)
    reader = open_bag(path)
    try:
        files = tuple(sorted(p.name for p in path.iterdir()
                             if p.suffix in ('.mcap', '.db3'))) if path.is_dir() else (path.name,)
        size = sum((path / f).stat().st_size for f in files) if path.is_dir() \
            else path.stat().st_size
        storage_id = 'mcap' if files and files[0].endswith('.mcap') else 'sqlite3'
        topics = tuple(
            TopicInfo(c.topic, c.msgtype, c.msgcount, c.ext.serialization_format,
                      tuple(c.ext.offered_qos_profiles), c.digest)
            for c in reader.connections)
        count = reader.message_count
        start = reader.start_time if count else 0
        end = reader.end_time - 1 if count else 0
        return BagInfo(path, files, size, storage_id, reader.ros_distro or '', start, end, count,
                       topics)
    finally:
        reader.close()


def _fmt_size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024
    return f'{n} B'


def _fmt_time(ns: int) -> str:
    dt = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    sec, nsec = divmod(ns, 1_000_000_000)
    return f'{dt:%b %d %Y %H:%M:%S}.{nsec:09d} ({sec}.{nsec:09d})'


def format_info(info: BagInfo) -> str:
    """The text `ros2 bag info` prints."""
    lines = [
        f'Files:             {", ".join(info.files)}',
        f'Bag size:          {_fmt_size(info.size_bytes)}',
        f'Storage id:        {info.storage}',
        f'ROS Distro:        {info.ros_distro}',
        f'Duration:          {info.duration_s:.9f}s',
        f'Start:             {_fmt_time(info.start_ns)}',
        f'End:               {_fmt_time(info.end_ns)}',
        f'Messages:          {info.message_count}',
    ]
    for k, t in enumerate(info.topics):
        head = 'Topic information: ' if k == 0 else '                   '
        lines.append(f'{head}Topic: {t.name} | Type: {t.type} | Count: {t.count} | '
                     f'Serialization Format: {t.serialization_format}')
    if not info.topics:
        lines.append('Topic information: ')
    return '\n'.join(lines)


def read_messages(path: Path | str, topics: Optional[Sequence[str]] = None,
                  start_ns: Optional[int] = None,
                  stop_ns: Optional[int] = None) -> Iterator[tuple]:
    """(topic, msgtype, timestamp_ns, cdr bytes) in time order; unknown topics raise."""
    reader = open_bag(path)
    try:
        conns = reader.connections
        if topics is not None:
            names = {c.topic for c in conns}
            missing = [t for t in topics if t not in names]
            if missing:
                raise TopicNotFoundError(f'topics {missing} are not in {path}; it has '
                                         f'{sorted(names)}', path)
            conns = [c for c in conns if c.topic in set(topics)]
            if not conns:
                return
        try:
            for conn, ts, data in reader.messages(conns, start=start_ns, stop=stop_ns):
                yield conn.topic, conn.msgtype, ts, data
        except ReaderError as err:
            raise BagCorruptError(f'cannot read messages of {path}: {err}', path) from err
    finally:
        reader.close()
