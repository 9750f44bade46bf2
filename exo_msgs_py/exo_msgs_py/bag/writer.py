"""A rosbag2 writer (rosbags, metadata version 9 as Jazzy writes) with a flush policy.

rosbags' `Writer` keeps an mcap chunk (up to 1 MiB) in memory and a sqlite3 transaction open
until `close()`, and writes metadata.yaml only then, so a killed recorder loses up to all of
its data. `BagWriter` bounds the data at risk: at most `flush_interval_s` of receive time or
`flush_bytes` of payload is unflushed at any moment. A flush closes the pending mcap chunk
(with its message indexes) and flushes the file to the OS, or commits the sqlite3
transaction. What was flushed survives SIGKILL of the process; `repair.repair_bag` then
rebuilds the summary and metadata.yaml. (Durable against process death, not power loss:
sqlite3 runs with `synchronous=OFF`, mcap is not fsync'ed.)
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Optional, Sequence

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from .errors import BagError, BagExistsError
from .lock import hold_write_lock
from .types import message_definition

__all__ = ['BagWriter', 'STORAGES', 'storage_plugin', 'METADATA_VERSION']

METADATA_VERSION = 9
STORAGES = ('mcap', 'sqlite3')


def storage_plugin(storage: str) -> StoragePlugin:
    """'mcap' | 'sqlite3' -> rosbags StoragePlugin."""
    if storage not in STORAGES:
        raise BagError(f'{storage=} is not one of {STORAGES}')
    return StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3


class BagWriter:
    """Write serialized messages to a new rosbag2 bag folder, flushing by time and size.

    `write()` takes the CDR bytes as received (no decode) and the receive time in ns.
    Use as a context manager or call `close()`; `close()` is idempotent.
    """

    def __init__(self, path: Path | str, storage: str = 'mcap', flush_interval_s: float = 0.5,
                 flush_bytes: int = 4 * 2**20) -> None:
        if not flush_interval_s > 0.0:
            raise BagError(f'{flush_interval_s=} must be > 0')
        if flush_bytes <= 0:
            raise BagError(f'{flush_bytes=} must be > 0')
        self.path = Path(path)
        if self.path.exists():
            raise BagExistsError(f'{self.path} exists already; bags are never overwritten',
                                 self.path)
        self.storage = storage
        self.flush_interval_s = flush_interval_s
        self.flush_bytes = flush_bytes
        self._writer = Writer(self.path, version=METADATA_VERSION,
                              storage_plugin=storage_plugin(storage))
        self._writer.set_custom_data('recorded_by', 'exo_msgs_py.bag')
        self._writer.open()
        self._storage = self._writer.storage
        if storage == 'sqlite3':
            self._storage.conn.execute('PRAGMA synchronous=OFF')
        else:
            self._storage.bio.flush()
        # held until close: `bag_repair` refuses a bag whose writer is running
        self._lock = hold_write_lock(self.storage_file)
        self._pending_bytes = 0
        self._pending_since: Optional[float] = None
        self._closed = False
        self.message_count = 0
        self.flush_count = 0

    @property
    def storage_file(self) -> Path:
        return Path(self._storage.path)

    @property
    def connections(self) -> list:
        return list(self._writer.connections)

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles: Sequence[Qos] = (),
                  type_hash: Optional[str] = None) -> Connection:
        """Register a topic; the definition comes from the Jazzy type store."""
        msgdef, rihs01 = message_definition(msgtype)
        try:
            conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef,
                                               rihs01=type_hash or rihs01,
                                               offered_qos_profiles=list(offered_qos_profiles))
        except WriterError as err:
            raise BagError(f'cannot add {topic=} ({msgtype}): {err}', self.path) from err
        if self.storage == 'sqlite3':
            self._storage.conn.commit()
        return conn

    def write(self, connection: Connection, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized message; flushes when the policy says so."""
        self._writer.write(connection, timestamp_ns, data)
        self.message_count += 1
        self._pending_bytes += len(data)
        now = time.monotonic()
        if self._pending_since is None:
            self._pending_since = now
        elif (now - self._pending_since >= self.flush_interval_s
              or self._pending_bytes >= self.flush_bytes):
            self.flush()

    def maybe_flush(self) -> None:
        """Flush if the oldest unflushed message is older than the interval (call from a timer)."""
        if (self._pending_since is not None
                and time.monotonic() - self._pending_since >= self.flush_interval_s):
            self.flush()

    def flush(self) -> None:
        """Make everything written so far survive a kill of this process."""
        if self._closed or self._pending_since is None:
            return
        if self.storage == 'mcap':
            if self._storage.chunk.msgs:
                self._storage.close_chunk()
            self._storage.bio.flush()
        else:
            self._storage.conn.commit()
        self._pending_bytes = 0
        self._pending_since = None
        self.flush_count += 1

    def close(self) -> None:
        """Close the storage (mcap summary, sqlite3 commit) and write metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        finally:
            self._lock.close()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
