"""bag_play options through real processes: remap, rate, start offset, /clock, loop, fast,
and the typed errors for a missing topic and an unknown message type."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from bag_helpers import joint_state_bytes
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from exo_msgs_py import qos as exo_qos
from exo_msgs_py.bag import BagWriter

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'
T0_NS = 1_700_000_000_000_000_000
N = 100
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def small_bag(tmp_path) -> Path:
    """joint_states, 100 messages at 100 Hz (1 s); seq k published at T0 + k * 10 ms."""
    bag = tmp_path / 'small'
    with BagWriter(bag, 'sqlite3') as w:
        conn = w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        for k in range(N):
            w.write(conn, T0_NS + k * 10_000_000, joint_state_bytes(k, T0_NS + k * 10_000_000))
    return bag


def _seqs(received: list) -> list:
    return [int(m.header.frame_id) for m in received]


@pytest.mark.ros
def test_play_remapped_at_double_rate_from_an_offset_with_clock(ros, small_bag):
    got = ros.subscribe(JointState, '/replayed', QOS)
    clock = ros.subscribe(Clock, '/clock', exo_qos.CLOCK)
    play = ros.start('exo_msgs_py', 'bag_play', args=(
        str(small_bag), '--remap', 'joint_states:=/replayed', '--rate', '2', '--start-offset',
        '0.5', '--clock', '200', '--wait-for-subscribers', '30'))
    ros.wait_for(lambda: play.returncode is not None, 60.0, 'bag_play to finish')
    assert play.returncode == 0, play.log()
    ros.wait_for(lambda: len(got) >= N // 2, 20.0, 'the played messages')
    assert _seqs(got) == list(range(N // 2, N))
    assert clock, 'no /clock message'
    stamps = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock]
    assert stamps == sorted(stamps)
    assert T0_NS + 500_000_000 <= stamps[0] and stamps[-1] <= T0_NS + (N - 1) * 10_000_000


@pytest.mark.ros
def test_clock_runs_at_its_rate_in_wall_time_whatever_the_play_rate(ros, small_bag):
    """`--clock 100 --rate 0.5`: /clock at 100 Hz of wall time, bag time 5 ms per tick."""
    import time
    import numpy as np
    ticks = []      # (receive time [s, monotonic], bag time [ns])
    keep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.BEST_EFFORT)
    ros.node.create_subscription(Clock, '/clock', lambda m: ticks.append(
        (time.monotonic(), m.clock.sec * 1_000_000_000 + m.clock.nanosec)), keep)
    got = ros.subscribe(JointState, '/joint_states', QOS)
    play = ros.start('exo_msgs_py', 'bag_play', args=(
        str(small_bag), '--rate', '0.5', '--clock', '100', '--wait-for-subscribers', '30'))
    ros.wait_for(lambda: play.returncode is not None, 60.0, 'bag_play to finish')
    assert play.returncode == 0, play.log()
    ros.wait_for(lambda: len(got) >= N, 20.0, 'the played messages')
    assert len(ticks) > 50, f'{len(ticks)} /clock messages'
    wall = np.array([t for t, _ in ticks])
    bag = np.array([b for _, b in ticks])
    hz = (len(ticks) - 1) / (wall[-1] - wall[0])
    step_ms = np.median(np.diff(bag)) * 1e-6
    print(f'\n/clock: {len(ticks)} messages at {hz:.1f} Hz wall, bag-time step {step_ms:.2f} ms')
    assert 80.0 <= hz <= 120.0, hz                   # was 50 Hz: clock_hz scaled by the rate
    assert 4.0 <= step_ms <= 6.5, step_ms            # 0.5 x 10 ms of bag time per tick
    assert np.all(np.diff(bag) >= 0)
    assert T0_NS <= bag[0] and bag[-1] <= T0_NS + (N - 1) * 10_000_000


@pytest.mark.ros
def test_play_loops_as_fast_as_possible_until_stopped(ros, small_bag):
    # keep-all: an endless fast loop outruns a keep-last reader, whose oldest samples drop
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    got = ros.subscribe(JointState, '/joint_states', keep_all)
    play = ros.start('exo_msgs_py', 'bag_play', args=(
        str(small_bag), '--fast', '--loop', '--wait-for-subscribers', '30'))
    ros.wait_for(lambda: len(got) >= 3 * N, 60.0, 'three loops')
    assert play.stop(10.0) == 0, play.log()
    seqs = _seqs(got)
    # the first pass whole and in order; then the loop restarts at 0 each time. An endless
    # fast loop may outrun this process's reader by more than the writer's 1000-sample
    # history on a busy machine (reliable keep-last, as rosbag2's player): a later sample
    # can be overwritten before it is delivered, so later passes are checked for order only
    assert seqs[:N] == list(range(N))
    passes, start = [], 0
    for i in range(1, len(seqs) + 1):
        if i == len(seqs) or seqs[i] <= seqs[i - 1]:
            passes.append(seqs[start:i])
            start = i
    assert len(passes) >= 3, passes
    for one in passes:
        assert one == sorted(set(one)) and set(one) <= set(range(N)), one


@pytest.mark.ros
def test_play_errors_name_the_missing_topic_and_the_unknown_type(ros, small_bag, tmp_path):
    out = subprocess.run([str(VENV_LIB / 'bag_play'), str(small_bag), '--topics', '/nope'],
                         env=ros.env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "['/nope'] are not in" in out.stderr
    bag = tmp_path / 'custom'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/thing', 'foo_msgs/msg/Bar', msgdef='int32 x\n',
                                rihs01='RIHS01_' + '1' * 64)
        w.write(conn, T0_NS, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    out = subprocess.run([str(VENV_LIB / 'bag_play'), str(bag)], env=ros.env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "'foo_msgs/msg/Bar' cannot be imported" in out.stderr
    out = subprocess.run([str(VENV_LIB / 'bag_play'), str(tmp_path / 'absent')], env=ros.env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and 'does not exist' in out.stderr
