"""Rebuild a bag that a killed recorder left behind, from its storage file alone.

mcap: scan the data section record by record, keep every complete chunk (CRC and size checked;
message indexes rewritten when they were cut off), truncate at the first incomplete record,
and write what `close()` would have written: data end, schemas, channels, chunk indexes,
statistics, the rosbag2 metadata record, summary offsets and footer.
sqlite3: open the database read-write (which rolls back a hot journal of the interrupted
transaction), and store the metadata row. Both then (re)write metadata.yaml.
A complete bag passes through unchanged apart from a fresh metadata.yaml.
"""
from __future__ import annotations

import sqlite3
import struct
from binascii import crc32
from collections import defaultdict
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Optional

from rosbags.interfaces import (Connection, ConnectionExtRosbag2, MessageDefinition,
                                MessageDefinitionFormat)
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import (DECOMPRESSORS, Channel, McapWriter, PendingChunk,
                                          Schema, get_qos, write_record, write_uint16,
                                          write_uint32, write_uint64)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from .errors import BagCorruptError, BagError, BagNotFoundError
from .lock import exclusive_access
from .types import typestore
from .writer import METADATA_VERSION, storage_plugin

__all__ = ['RepairReport', 'repair_bag', 'find_storage_file']

MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_DATA_END = 0x06, 0x07, 0x0F
_OP_SUMMARY_ONLY = {0x08, 0x0A, 0x0B, 0x0D, 0x0E}


@dataclass
class RepairReport:
    """What `repair_bag` found and did."""

    path: Path
    storage: str
    message_count: int
    topic_counts: dict = field(default_factory=dict)
    truncated_bytes: int = 0
    rebuilt_indexes: int = 0
    was_complete: bool = False

    def __str__(self) -> str:
        state = 'complete' if self.was_complete else 'incomplete'
        return (f'{self.path} ({self.storage}, was {state}): {self.message_count} messages '
                f'in {len(self.topic_counts)} topics; dropped {self.truncated_bytes} bytes of '
                f'partial records, rebuilt {self.rebuilt_indexes} message indexes')


def find_storage_file(path: Path | str) -> tuple:
    """(bag folder, storage file, storage id) of a bag folder or a storage file."""
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist', path)
    if path.is_file():
        folder, files = path.parent, [path]
    else:
        folder = path
        files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
    if not files:
        raise BagCorruptError(f'{path} holds no .mcap or .db3 storage file', path)
    if len(files) > 1:
        raise BagError(f'{path} holds {len(files)} storage files; split bags are not supported',
                       path)
    storage = {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(files[0].suffix)
    if storage is None:
        raise BagCorruptError(f'{files[0]} is neither .mcap nor .db3', path)
    return folder, files[0], storage


def repair_bag(path: Path | str) -> RepairReport:
    """Make `path` (bag folder or storage file) a complete rosbag2 bag again; refused
    (`BagBeingWrittenError`) while a `BagWriter` still writes it."""
    folder, storage_file, storage = find_storage_file(path)
    with exclusive_access(storage_file):
        if storage == 'mcap':
            return _repair_mcap(folder, storage_file)
        return _repair_sqlite3(folder, storage_file)


def _digest(msgtype: str) -> str:
    store = typestore()
    return store.hash_rihs01(msgtype) if msgtype in store.fielddefs else ''


def _write_metadata(folder: Path, storage: str, storage_obj, connections: list, counts: dict,
                    start_ns: int, end_ns: int) -> None:
    """Finish the storage and write metadata.yaml through rosbags' own `Writer.close`."""
    writer = Writer.__new__(Writer)
    writer.path = folder
    writer.metapath = folder / 'metadata.yaml'
    writer.version = METADATA_VERSION
    writer.storage_plugin = storage_plugin(storage)
    writer.compression_mode = CompressionMode.NONE
    writer.compression_format = ''
    writer.storage = storage_obj
    writer.connections = connections
    writer.counts = counts
    writer.custom_data = {'repaired_by': 'exo_msgs_py.bag'}
    writer.added_types = {c.msgtype for c in connections}
    writer.min_timestamp = start_ns
    writer.max_timestamp = end_ns
    writer.close()


# --- mcap ------------------------------------------------------------------------------------

def _read_record(bio: BinaryIO, size: int) -> Optional[tuple]:
    """(opcode, body, end offset) of the record at the current offset, None if incomplete."""
    pos = bio.tell()
    head = bio.read(9)
    if len(head) < 9:
        return None
    op, length = head[0], struct.unpack_from('<Q', head, 1)[0]
    if pos + 9 + length > size:
        return None
    body = bio.read(length)
    return op, body, pos + 9 + length


def _string(buf: bytes, pos: int) -> tuple:
    (n,) = struct.unpack_from('<I', buf, pos)
    return buf[pos + 4:pos + 4 + n], pos + 4 + n


def _parse_chunk(body: bytes) -> Optional[tuple]:
    """(start, end, uncompressed size, compression, compressed size, records) or None if bad."""
    try:
        start, end, usize, crc = struct.unpack_from('<QQQI', body, 0)
        comp, pos = _string(body, 28)
        comp = comp.decode()
        (csize,) = struct.unpack_from('<Q', body, pos)
        data = body[pos + 8:pos + 8 + csize]
        if len(data) != csize or comp not in DECOMPRESSORS:
            return None
        raw = DECOMPRESSORS[comp](data, usize)
    except (struct.error, UnicodeDecodeError, Exception):  # noqa: BLE001 - any decode failure
        return None
    if len(raw) != usize or (crc and crc32(raw) != crc):
        return None
    records = []
    pos = 0
    while pos < len(raw):
        if pos + 9 > len(raw):
            return None
        op, length = raw[pos], struct.unpack_from('<Q', raw, pos + 1)[0]
        if pos + 9 + length > len(raw):
            return None
        records.append((op, pos, raw[pos + 9:pos + 9 + length]))
        pos += 9 + length
    return start, end, usize, comp, csize, records


def _message_index_records(msgs: dict) -> list:
    out = []
    for cid, entries in msgs.items():
        rec = BytesIO()
        write_uint16(rec, cid)
        write_uint32(rec, len(entries) * 16)
        for ts, offset in entries:
            write_uint64(rec, ts)
            write_uint64(rec, offset)
        out.append((cid, rec))
    return out


def _repair_mcap(folder: Path, storage_file: Path) -> RepairReport:
    size = orig_size = storage_file.stat().st_size
    bio = storage_file.open('r+b')
    try:
        if bio.read(8) != MCAP_MAGIC:
            raise BagCorruptError(f'{storage_file}: not an mcap file (bad magic)', folder)
        header = _read_record(bio, size)
        if header is None or header[0] != _OP_HEADER:
            raise BagCorruptError(f'{storage_file}: truncated or missing mcap header', folder)
        profile, _ = _string(header[1], 0)
        if profile != b'ros2':
            raise BagCorruptError(f'{storage_file}: mcap profile {profile!r} is not ros2', folder)

        schemas: dict = {}
        channels: dict = {}
        chunk_indexes: list = []
        stats: dict = defaultdict(int)
        t_min, t_max = 2**63 - 1, 0
        rebuilt = 0
        was_complete = False
        good_end = bio.tell()
        while True:
            pos = bio.tell()
            rec = _read_record(bio, size)
            if rec is None:
                break
            op, body, end = rec
            if op == _OP_DATA_END or op == _OP_FOOTER or op in _OP_SUMMARY_ONLY:
                was_complete = op == _OP_DATA_END
                break
            if op == _OP_SCHEMA:
                _add_schema(schemas, body)
            elif op == _OP_CHANNEL:
                _add_channel(channels, schemas, body)
            elif op == _OP_CHUNK:
                parsed = _parse_chunk(body)
                if parsed is None:
                    break
                c_start, c_end, usize, comp, csize, records = parsed
                msgs: dict = defaultdict(list)
                for r_op, r_pos, r_body in records:
                    if r_op == _OP_SCHEMA:
                        _add_schema(schemas, r_body)
                    elif r_op == _OP_CHANNEL:
                        _add_channel(channels, schemas, r_body)
                    elif r_op == _OP_MESSAGE:
                        cid, _, log_time = struct.unpack_from('<HIQ', r_body, 0)
                        msgs[cid].append((log_time, r_pos))
                # the message indexes that follow the chunk: keep them if all are complete
                offsets: dict = {}
                idx_end = end
                while len(offsets) < len(msgs):
                    at = bio.tell()
                    idx = _read_record(bio, size)
                    if idx is None or idx[0] != _OP_MESSAGE_INDEX:
                        break
                    offsets[struct.unpack_from('<H', idx[1], 0)[0]] = at
                    idx_end = idx[2]
                if set(offsets) != set(msgs):
                    bio.seek(end)
                    bio.truncate()
                    offsets = {}
                    for cid, irec in _message_index_records(msgs):
                        offsets[cid] = bio.tell()
                        write_record(bio, _OP_MESSAGE_INDEX, irec)
                    idx_end = bio.tell()
                    size = idx_end
                    rebuilt += len(msgs)
                bio.seek(idx_end)
                cidx = BytesIO()
                write_uint64(cidx, c_start)
                write_uint64(cidx, c_end)
                write_uint64(cidx, pos)
                write_uint64(cidx, end - pos)
                write_uint32(cidx, len(offsets) * 10)
                for cid, off in sorted(offsets.items(), key=lambda kv: kv[1]):
                    write_uint16(cidx, cid)
                    write_uint64(cidx, off)
                write_uint64(cidx, idx_end - end)
                cidx.write(struct.pack('<I', len(comp)) + comp.encode())
                write_uint64(cidx, csize)
                write_uint64(cidx, usize)
                chunk_indexes.append(cidx)
                for cid, entries in msgs.items():
                    stats[cid] += len(entries)
                    for ts, _ in entries:
                        t_min, t_max = min(t_min, ts), max(t_max, ts)
            elif op == _OP_MESSAGE:
                raise BagCorruptError(f'{storage_file}: unchunked mcap messages are not '
                                      'supported by repair', folder)
            good_end = bio.tell()
        truncated = max(0, orig_size - good_end) if not was_complete else 0
        bio.seek(good_end)
        bio.truncate()

        storage = McapWriter.__new__(McapWriter)
        storage.path = storage_file
        storage.bio = bio
        storage.schemas = sorted(schemas.values(), key=lambda s: s.id)
        storage.channels = sorted(channels.values(), key=lambda c: c.id)
        storage.chunks = chunk_indexes
        storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        storage.compression = ''
        storage.compressor = lambda x: x
        storage.message_start_time = t_min if stats else 0
        storage.message_end_time = t_max
        storage.channel_stats = {cid: stats.get(cid, 0) for cid in channels}

        fmts = {'ros2msg': MessageDefinitionFormat.MSG, 'ros2idl': MessageDefinitionFormat.IDL}
        by_name = {s.name: s for s in schemas.values()}
        connections = []
        for ch in storage.channels:
            schema = by_name.get(ch.schema)
            msgdef = (MessageDefinition(fmts.get(schema.encoding, MessageDefinitionFormat.MSG),
                                        schema.data)
                      if schema else MessageDefinition(MessageDefinitionFormat.NONE, ''))
            connections.append(Connection(
                ch.id, ch.topic, ch.schema, msgdef, _digest(ch.schema), 0,
                ConnectionExtRosbag2(ch.message_encoding, get_qos(ch.metadata)), None))
        counts = {c.id: stats.get(c.id, 0) for c in connections}
        _write_metadata(folder, 'mcap', storage, connections, counts,
                        storage.message_start_time, t_max)
    except BaseException:
        if not bio.closed:
            bio.close()
        raise
    topic_counts = {c.topic: counts[c.id] for c in connections}
    return RepairReport(folder, 'mcap', sum(counts.values()), topic_counts, truncated, rebuilt,
                        was_complete)


def _add_schema(schemas: dict, body: bytes) -> None:
    (sid,) = struct.unpack_from('<H', body, 0)
    name, pos = _string(body, 2)
    encoding, pos = _string(body, pos)
    data, _ = _string(body, pos)
    schemas[sid] = Schema(sid, name.decode(), encoding.decode(), data.decode())


def _add_channel(channels: dict, schemas: dict, body: bytes) -> None:
    cid, sid = struct.unpack_from('<HH', body, 0)
    topic, pos = _string(body, 4)
    encoding, pos = _string(body, pos)
    metadata, _ = _string(body, pos)
    schema = schemas.get(sid)
    channels[cid] = Channel(cid, schema.name if schema else '', topic.decode(),
                            encoding.decode(), metadata)


# --- sqlite3 ---------------------------------------------------------------------------------

def _repair_sqlite3(folder: Path, storage_file: Path) -> RepairReport:
    was_complete = ((folder / 'metadata.yaml').exists()
                    and not Path(f'{storage_file}-journal').exists())
    with storage_file.open('rb') as f:
        if f.read(16) != b'SQLite format 3\x00':
            raise BagCorruptError(f'{storage_file}: not an sqlite3 database (bad header)',
                                  folder)
    try:
        conn = sqlite3.connect(f'file:{storage_file}', uri=True)
        cur = conn.cursor()
        tables = {r[0] for r in cur.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {'topics', 'messages'} <= tables:
            raise BagCorruptError(f'{storage_file}: database lacks the topics/messages tables',
                                  folder)
        check = cur.execute('PRAGMA quick_check').fetchone()[0]
        if check != 'ok':
            raise BagCorruptError(f'{storage_file}: database check failed: {check}', folder)
        defs = {}
        if 'message_definitions' in tables:
            for t, enc, text in cur.execute('SELECT topic_type, encoding, '
                                            'encoded_message_definition FROM message_definitions'):
                defs[t] = MessageDefinition(MessageDefinitionFormat.IDL if enc == 'ros2idl'
                                            else MessageDefinitionFormat.MSG, text)
        connections, counts = [], {}
        for cid, name, typ, fmt, qos_text, digest in cur.execute(
                'SELECT id, name, type, serialization_format, offered_qos_profiles, '
                'type_description_hash FROM topics ORDER BY id'):
            connections.append(Connection(
                cid, name, typ, defs.get(typ, MessageDefinition(MessageDefinitionFormat.NONE, '')),
                digest or _digest(typ), 0, ConnectionExtRosbag2(fmt, parse_qos(qos_text)), None))
        for cid, n in cur.execute('SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id'):
            counts[cid] = n
        t_min, t_max = cur.execute('SELECT MIN(timestamp), MAX(timestamp) FROM messages'
                                   ).fetchone()
        if 'metadata' in tables:
            cur.execute('DELETE FROM metadata')
        conn.commit()
    except sqlite3.DatabaseError as err:
        raise BagCorruptError(f'{storage_file}: broken sqlite3 database: {err}', folder) from err
    counts = {c.id: counts.get(c.id, 0) for c in connections}
    storage = Sqlite3Writer.__new__(Sqlite3Writer)
    storage.path = storage_file
    storage.conn = conn
    storage.cursor = cur
    _write_metadata(folder, 'sqlite3', storage, connections, counts,
                    t_min if t_min is not None else 0, t_max if t_max is not None else 0)
    topic_counts = {c.topic: counts[c.id] for c in connections}
    return RepairReport(folder, 'sqlite3', sum(counts.values()), topic_counts, 0, 0,
                        was_complete)
