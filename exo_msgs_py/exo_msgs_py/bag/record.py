"""The recorder node: subscribe raw (CDR bytes, no decode), write with the receive time.

Topics are found in the graph (polled every `discovery_period_s`, as rosbag2 does), either the
named ones or all of them; each is subscribed once a publisher is seen, with a QoS compatible
with every publisher (`qos.subscription_qos`) and the publishers' offered profiles stored in
the bag. Flushing follows the `BagWriter` policy; SIGINT/SIGTERM/duration end close the bag.
"""
from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..node import init as ros_init
from .errors import BagError, UnknownTypeError
from .qos import DEFAULT_DEPTH, subscription_qos, to_bag_qos
from .types import message_class
from .writer import BagWriter

__all__ = ['Recorder', 'record', 'split_ros_args']


def split_ros_args(args: Sequence[str]) -> tuple:
    """(tool arguments, ROS arguments from the first --ros-args on) of a command line."""
    args = list(args)
    if '--ros-args' in args:
        i = args.index('--ros-args')
        return args[:i], args[i:]
    return args, []


class Recorder(Node):
    """Subscribes to topics as they appear and writes their raw messages to a `BagWriter`."""

    def __init__(self, writer: BagWriter, topics: Optional[Sequence[str]] = None,
                 depth: int = DEFAULT_DEPTH, discovery_period_s: float = 0.1,
                 node_name: str = 'bag_recorder') -> None:
        super().__init__(node_name)
        self.writer = writer
        self.depth = depth
        self._wanted = None if not topics else {self.resolve_topic_name(t) for t in topics}
        self._recording: dict = {}
        self._skipped: set = set()
        self.received = 0
        self.stop_ns: Optional[int] = None   # set on a stop request (the receive clock)
        self.create_timer(discovery_period_s, self._discover)
        self.create_timer(min(0.1, writer.flush_interval_s / 4.0), writer.maybe_flush)
        self._discover()

    @property
    def recorded_topics(self) -> list:
        return sorted(self._recording)

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._recording or name in self._skipped:
                continue
            if self._wanted is not None and name not in self._wanted:
                continue
            if len(types) != 1:
                self.get_logger().warning(f'topic {name} has several types {types}; not recorded')
                self._skipped.add(name)
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            msgtype = types[0]
            try:
                msg_cls = message_class(msgtype)
                type_hash = str(publishers[0].topic_type_hash)
                conn = self.writer.add_topic(
                    name, msgtype, [to_bag_qos(p.qos_profile) for p in publishers],
                    type_hash=type_hash if type_hash.startswith('RIHS01_')
                    and type_hash[7:].strip('0') else None)
            except (UnknownTypeError, BagError) as err:
                self.get_logger().error(f'topic {name} not recorded: {err}')
                self._skipped.add(name)
                continue
            write = self.writer.write

            def on_message(data: bytes, info: dict, conn=conn) -> None:
                received_ns = info.get('received_timestamp') or time.time_ns()
                if self.stop_ns is not None and \
                        (info.get('source_timestamp') or received_ns) > self.stop_ns:
                    return             # published after the stop request: not part of the run
                write(conn, received_ns, data)
                self.received += 1

            self._recording[name] = self.create_subscription(
                msg_cls, name, on_message,
                subscription_qos([p.qos_profile for p in publishers], self.depth), raw=True)
            self.get_logger().info(f"Subscribed to topic '{name}' ({msgtype})")


def record(output: Path | str, topics: Optional[Sequence[str]] = None, storage: str = 'mcap',
           duration_s: Optional[float] = None, flush_interval_s: float = 0.5,
           flush_bytes: int = 4 * 2**20, depth: int = DEFAULT_DEPTH,
           args: Optional[list] = None, drain_s: float = 10.0) -> int:
    """Record until `duration_s` has passed or SIGINT/SIGTERM; returns the message count.

    On a stop request the messages published before it (their source timestamp; a recorder
    starved of CPU may take them seconds later) are still taken and written, for up to
    `drain_s`, until 50 ms pass without one; what was published after the request is not
    recorded, so a live publisher cannot keep the recorder running.
    """
    stop = []

    def request_stop(signum, _frame) -> None:
        stop.append(time.time_ns())       # the clock of the DDS receive timestamps

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        writer = BagWriter(output, storage, flush_interval_s, flush_bytes)
    except BaseException:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        raise
    node = None
    try:
        ros_init(args, signal_handler_options=SignalHandlerOptions.NO)
        node = Recorder(writer, topics, depth)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.get_logger().info(f'Recording to {writer.path} ({storage}); topics: '
                               f'{"all" if not topics else ", ".join(topics)}')
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not stop and rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        node.stop_ns = stop[0] if stop else time.time_ns()
        now = last = time.monotonic()
        drain_end, seen = now + drain_s, node.received
        while rclpy.ok() and now < drain_end and now - last < 0.05:
            executor.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            if node.received != seen:
                seen, last = node.received, now
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        writer.close()
        count = writer.message_count
        print(f'Recorded {count} messages on {len(node.recorded_topics) if node else 0} topics '
              f'to {writer.path}', file=sys.stderr, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return count
