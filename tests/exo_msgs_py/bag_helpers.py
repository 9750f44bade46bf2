"""Helpers shared by the bag tests (not a test module)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from exo_msgs_py.bag.types import joint_state_cdr

HERE = Path(__file__).resolve().parent
PUBLISHER = HERE / 'bag_publisher.py'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def joint_state_bytes(seq: int, stamp_ns: int) -> bytes:
    return joint_state_cdr(['j1', 'j2'], [float(seq), -float(seq)], stamp_ns=stamp_ns,
                           frame_id=str(seq))


def read_seqs(bag: Path, topic: str = '/joint_states') -> list:
    """(seq, publish stamp ns, bag timestamp ns) per message, read with plain rosbags."""
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, ts, data in reader.messages(conns):
            msg = TYPESTORE.deserialize_cdr(data, conn.msgtype)
            out.append((int(msg.header.frame_id),
                        msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, ts))
    return out


def start_publisher(env: dict, log: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PUBLISHER), *args], env=env,
                            stdout=open(log, 'wb'), stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def stop_publisher(proc: subprocess.Popen, log: Path, timeout_s: float = 20.0) -> int:
    """SIGINT the publisher, wait, return the number it reports as sent."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)   # faulthandler: the stacks go to the log
        deadline = time.monotonic() + 5.0
        while 'most recent call first' not in log.read_text(errors='replace') and \
                time.monotonic() < deadline:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5.0)
        raise AssertionError(f'publisher did not stop:\n{log.read_text()}')
    return sent_count(log)


def sent_count(log: Path) -> int:
    for line in log.read_text().splitlines():
        if line.startswith('SENT '):
            return int(line.split()[1])
    raise AssertionError(f'publisher reported no count:\n{log.read_text()}')


def wait_for_text(path: Path, text: str, timeout_s: float, proc=None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors='replace'):
            return
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.02)
    content = path.read_text(errors='replace') if path.exists() else '<no log>'
    raise AssertionError(f'{text!r} did not appear in {path} within {timeout_s} s:\n{content}')
