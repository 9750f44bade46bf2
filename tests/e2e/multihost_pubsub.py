"""Test-only publisher or subscriber of numbered JointState messages, run inside a namespace.

`sub` prints 'READY' once its subscription exists, 'MATCHED' once it sees a publisher and
'RECEIVED <n>' when it has `--count` messages or its deadline passed; `pub` waits for a
subscriber and for the `--go` file (the test creates it once the subscriber matched, so
neither side's discovery is still under way), publishes `--count` messages reliably and
prints 'SENT <n>'. Both start through the suite's `exo_msgs_py.node.init`, so
FASTRTPS_DEFAULT_PROFILES_FILE decides suite or plain set-up.
"""
from __future__ import annotations

import argparse
import os
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from exo_msgs_py.node import init as ros_init

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def _sub(node, opts: argparse.Namespace) -> None:
    seen: set = set()
    node.create_subscription(JointState, opts.topic, lambda m: seen.add(m.header.frame_id), QOS)
    print('READY', flush=True)
    deadline = time.monotonic() + opts.timeout
    matched = False
    while time.monotonic() < deadline and len(seen) < opts.count:
        rclpy.spin_once(node, timeout_sec=0.05)
        if not matched and node.count_publishers(opts.topic) >= 1:
            matched = True
            print('MATCHED', flush=True)
    print(f'RECEIVED {len(seen)}', flush=True)


def _pub(node, opts: argparse.Namespace) -> None:
    pub = node.create_publisher(JointState, opts.topic, QOS)
    deadline = time.monotonic() + opts.timeout
    while pub.get_subscription_count() < 1 or not os.path.exists(opts.go):
        if time.monotonic() > deadline:
            print('NO SUBSCRIBER', flush=True)
            return
        time.sleep(0.01)
    msg = JointState(name=['j1', 'j2', 'j3', 'j4'], position=[0.0] * 4)
    for k in range(opts.count):
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id = str(k)
        pub.publish(msg)
        time.sleep(1.0 / opts.rate_hz)
    pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))
    print(f'SENT {opts.count}', flush=True)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument('role', choices=('pub', 'sub'))
    p.add_argument('--topic', default='multihost_probe')
    p.add_argument('--count', type=int, default=120)
    p.add_argument('--rate-hz', type=float, default=100.0)
    p.add_argument('--timeout', type=float, default=40.0)
    p.add_argument('--go', default='', help='pub: start publishing once this file exists')
    opts = p.parse_args()
    ros_init()
    node = rclpy.create_node(f'multihost_{opts.role}_{os.getpid()}')
    try:
        (_pub if opts.role == 'pub' else _sub)(node, opts)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
