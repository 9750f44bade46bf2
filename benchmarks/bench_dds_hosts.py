"""DDS across hosts: state age and command delay of the bridge <-> controller loop, one host
against two.

Two network namespaces joined by a veth pair stand for the exoskeleton's computer and the
workstation (tests/e2e/multihost_netns.py; needs root). The hardware_bridge (rehab4 sim,
200 Hz, left disabled so nothing moves) and the joint_controller (VSDH, 200 Hz) stream for
`--seconds` (default 20) while two probe processes take the rmw receive timestamp of each
message: one beside the controller on joint_states (state age = receipt - the bridge's header
stamp) and one beside the bridge on joint_command (command delay = receipt - the controller's
header stamp). Both namespaces share one kernel clock, so the differences need no clock sync.

Three set-ups in the same run:
  baseline (1 host, LOCALHOST)  every process in one namespace, user data on UDP loopback
  1 host, SUBNET                every process in one namespace, the suite's interfaces profile
  2 hosts, SUBNET               bridge and its probe in one namespace, controller and its
                                probe in the other
Prints median / p99 of both delays per set-up, and the ratios against the baseline.

Usage: python benchmarks/bench_dds_hosts.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
sys.path.insert(0, str(ROOT / 'tests' / 'e2e'))
SCENARIO = ROOT / 'exo_description' / 'config' / 'scenarios' / 'paper001_reach.yaml'
NODES = {'hardware_bridge': 'exo_hardware', 'joint_controller': 'exo_controller'}


def _probe(topic: str, seconds: float, out: str) -> None:
    """Record rmw receive time - header stamp [ns] of `topic` for `seconds` after the first."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from exo_msgs_py import qos
    from exo_msgs_py.node import init as ros_init
    ros_init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'bench_dds_probe_{topic}')
    ages: list = []

    def on_message(msg, info) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        ages.append(info['received_timestamp'] - stamp)
    node.create_subscription(JointState, topic, on_message,
                             qos.STATE if topic == 'joint_states' else qos.COMMAND)
    deadline = time.monotonic() + 120.0
    while not ages and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if ages:
        print('FIRST', flush=True)
        ages.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    np.savetxt(out, np.asarray(ages, dtype=np.int64), fmt='%d')
    print(f'DONE {len(ages)}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _env(domain_id: int, discovery: str) -> dict:
    from ros_harness import ros_env

    from exo_msgs_py.dds import PROFILE_ENV
    env = ros_env(domain_id)
    for name in (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_STATIC_PEERS',
                 'ROS_LOCALHOST_ONLY'):
        env.pop(name, None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    return env


def _wait_line(log: Path, prefix: str, timeout_s: float, proc: subprocess.Popen) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in log.read_text(errors='replace').splitlines():
            if line.startswith(prefix):
                return line
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise RuntimeError(f'no {prefix!r} in {log}:\n{log.read_text(errors="replace")[-3000:]}')


def measure(label: str, bridge_host, controller_host, discovery: str, seconds: float,
            tmp: Path) -> dict:
    """Run bridge, controller and both probes; return the delays [ms] per topic."""
    from ros_harness import find_executable, pick_domain_id
    env = _env(pick_domain_id(), discovery)
    doc = yaml.safe_load(SCENARIO.read_text())
    procs = []

    def spawn(name: str, host, argv: list) -> tuple:
        log = tmp / f'{label}_{name}.log'
        p = subprocess.Popen(host.argv(argv), env=env, stdout=open(log, 'wb'),
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True)
        procs.append(p)
        return p, log
    try:
        for node, host in (('hardware_bridge', bridge_host), ('joint_controller', controller_host)):
            pfile = tmp / f'{label}_{node}.yaml'
            pfile.write_text(yaml.safe_dump({'/**': doc[node]}))
            spawn(node, host, [find_executable(NODES[node], node), '--ros-args', '--params-file',
                               pfile, '-r', f'__node:={node}'])
        probes = {topic: (spawn(f'probe_{topic}', host,
                                [sys.executable, __file__, '--role', 'probe', '--topic', topic,
                                 '--seconds', seconds, '--out', tmp / f'{label}_{topic}.txt']))
                  for topic, host in (('joint_states', controller_host),
                                      ('joint_command', bridge_host))}
        for topic, (p, log) in probes.items():
            _wait_line(log, 'DONE', seconds + 150.0, p)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(15.0)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5.0)
    return {topic: np.atleast_1d(np.loadtxt(tmp / f'{label}_{topic}.txt')) * 1e-6
            for topic in probes}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--seconds', type=float, default=20.0,
                   help='measured stream length per set-up [s]')
    p.add_argument('--role', choices=('bench', 'probe'), default='bench')
    p.add_argument('--topic', default='joint_states')
    p.add_argument('--out', default='')
    opts, _ = p.parse_known_args()
    if opts.role == 'probe':
        _probe(opts.topic, opts.seconds, opts.out)
        return 0
    import multihost_netns
    reason = multihost_netns.unavailable()
    if reason:
        print(f'bench_dds_hosts: skipped, two network namespaces are needed: {reason}')
        return 0
    tmp = Path(tempfile.mkdtemp(prefix='bench_dds_hosts_'))
    pair = multihost_netns.HostPair.create()
    try:
        runs = {'baseline (1 host, LOCALHOST)': measure('base', pair.exo, pair.exo, 'LOCALHOST',
                                                        opts.seconds, tmp),
                '1 host, SUBNET': measure('sub1', pair.exo, pair.exo, 'SUBNET', opts.seconds, tmp),
                '2 hosts, SUBNET': measure('sub2', pair.exo, pair.ws, 'SUBNET', opts.seconds, tmp)}
    finally:
        pair.destroy()
        shutil.rmtree(tmp, ignore_errors=True)
    base = next(iter(runs.values()))
    what = {'joint_states': 'state age (bridge stamp -> receipt beside the controller)',
            'joint_command': 'command delay (controller stamp -> receipt beside the bridge)'}
    for topic, title in what.items():
        b_med, b_p99 = np.median(base[topic]), np.percentile(base[topic], 99)
        print(f'{title}, {opts.seconds:g} s per set-up:')
        for label, res in runs.items():
            d = res[topic]
            med, p99 = np.median(d), np.percentile(d, 99)
            print(f'  {label:30s} n={d.size:5d}  median {med:6.2f} ms  p99 {p99:6.2f} ms  '
                  f'max {d.max():7.2f} ms  ratio to baseline: median {med / b_med:4.2f}, '
                  f'p99 {p99 / b_p99:4.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
