"""record + info + play through real processes over DDS.

Two publisher processes send sensor_msgs/JointState on joint_states and joint_command at
500 Hz for 10 s with a sequence number in header.frame_id; bag_record must hold every one of
them, readable with plain rosbags; bag_info must report the counts; bag_play must deliver all
of them again, in order, with the recorded spacing (timing figures are printed, only a
generous sanity bound is asserted).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import read_seqs, start_publisher, stop_publisher, wait_for_text
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from exo_msgs_py.bag import bag_info

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'
TOPICS = ('/joint_states', '/joint_command')
RATE_HZ = 500.0
SECONDS = 10.0


def _timing_errors(recorded_ns: np.ndarray, played_ns: np.ndarray) -> tuple:
    """|inter-message interval error| [ms] and |drift from the recorded schedule| [ms]."""
    interval = np.abs(np.diff(played_ns) - np.diff(recorded_ns)) * 1e-6
    drift = np.abs((played_ns - played_ns[0]) - (recorded_ns - recorded_ns[0])) * 1e-6
    return interval, drift


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('storage', ['mcap'])
def test_record_10s_at_500hz_then_play_back_everything_in_order(ros, tmp_path, storage):
    bag = tmp_path / 'run'
    rec = ros.start('exo_msgs_py', 'bag_record',
                    args=('joint_states', 'joint_command', '-o', str(bag), '-s', storage))
    wait_for_text(rec.log_path, 'Recording to', 30.0, rec.proc)
    logs = {t: tmp_path / f'pub{t.replace("/", "_")}.log' for t in TOPICS}
    pubs = {t: start_publisher(ros.env, logs[t], '--topic', t.lstrip('/'), '--rate-hz',
                               str(RATE_HZ), '--seconds', str(SECONDS)) for t in TOPICS}
    for t, p in pubs.items():
        p.wait(SECONDS + 60.0)
    sent = {t: stop_publisher(p, logs[t]) for t, p in pubs.items()}
    assert rec.stop(20.0) == 0, rec.log()
    assert all(n >= 0.9 * RATE_HZ * SECONDS for n in sent.values()), sent

    # every message, once, in order, readable by rosbags; info agrees
    recorded = {}
    for t in TOPICS:
        rows = read_seqs(bag, t)
        assert [s for s, _, _ in rows] == list(range(sent[t])), f'{t}: sent {sent[t]}'
        recorded[t] = np.array([ts for _, _, ts in rows], dtype=np.int64)
    info = bag_info(bag)
    assert info.storage == storage
    assert {t.name: t.count for t in info.topics} == sent
    assert info.message_count == sum(sent.values())
    q = info.topic('/joint_states').offered_qos_profiles[0]
    assert q.reliability.name == 'RELIABLE' and q.durability.name == 'VOLATILE'
    assert info.topic('/joint_states').type_description_hash.startswith('RIHS01_')
    out = subprocess.run([str(VENV_LIB / 'bag_info'), str(bag)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    for t in TOPICS:
        assert f'Topic: {t} | Type: sensor_msgs/msg/JointState | Count: {sent[t]}' in out.stdout
    print(out.stdout)

    # play back: every message arrives, in order, with the recorded spacing
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                     reliability=ReliabilityPolicy.RELIABLE)
    got = {t: [] for t in TOPICS}
    for t in TOPICS:
        ros.node.create_subscription(
            JointState, t, lambda m, i, t=t: got[t].append(
                (int(m.header.frame_id), i['received_timestamp'])), qos)
    play = ros.start('exo_msgs_py', 'bag_play', args=(str(bag), '--wait-for-subscribers', '30'))
    ros.wait_for(lambda: play.returncode is not None, SECONDS + 60.0, 'bag_play to finish')
    assert play.returncode == 0, play.log()
    ros.wait_for(lambda: all(len(got[t]) >= sent[t] for t in TOPICS), 30.0,
                 'every played message')
    for t in TOPICS:
        assert [s for s, _ in got[t]] == list(range(sent[t])), f'{t}: order or loss'
        played = np.array([r for _, r in got[t]], dtype=np.int64)
        interval, drift = _timing_errors(recorded[t], played)
        span_ratio = (played[-1] - played[0]) / (recorded[t][-1] - recorded[t][0])
        print(f'{t}: inter-message timing error median {np.median(interval):.3f} ms, '
              f'p99 {np.percentile(interval, 99):.3f} ms; drift median {np.median(drift):.3f} '
              f'ms, p99 {np.percentile(drift, 99):.3f} ms; span ratio {span_ratio:.4f}')
        assert 0.5 < span_ratio < 2.0


@pytest.mark.ros
def test_record_all_matches_transient_local_and_sigterm_closes_the_bag(ros, tmp_path):
    """A latched topic published before the recorder starts is still recorded (transient local
    subscription), its offered QoS is stored, and SIGTERM leaves a complete bag."""
    import signal
    import sqlite3

    from std_msgs.msg import String

    from exo_msgs_py import qos as exo_qos
    pub = ros.node.create_publisher(String, 'robot_description', exo_qos.DESCRIPTION)
    pub.publish(String(data='<robot name="x"/>'))
    bag = tmp_path / 'all'
    rec = ros.start('exo_msgs_py', 'bag_record', args=('--all', '-o', str(bag), '-s', 'sqlite3'))
    ros.wait_for(lambda: "Subscribed to topic '/robot_description'" in rec.log(), 30.0,
                 'the recorder to find /robot_description')
    def flushed_descriptions() -> int:   # read what the recorder has committed so far
        try:
            with sqlite3.connect(f'file:{bag / "all.db3"}?mode=ro', uri=True) as db:
                return db.execute('SELECT COUNT(*) FROM messages JOIN topics ON topic_id = '
                                  'topics.id WHERE name = ?', ('/robot_description',)
                                  ).fetchone()[0]
        except sqlite3.Error:
            return 0
    ros.wait_for(lambda: flushed_descriptions() == 1, 30.0, 'the latched message in the db')
    rec.send_signal(signal.SIGTERM)
    ros.wait_for(lambda: rec.returncode is not None, 30.0, 'the recorder to exit')
    assert rec.returncode == 0, rec.log()
    info = bag_info(bag)
    desc = info.topic('/robot_description')
    assert desc.count == 1 and desc.type == 'std_msgs/msg/String'
    assert desc.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
    assert '/rosout' in {t.name for t in info.topics}


@pytest.mark.ros
def test_record_with_a_duration_stops_by_itself_with_a_complete_bag(ros, tmp_path):
    bag = tmp_path / 'timed'
    rec = ros.start('exo_msgs_py', 'bag_record', args=('joint_states', '-d', '1.0', '-o',
                                                       str(bag)))
    ros.wait_for(lambda: rec.returncode is not None, 30.0, 'the recorder to stop')
    assert rec.returncode == 0, rec.log()
    info = bag_info(bag)
    assert info.storage == 'mcap' and info.message_count == 0 and info.topics == ()


@pytest.mark.ros
def test_sigint_with_a_live_publisher_ends_the_recording_at_the_signal(ros, tmp_path):
    """Ctrl-C records what was received before it and stops: a publisher still sending at
    500 Hz neither keeps the recorder running nor adds messages after the signal."""
    import signal
    import time

    bag = tmp_path / 'ctrl_c'
    pub = start_publisher(ros.env, tmp_path / 'pub.log', '--rate-hz', '500')
    rec = ros.start('exo_msgs_py', 'bag_record', args=('joint_states', '-o', str(bag)))
    try:
        ros.wait_for(lambda: "Subscribed to topic '/joint_states'" in rec.log(), 30.0,
                     'the recorder to subscribe')
        ros.wait_for(lambda: (bag / 'ctrl_c.mcap').is_file()
                     and (bag / 'ctrl_c.mcap').stat().st_size > 20000, 30.0, 'data in the bag')
        sent_ns = time.time_ns()
        rec.send_signal(signal.SIGINT)
        ros.wait_for(lambda: rec.returncode is not None, 30.0, 'the recorder to exit')
        exited_s = (time.time_ns() - sent_ns) * 1e-9
    finally:
        stop_publisher(pub, tmp_path / 'pub.log')
    assert rec.returncode == 0, rec.log()
    last_ns = max(stamp for _, stamp, _ in read_seqs(bag))
    print(f'recorder exited {exited_s:.2f} s after SIGINT; last message published '
          f'{(last_ns - sent_ns) * 1e-3:.0f} us after it')
    assert last_ns <= sent_ns + 200_000_000      # signal delivery, not 10 s of drain
    assert exited_s < 5.0


@pytest.mark.ros
def test_a_recorder_behind_by_seconds_and_stalled_during_its_drain_keeps_every_message(
        ros, tmp_path):
    """A recorder starved of CPU (here: stopped 1.5 s, a 750-message backlog at 500 Hz) and
    then stalled 60 ms of every 100 ms while it drains after Ctrl-C still writes every message
    published before the signal; its stalls do not end the drain."""
    import signal
    import time

    bag = tmp_path / 'behind'
    pub = start_publisher(ros.env, tmp_path / 'pub.log', '--rate-hz', '500')
    rec = ros.start('exo_msgs_py', 'bag_record', args=('joint_states', '-o', str(bag)))
    try:
        ros.wait_for(lambda: "Subscribed to topic '/joint_states'" in rec.log(), 30.0,
                     'the recorder to subscribe')
        ros.wait_for(lambda: (bag / 'behind.mcap').is_file()
                     and (bag / 'behind.mcap').stat().st_size > 20000, 30.0, 'data in the bag')
        rec.proc.send_signal(signal.SIGSTOP)
        behind_until = time.monotonic() + 1.5
        ros.wait_for(lambda: time.monotonic() >= behind_until, 5.0, 'the backlog')
        sent_ns = time.time_ns()
        rec.proc.send_signal(signal.SIGINT)         # delivered at the SIGCONT below
        while rec.proc.poll() is None and time.time_ns() - sent_ns < 15e9:
            rec.proc.send_signal(signal.SIGCONT)
            resume_until = time.monotonic() + 0.04
            ros.wait_for(lambda: time.monotonic() >= resume_until, 5.0, 'a running slice')
            if rec.proc.poll() is not None:
                break
            rec.proc.send_signal(signal.SIGSTOP)
            stall_until = time.monotonic() + 0.06
            ros.wait_for(lambda: time.monotonic() >= stall_until, 5.0, 'a stall')
        rec.proc.send_signal(signal.SIGCONT)
        ros.wait_for(lambda: rec.returncode is not None, 30.0, 'the recorder to exit')
    finally:
        stop_publisher(pub, tmp_path / 'pub.log')
    assert rec.returncode == 0, rec.log()
    rows = read_seqs(bag)
    seqs = [s for s, _, _ in rows]
    before = [s for s, stamp, _ in rows if stamp <= sent_ns]
    print(f'{len(seqs)} messages recorded, {len(before)} published before the signal, '
          f'the last {(max(stamp for _, stamp, _ in rows) - sent_ns) * 1e-3:.0f} us after it')
    assert seqs == list(range(len(seqs))), 'a gap or a reordering in the bag'
    assert len(before) >= 0.9 * 500 * 2.0       # the 1.5 s backlog and what came before it


def test_a_bad_realtime_priority_is_refused_naming_the_option():
    out = subprocess.run([str(VENV_LIB / 'bag_record'), 'joint_states', '--realtime-priority',
                          '120'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert '--realtime-priority 120 must be in 0..99' in out.stderr
