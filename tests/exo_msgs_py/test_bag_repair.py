"""repair: a bag cut at any point (killed writer, truncated file) comes back readable.

Oracle: the writer's own flush points. Every message flushed before the cut must be readable
after repair, the rest may be lost, and what is read is always a gap-free prefix.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bag_helpers import joint_state_bytes, read_seqs

from exo_msgs_py.bag import (BagBeingWrittenError, BagCorruptError, BagError,
                             BagMetadataMissingError, BagWriter, bag_info, repair_bag)
from exo_msgs_py.errors import ExoError

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'


def _write_bag(path: Path, storage: str, n: int, flush_every: int) -> list:
    """Write n messages, flushing every `flush_every`; return (file size, count) per flush."""
    flushes = []
    w = BagWriter(path, storage, flush_interval_s=3600.0)
    conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for k in range(n):
        w.write(conn, 1_000_000_000 + k * 2_000_000, joint_state_bytes(k, k))
        if (k + 1) % flush_every == 0:
            w.flush()
            flushes.append((w.storage_file.stat().st_size, k + 1))
    w._writer.abort()  # what a kill leaves: no summary, no metadata.yaml,
    w._lock.close()    # and the writer's lock dropped with its process
    return flushes


def test_mcap_cut_at_random_offsets_keeps_every_flushed_message(tmp_path):
    src = tmp_path / 'src'
    flushes = _write_bag(src, 'mcap', 600, 50)
    data = (src / 'src.mcap').read_bytes()
    rng = random.Random(8)
    header_end = 8 + 9 + int.from_bytes(data[9:17], 'little')
    cuts = sorted(rng.sample(range(header_end, len(data) + 1), 40)) + [len(data)]
    for i, cut in enumerate(cuts):
        bag = tmp_path / f'cut{i}'
        bag.mkdir()
        (bag / 'cut.mcap').write_bytes(data[:cut])
        report = repair_bag(bag)
        seqs = [s for s, _, _ in read_seqs(bag)]
        must = max([c for size, c in flushes if size <= cut], default=0)
        assert seqs == list(range(len(seqs))), f'{cut=}: not a gap-free prefix'
        assert len(seqs) >= must, f'{cut=}: {len(seqs)} messages but {must} were flushed'
        assert report.message_count == len(seqs) == bag_info(bag).message_count


def test_repair_of_complete_bag_changes_nothing_readable(tmp_path):
    for storage in ('mcap', 'sqlite3'):
        bag = tmp_path / storage
        with BagWriter(bag, storage) as w:
            conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
            for k in range(100):
                w.write(conn, 10 + k, joint_state_bytes(k, k))
        before = read_seqs(bag)
        report = repair_bag(bag)
        assert report.was_complete
        assert read_seqs(bag) == before
        assert bag_info(bag).topic('/joint_states').count == 100


def _child_writer(path: str, storage: str, conn_out) -> None:
    w = BagWriter(path, storage, flush_interval_s=0.05)
    conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    k = 0
    flushes = w.flush_count
    while True:
        w.write(conn, time.time_ns(), joint_state_bytes(k, k))
        k += 1
        if w.flush_count != flushes:
            flushes = w.flush_count
            conn_out.send(k)
        time.sleep(0.0005)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_writer_killed_at_random_moments_keeps_flushed_messages(tmp_path, storage):
    rng = random.Random(storage)
    ctx = mp.get_context('fork')
    for i in range(5):
        bag = tmp_path / f'kill{i}'
        rx, tx = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child_writer, args=(str(bag), storage, tx), daemon=True)
        proc.start()
        assert rx.poll(20.0), 'the writer never flushed'
        flushed = rx.recv()
        time.sleep(rng.uniform(0.0, 0.3))
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(5.0)
        while rx.poll():
            flushed = rx.recv()
        assert not (bag / 'metadata.yaml').exists()
        repair_bag(bag)
        seqs = [s for s, _, _ in read_seqs(bag)]
        assert seqs == list(range(len(seqs)))
        assert len(seqs) >= flushed > 0


def test_missing_metadata_is_a_typed_error_naming_repair(tmp_path):
    _write_bag(tmp_path / 'b', 'mcap', 10, 5)
    with pytest.raises(BagMetadataMissingError, match='bag_repair'):
        bag_info(tmp_path / 'b')


def test_corrupt_and_truncated_storage_give_typed_errors(tmp_path):
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'bad.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagCorruptError, match='bad magic'):
        repair_bag(bad)
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut.mcap').write_bytes(b'\x89MCAP0\r\n\x01\xff')
    with pytest.raises(BagCorruptError, match='header'):
        repair_bag(cut)
    db = tmp_path / 'db'
    db.mkdir()
    (db / 'db.db3').write_bytes(b'SQLite format 3\x00' + b'\x00' * 50)
    with pytest.raises(BagCorruptError):
        repair_bag(db)
    # metadata.yaml present but the storage file cut: reading fails with a typed error
    good = tmp_path / 'good'
    with BagWriter(good, 'mcap') as w:
        conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(50):
            w.write(conn, 10 + k, joint_state_bytes(k, k))
    f = good / 'good.mcap'
    f.write_bytes(f.read_bytes()[:-100])
    with pytest.raises(BagCorruptError, match='bag_repair') as err:
        bag_info(good)
    assert isinstance(err.value, ExoError) and isinstance(err.value, ValueError)
    assert repair_bag(good).message_count == 50   # only the summary was cut
    assert [s for s, _, _ in read_seqs(good)] == list(range(50))
    shutil.rmtree(tmp_path / 'b', ignore_errors=True)
    with pytest.raises(BagError, match='does not exist'):
        repair_bag(tmp_path / 'b')


def test_repair_and_info_commands(tmp_path):
    _write_bag(tmp_path / 'b', 'sqlite3', 30, 10)
    out = subprocess.run([str(VENV_LIB / 'bag_info'), str(tmp_path / 'b')],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and 'bag_repair' in out.stderr
    out = subprocess.run([str(VENV_LIB / 'bag_repair'), str(tmp_path / 'b')],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    out = subprocess.run([str(VENV_LIB / 'bag_info'), str(tmp_path / 'b')],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 30' in out.stdout
    assert 'Storage id:        sqlite3' in out.stdout


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_repair_refuses_a_bag_while_its_writer_runs(tmp_path, storage):
    """The writer holds its storage file's lock until it closes (another process: the
    repair command), and a killed writer's lock goes with it."""
    bag = tmp_path / 'live'
    ctx = mp.get_context('fork')
    rx, tx = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_writer, args=(str(bag), storage, tx), daemon=True)
    proc.start()
    try:
        assert rx.poll(20.0), 'the writer never flushed'
        out = subprocess.run([str(VENV_LIB / 'bag_repair'), str(bag)],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 1
        assert 'is being written by a running recorder' in out.stderr, out.stderr
        with pytest.raises(BagBeingWrittenError, match='stop the recorder'):
            repair_bag(bag)
        assert not (bag / 'metadata.yaml').exists()     # refused before touching the bag
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(5.0)
    assert repair_bag(bag).message_count > 0
    # a writer that closed released its lock as well
    done = tmp_path / 'done'
    with BagWriter(done, storage) as w:
        conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        w.write(conn, 10, joint_state_bytes(0, 0))
        with pytest.raises(BagBeingWrittenError):
            repair_bag(done)
    assert repair_bag(done).message_count == 1
