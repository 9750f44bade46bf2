"""Test-only publisher process: sensor_msgs/JointState at a fixed rate with a sequence number.

header.frame_id carries the sequence number (0, 1, ...), header.stamp the wall-clock publish
time. Prints 'READY' once publishing starts and 'SENT <n>' when it stops (SIGINT, SIGTERM or
--seconds), so the test can count what must be in the bag.
"""
import argparse
import faulthandler
import math
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from exo_msgs_py.node import init as ros_init

# Reliable with a deep history: after a VM stall the loop publishes its backlog in a burst, and
# a keep-last writer shorter than the burst would overwrite samples the recorder has not
# acknowledged yet, a loss on the writer side that no recorder can undo.
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument('--topic', default='joint_states')
    p.add_argument('--rate-hz', type=float, default=500.0)
    p.add_argument('--seconds', type=float, default=0.0, help='0: until SIGINT')
    p.add_argument('--wait-subscribers', type=int, default=1)
    p.add_argument('--stamps-out', help='write the publish stamps [ns] (one per line) here')
    opts = p.parse_args()
    # a stuck publisher can be asked where it is: the test sends SIGUSR1 before it kills
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    ros_init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'bag_test_publisher_{opts.topic}')
    pub = node.create_publisher(JointState, opts.topic, QOS)
    sent = 0
    stamps = []
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < opts.wait_subscribers:
            if time.monotonic() > deadline or stop:
                print('NO SUBSCRIBER', flush=True)
                return
            time.sleep(0.01)
        print('READY', flush=True)
        msg = JointState(name=['j1', 'j2', 'j3', 'j4'])
        period = 1.0 / opts.rate_hz
        t0 = time.monotonic()
        while rclpy.ok() and not stop:
            now = time.monotonic()
            if opts.seconds and now - t0 >= opts.seconds:
                break
            target = t0 + sent * period
            if now < target:
                time.sleep(target - now)
                continue
            stamp = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = str(sent)
            x = sent * period
            msg.position = [math.sin(x), math.cos(x), 0.5 * x, -x]
            msg.velocity = [math.cos(x), -math.sin(x), 0.5, -1.0]
            pub.publish(msg)
            stamps.append(stamp)
            sent += 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
        if opts.stamps_out:
            with open(opts.stamps_out, 'w') as f:
                f.write(''.join(f'{s}\n' for s in stamps))
        print(f'SENT {sent}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
