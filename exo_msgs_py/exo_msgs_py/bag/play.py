"""The player: publish a bag's serialized messages with their recorded timing and QoS.

Schedule: message k with receive time t_k is published at wall time
T0 + (t_k - t_start) / rate (monotonic clock), where t_start is the bag start plus the start
offset; `rate=None` publishes as fast as possible. `/clock` (rosgraph_msgs/Clock) carries the
bag time for nodes with use_sim_time, published at `clock_hz` in wall-clock time whatever the
rate (as `ros2 bag play --clock`); as fast as possible, once per 1/clock_hz of bag time. Publishers take the CDR bytes as they are
(`Publisher.publish(bytes)`), with the recorded reliability and durability.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from .. import qos as exo_qos
from .. import topics as exo_topics
from ..conversions import ns_to_time
from .errors import BagError, TopicNotFoundError
from .info import bag_info, read_messages
from .qos import DEFAULT_DEPTH, playback_qos
from .types import message_class

__all__ = ['PlayOptions', 'PlayStats', 'Player']


@dataclass(frozen=True)
class PlayOptions:
    """How to play: `rate` factor (None: as fast as possible), offset from the bag start [s]."""

    rate: Optional[float] = 1.0
    start_offset_s: float = 0.0
    loop: bool = False
    topics: Optional[Sequence[str]] = None
    remap: Mapping[str, str] = field(default_factory=dict)
    clock_hz: float = 0.0
    wait_for_subscribers_s: float = 0.0
    depth: int = DEFAULT_DEPTH

    def __post_init__(self) -> None:
        if self.rate is not None and not self.rate > 0.0:
            raise BagError(f'rate={self.rate} must be > 0 (or None for as fast as possible)')
        if self.start_offset_s < 0.0:
            raise BagError(f'start_offset_s={self.start_offset_s} must be >= 0')
        if self.clock_hz < 0.0:
            raise BagError(f'clock_hz={self.clock_hz} must be >= 0')


@dataclass
class PlayStats:
    """What was published; lateness = actual - scheduled publish time [s]."""

    published: int = 0
    per_topic: dict = field(default_factory=dict)
    lateness_s: list = field(default_factory=list)
    loops: int = 0

    def summary(self) -> str:
        if self.lateness_s:
            lat = np.asarray(self.lateness_s) * 1e3
            timing = (f'lateness median {np.median(lat):.3f} ms, p99 '
                      f'{np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms')
        else:
            timing = 'as fast as possible'
        return f'published {self.published} messages {self.per_topic}; {timing}'


class Player:
    """Publishes one bag through `node`'s publishers (created here, one per topic)."""

    def __init__(self, node: Node, bag: Path | str, options: PlayOptions = PlayOptions()) -> None:
        self.node = node
        self.bag = Path(bag)
        self.options = options
        self.info = bag_info(self.bag)
        names = [t.name for t in self.info.topics]
        wanted = names if options.topics is None else [node.resolve_topic_name(t)
                                                        if not t.startswith('/') else t
                                                        for t in options.topics]
        missing = [t for t in wanted if t not in names]
        if missing:
            raise TopicNotFoundError(f'topics {missing} are not in {self.bag}; it has {names}',
                                     self.bag)
        self.topics = wanted
        remap = {(k if k.startswith('/') else '/' + k): v for k, v in options.remap.items()}
        self.publishers: dict = {}
        for t in self.info.topics:
            if t.name in wanted and t.name not in self.publishers:
                self.publishers[t.name] = node.create_publisher(
                    message_class(t.type), remap.get(t.name, t.name),
                    playback_qos(t.offered_qos_profiles, options.depth))
        self.clock_pub = (node.create_publisher(Clock, exo_topics.CLOCK, exo_qos.CLOCK)
                          if options.clock_hz > 0.0 else None)

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every publisher has a matched subscription (or the timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and rclpy.ok(context=self.node.context):
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                return True
            time.sleep(0.01)
        return all(p.get_subscription_count() > 0 for p in self.publishers.values())

    def _publish_clock(self, bag_ns: int) -> None:
        self.clock_pub.publish(Clock(clock=ns_to_time(bag_ns)))

    def play(self) -> PlayStats:
        """Play (all loops); returns what was published. Stops early on ROS shutdown."""
        opt = self.options
        stats = PlayStats(per_topic={t: 0 for t in self.topics})
        if opt.wait_for_subscribers_s > 0.0:
            self.wait_for_subscribers(opt.wait_for_subscribers_s)
        start_ns = self.info.start_ns + int(round(opt.start_offset_s * 1e9))
        clock_period_ns = int(1e9 / opt.clock_hz) if opt.clock_hz > 0.0 else 0
        clock_period_s = clock_period_ns * 1e-9
        ctx = self.node.context
        while True:
            t0 = time.monotonic()
            next_clock_s = t0                  # wall clock: /clock at clock_hz whatever the rate
            next_clock_ns = start_ns           # bag time: as fast as possible
            for topic, _, ts, data in read_messages(self.bag, self.topics, start_ns=start_ns):
                if opt.rate is not None:
                    target = t0 + (ts - start_ns) * 1e-9 / opt.rate
                    while True:
                        now = time.monotonic()
                        if self.clock_pub is not None and now >= next_clock_s:
                            bag_now = start_ns + int((now - t0) * opt.rate * 1e9)
                            self._publish_clock(min(bag_now, ts))
                            next_clock_s += clock_period_s
                            if next_clock_s <= now:    # behind by a period: no burst
                                next_clock_s = now + clock_period_s
                        if now >= target or not rclpy.ok(context=ctx):
                            break
                        wake = target
                        if self.clock_pub is not None:
                            wake = min(wake, next_clock_s)
                        time.sleep(min(max(wake - now, 0.0), 0.05))
                    stats.lateness_s.append(time.monotonic() - target)
                elif self.clock_pub is not None and ts >= next_clock_ns:
                    self._publish_clock(ts)
                    next_clock_ns = ts + clock_period_ns
                if not rclpy.ok(context=ctx):
                    return stats
                self.publishers[topic].publish(data)
                stats.published += 1
                stats.per_topic[topic] += 1
            stats.loops += 1
            if not opt.loop or not rclpy.ok(context=ctx) or stats.published == 0:
                break
        for pub in self.publishers.values():
            if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                pub.wait_for_all_acked(Duration(seconds=2.0))
        return stats
