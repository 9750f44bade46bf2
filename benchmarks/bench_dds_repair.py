"""DDS repair of a lost plan: how late a trajectory arrives when its datagram was dropped.

A subscriber process (joint_trajectory, PLAN QoS, and a 16 kB JointState flood, STATE QoS) is
stopped for 0.5 s (SIGSTOP) while a publisher floods it at up to 2 kHz, so its UDP receive
buffer overflows; 0.25 s into the stop one 201-point trajectory is published. After SIGCONT the
delay until the trajectory is received is measured. A reliable Fast DDS writer resends a lost
sample only when its next heartbeat tells the reader what it missed: Fast DDS's default period
is 3 s, the suite's profiles set 100 ms (exo_msgs_py/fastdds_udp_*.xml). Two set-ups in the
same run, each for `--trials` stops:

  baseline   the suite's profile without its data_writer block (Fast DDS's heartbeat period)
  suite      the suite's profile as packaged

Prints the delays after SIGCONT (median, max) per set-up and the ratio suite / baseline. A plan
the joint_controller receives more than `command_timeout` (0.5 s) after its start is rejected
as stale, so the max is the figure that matters.

Usage: python benchmarks/bench_dds_repair.py [--trials 3]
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


def subscriber() -> None:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    from exo_msgs_py import qos
    rclpy.init()
    node = Node('repair_subscriber')
    node.create_subscription(JointTrajectory, 'joint_trajectory',
                             lambda m: print(f'PLAN {m.header.frame_id} {time.monotonic():.6f}',
                                             flush=True), qos.PLAN)
    node.create_subscription(JointState, 'flood', lambda m: None, qos.STATE)
    print('READY', flush=True)
    try:
        rclpy.spin(node)
    except Exception:
        pass


def publisher(sub_pid: int, trials: int) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from exo_msgs_py import qos
    rclpy.init()
    node = Node('repair_publisher')
    plan_pub = node.create_publisher(JointTrajectory, 'joint_trajectory', qos.PLAN)
    flood_pub = node.create_publisher(JointState, 'flood', qos.STATE)
    flood = JointState(name=['a'] * 4, position=[0.0] * 2000)
    plan = JointTrajectory(joint_names=list('abcd'))
    plan.points = [JointTrajectoryPoint(positions=[0.1] * 4, velocities=[0.0] * 4,
                                        accelerations=[0.0] * 4) for _ in range(201)]
    deadline = time.monotonic() + 30.0
    while (plan_pub.get_subscription_count() < 1 or flood_pub.get_subscription_count() < 1) \
            and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(1.0)
    for trial in range(trials):
        os.kill(sub_pid, signal.SIGSTOP)
        end = time.monotonic() + 0.5
        sent = False
        while time.monotonic() < end:
            flood_pub.publish(flood)
            if not sent and time.monotonic() > end - 0.25:
                plan.header.frame_id = str(trial)
                plan_pub.publish(plan)
                sent = True
            time.sleep(0.0005)
        os.kill(sub_pid, signal.SIGCONT)
        print(f'CONT {trial} {time.monotonic():.6f}', flush=True)
        # the next trial once the subscriber acknowledged the plan, at most 4 s
        end = time.monotonic() + 4.0
        while time.monotonic() < end and not plan_pub.wait_for_all_acked(Duration(seconds=0)):
            rclpy.spin_once(node, timeout_sec=0.02)
        time.sleep(0.2)


def run(profile: Path, trials: int, domain: int) -> list:
    """Delays [s] from SIGCONT to the plan's receipt, one per trial (inf: never arrived)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
               RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
    sub = subprocess.Popen([sys.executable, __file__, '--role', 'subscriber'], env=env,
                           stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == 'READY'
        pub = subprocess.run([sys.executable, __file__, '--role', 'publisher', '--sub-pid',
                              str(sub.pid), '--trials', str(trials)], env=env,
                             capture_output=True, text=True, timeout=60 + 5 * trials)
    finally:
        os.kill(sub.pid, signal.SIGCONT)
        sub.terminate()
        received = sub.communicate(timeout=10)[0]
    cont = {int(m[1]): float(m[2]) for m in re.finditer(r'CONT (\d+) ([\d.]+)', pub.stdout)}
    got = {int(m[1]): float(m[2]) for m in re.finditer(r'PLAN (\d+) ([\d.]+)', received)}
    return [got[k] - cont[k] if k in got else float('inf') for k in sorted(cont)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--trials', type=int, default=3)
    ap.add_argument('--role', choices=['subscriber', 'publisher'], help=argparse.SUPPRESS)
    ap.add_argument('--sub-pid', type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role == 'subscriber':
        subscriber()
        return 0
    if args.role == 'publisher':
        publisher(args.sub_pid, args.trials)
        return 0
    text = PROFILE_PATH.read_text()
    baseline_text = re.sub(r'\s*<!--(?:(?!-->).)*-->\s*<data_writer.*?</data_writer>', '',
                           text, flags=re.S)
    assert '<data_writer' in text and '<data_writer' not in baseline_text
    domain = 120 + os.getpid() % 60
    with tempfile.TemporaryDirectory() as tmp:
        baseline_profile = Path(tmp) / 'baseline.xml'
        baseline_profile.write_text(baseline_text)
        results = {'baseline': run(baseline_profile, args.trials, domain),
                   'suite': run(PROFILE_PATH, args.trials, domain)}
    print(f'lost-plan repair after a 0.5 s stop under a flood, {args.trials} trials per set-up')
    print(f'{"set-up":10s} {"median [s]":>11s} {"max [s]":>9s}  delays [s]')
    for name, d in results.items():
        print(f'{name:10s} {np.median(d):11.3f} {max(d):9.3f}  '
              + ' '.join(f'{x:.3f}' for x in d))
    ratio = max(results['suite']) / max(results['baseline'])
    print(f'max delay suite / baseline: {ratio:.2f}; the joint_controller rejects a plan '
          f'later than 0.5 s: suite max {"PASS" if max(results["suite"]) < 0.5 else "FAIL"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
