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

from .. import realtime
from ..node import init as ros_init
from .errors import BagError, UnknownTypeError
from .qos import DEFAULT_DEPTH, subscription_qos, to_bag_qos
from .types import message_class
from .writer import BagWriter

__all__ = ['DEFAULT_REALTIME_PRIORITY', 'Recorder', 'record', 'split_ros_args']

# empty 10 ms waits that end a drain: three of the suite's 100 ms reliable heartbeats, so a
# sample lost in a full socket buffer is resent before the recorder gives up on it
DRAIN_IDLE_WAITS = 30
# SCHED_FIFO of every thread: above every normal process, below the loops' 50. At normal
# priority between three real-time processes on two cores the recorder was starved long enough
# for its socket to overflow (0.27-0.29 s gaps in joint_states, the writers' history too short
# to repair them); with only its DDS threads at FIFO it still once lost 0.8-1.5 s of every
# stream at once (likely a receive thread waiting on a lock the starved Python thread held)
DEFAULT_REALTIME_PRIORITY = 20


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
        self.taken = 0                       # every message taken, recorded or not
        self.stop_ns: Optional[int] = None   # set on a stop request (the receive clock)
        self._caught_up: set = set()         # topics that delivered a message after stop_ns
        self._last_ns: dict = {}             # topic -> source stamps of its latest messages
        self._newest_ns = 0                  # the latest source stamp taken on any topic
        self.create_timer(discovery_period_s, self._discover)
        self.create_timer(min(0.1, writer.flush_interval_s / 4.0), writer.maybe_flush)
        self._discover()

    @property
    def recorded_topics(self) -> list:
        return sorted(self._recording)

    def _take(self, conn, name: str, data: bytes, info: dict) -> None:
        received_ns = info.get('received_timestamp') or time.time_ns()
        source_ns = info.get('source_timestamp') or received_ns
        self.taken += 1
        self._newest_ns = max(self._newest_ns, source_ns)
        if self.stop_ns is not None and source_ns > self.stop_ns:
            self._caught_up.add(name)  # published after the stop request: not part of the run
            return
        self.writer.write(conn, received_ns, data)
        self.received += 1
        recent = self._last_ns.setdefault(name, [])
        recent.append(source_ns)
        del recent[:-3]

    def caught_up(self) -> bool:
        """After a stop request: every streaming topic (its last three messages within 0.5 s,
        the latest within 1 s of the newest on any topic) has delivered a message published
        after the request, so nothing published before it is still queued for that topic."""
        streaming = {name for name, recent in self._last_ns.items()
                     if len(recent) == 3 and recent[2] - recent[0] < 500_000_000
                     and recent[2] > self._newest_ns - 1_000_000_000}
        return streaming <= self._caught_up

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

            def on_message(data: bytes, info: dict, conn=conn, name=name) -> None:
                self._take(conn, name, data, info)
                # the executor wakes once per message (0.8-0.9 ms each measured here at 200 Hz);
                # a recorder that fell behind takes its whole backlog in this one wake
                sub = self._recording[name]
                with sub.handle:
                    for _ in range(self.depth):
                        taken = sub.handle.take_message(sub.msg_type, True)
                        if taken is None:
                            break
                        self._take(conn, name, *taken)

            self._recording[name] = self.create_subscription(
                msg_cls, name, on_message,
                subscription_qos([p.qos_profile for p in publishers], self.depth), raw=True)
            self.get_logger().info(f"Subscribed to topic '{name}' ({msgtype})")


def record(output: Path | str, topics: Optional[Sequence[str]] = None, storage: str = 'mcap',
           duration_s: Optional[float] = None, flush_interval_s: float = 0.5,
           flush_bytes: int = 4 * 2**20, depth: int = DEFAULT_DEPTH,
           args: Optional[list] = None, drain_s: float = 10.0,
           realtime_priority: int = DEFAULT_REALTIME_PRIORITY) -> int:
    """Record until `duration_s` has passed or SIGINT/SIGTERM; returns the message count.

    On a stop request the messages published before it (their source timestamp; a recorder
    starved of CPU may take them seconds later) are still taken and written, for up to
    `drain_s`: until every streaming topic has delivered a message published after the request,
    or `DRAIN_IDLE_WAITS` waits of 10 ms in a row find nothing (counted in waits, not in time:
    a stall of the recorder itself does not end the drain). What was published after the
    request is not recorded, so a live publisher cannot keep the recorder running.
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
        realtime.apply_logged(node.get_logger(), realtime_priority, lock_memory=False)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.get_logger().info(f'Recording to {writer.path} ({storage}); topics: '
                               f'{"all" if not topics else ", ".join(topics)}')
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not stop and rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        node.stop_ns = stop[0] if stop else time.time_ns()
        drain_end, idle = time.monotonic() + drain_s, 0
        while rclpy.ok() and idle < DRAIN_IDLE_WAITS and not node.caught_up() \
                and time.monotonic() < drain_end:
            taken = node.taken
            executor.spin_once(timeout_sec=0.01)
            idle = idle + 1 if node.taken == taken else 0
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
