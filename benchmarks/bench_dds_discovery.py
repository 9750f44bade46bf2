"""DDS discovery of a new writer: how late a plan from a freshly started process arrives.

A planner or a recorder is often started after the joint_controller is up, and publishes soon
after. Its writer reaches the running subscriber only once the two participants have
discovered each other; a plan published before that arrives when they match (PLAN QoS is
transient local), which can be after its start time, and the joint_controller rejects a plan
that arrives more than `command_timeout` (0.5 s) after its start as stale.

One subscriber process (joint_trajectory, PLAN QoS) and two background processes (200 Hz
JointState traffic, like a bridge and a controller) run; each trial starts a new publisher
process, which publishes one 301-point trajectory 0.3 s after creating its writer and reports
how many subscribers its writer had matched by then. Two set-ups in the same run:

  baseline   the suite's profile without its <builtin> block (Fast DDS's 3 s announcement period)
  suite      the suite's profile as packaged (participants announce every 0.5 s)

Prints, per set-up, the delays from publish to receipt (median, max), the trials whose writer
had matched no subscriber at publish, and the ratio of the max delays suite / baseline.

Usage: python benchmarks/bench_dds_discovery.py [--trials 5]
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exo_msgs_py.dds import PROFILE_PATH

PUBLISH_AFTER_S = 0.3


def subscriber() -> None:
    import rclpy
    from rclpy.node import Node
    from trajectory_msgs.msg import JointTrajectory
    from exo_msgs_py import qos
    rclpy.init()
    node = Node('discovery_subscriber')
    node.create_subscription(JointTrajectory, 'joint_trajectory',
                             lambda m: print(f'PLAN {m.header.frame_id} {time.monotonic():.6f}',
                                             flush=True), qos.PLAN)
    print('READY', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):
        pass


def background(index: int) -> None:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from exo_msgs_py import qos
    rclpy.init()
    node = Node(f'discovery_background_{index}')
    pub = node.create_publisher(JointState, f'traffic_{index}', qos.STATE)
    node.create_subscription(JointState, f'traffic_{1 - index}', lambda m: None, qos.STATE)
    msg = JointState(name=list('abcd'), position=[0.0] * 4)
    node.create_timer(0.005, lambda: pub.publish(msg))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):
        pass


def publisher(trial: int) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from exo_msgs_py import qos
    rclpy.init()
    node = Node('discovery_publisher')
    pub = node.create_publisher(JointTrajectory, 'joint_trajectory', qos.PLAN)
    plan = JointTrajectory(joint_names=list('abcd'))
    plan.header.frame_id = str(trial)
    plan.points = [JointTrajectoryPoint(positions=[0.1] * 4, velocities=[0.0] * 4,
                                        accelerations=[0.0] * 4) for _ in range(301)]
    end = time.monotonic() + PUBLISH_AFTER_S
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    print(f'SENT {trial} {time.monotonic():.6f} {pub.get_subscription_count()}', flush=True)
    pub.publish(plan)
    # stays up until the subscriber acknowledged the plan (a plan published before the match
    # comes with it), at most 3.5 s
    end = time.monotonic() + 3.5
    while time.monotonic() < end and not (pub.get_subscription_count() > 0 and
                                          pub.wait_for_all_acked(Duration(seconds=0))):
        rclpy.spin_once(node, timeout_sec=0.02)


def _reap(p: subprocess.Popen, waited: bool = False) -> str:
    """Wait for a process sent SIGINT; one still up after 10 s is killed (a participant that
    hangs on its way out: the subscriber, once, in a `make bench` run right after the test
    suite). Returns its unread stdout."""
    if not waited:
        try:
            p.wait(timeout=10)
            return ''
        except subprocess.TimeoutExpired:
            pass
    role = ' '.join(map(str, p.args[3:]))
    print(f'({role}, pid {p.pid}: still running 10 s after SIGINT, killed)', flush=True)
    p.kill()
    out = p.communicate()[0]
    return out or ''


def run(profile: Path, trials: int, domain: int) -> list:
    """(delay from publish to receipt [s] (inf: never arrived), matched at publish) per trial."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
               RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
    role = [sys.executable, __file__, '--role']
    sub = subprocess.Popen([*role, 'subscriber'], env=env, stdout=subprocess.PIPE, text=True)
    others = [subprocess.Popen([*role, 'background', '--index', str(i)], env=env)
              for i in range(2)]
    sent = []
    try:
        assert sub.stdout.readline().strip() == 'READY'
        time.sleep(2.0)
        for trial in range(trials):
            out = subprocess.run([*role, 'publisher', '--index', str(trial)], env=env,
                                 capture_output=True, text=True, timeout=60).stdout
            sent += re.findall(r'SENT (\d+) ([\d.]+) (\d+)', out)
    finally:
        for p in others + [sub]:
            p.send_signal(signal.SIGINT)
        for p in others:
            _reap(p)
        try:
            received = sub.communicate(timeout=10)[0]
        except subprocess.TimeoutExpired:   # its PLAN lines were flushed as they came
            received = _reap(sub, waited=True)
    got = {int(m[1]): float(m[2]) for m in re.finditer(r'PLAN (\d+) ([\d.]+)', received)}
    return [(got[int(k)] - float(t) if int(k) in got else float('inf'), int(n))
            for k, t, n in sent]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--trials', type=int, default=20)
    ap.add_argument('--soak', action='store_true', help='50 trials per set-up')
    ap.add_argument('--role', choices=['subscriber', 'background', 'publisher'],
                    help=argparse.SUPPRESS)
    ap.add_argument('--index', type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role == 'subscriber':
        subscriber()
        return 0
    if args.role == 'background':
        background(args.index)
        return 0
    if args.role == 'publisher':
        publisher(args.index)
        return 0
    trials = 50 if args.soak else args.trials
    text = PROFILE_PATH.read_text()
    baseline_text = re.sub(r'\s*<!--(?:(?!-->).)*-->\s*<builtin>.*?</builtin>', '', text,
                           flags=re.S)
    assert '<leaseAnnouncement>' in text and '<builtin>' not in baseline_text
    domain = 60 + os.getpid() % 60
    with tempfile.TemporaryDirectory() as tmp:
        baseline_profile = Path(tmp) / 'baseline.xml'
        baseline_profile.write_text(baseline_text)
        results = {'baseline': run(baseline_profile, trials, domain),
                   'suite': run(PROFILE_PATH, trials, domain)}
    print(f'a plan published {PUBLISH_AFTER_S} s after a new process created its writer, '
          f'{trials} trials per set-up')
    print(f'{"set-up":10s} {"median [s]":>11s} {"max [s]":>9s} {"> 0.5 s":>8s} '
          f'{"unmatched":>10s}  delays [s]')
    for name, rows in results.items():
        d = [r[0] for r in rows]
        print(f'{name:10s} {np.median(d):11.3f} {max(d):9.3f} {sum(x > 0.5 for x in d):8d} '
              f'{sum(r[1] == 0 for r in rows):10d}  ' + ' '.join(f'{x:.3f}' for x in d))
    worst = {name: max(r[0] for r in rows) for name, rows in results.items()}
    print(f'max delay suite / baseline: {worst["suite"] / worst["baseline"]:.2f}; the '
          f'joint_controller rejects a plan more than 0.5 s after its start, and the planner '
          f'stamps the start 0.5 s after publishing: suite max '
          f'{"PASS" if worst["suite"] < 0.5 else "FAIL"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
