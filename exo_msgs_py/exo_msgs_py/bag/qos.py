"""rclpy QoSProfile <-> rosbags Qos, and the QoS a recorder or player uses for a topic.

Like rosbag2: the recorder stores the profile every publisher offered (as seen in the graph),
subscribes reliable only if every publisher is reliable, transient local only if every
publisher is; the player publishes with the recorded reliability and durability.
"""
from __future__ import annotations

from typing import Sequence

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

__all__ = ['to_bag_qos', 'subscription_qos', 'playback_qos', 'DEFAULT_DEPTH']

DEFAULT_DEPTH = 1000
_INFINITE_NS = 2**63 - 1


def _time(d: Duration) -> QosTime:
    ns = d.nanoseconds
    return QosTime(*divmod(ns, 1_000_000_000)) if ns < _INFINITE_NS else \
        QosTime(9223372036, 854775807)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An offered rclpy profile as rosbag2 stores it."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _time(profile.deadline), _time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered: Sequence[QoSProfile], depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """A subscription profile compatible with all `offered` profiles, keeping `depth` samples."""
    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def playback_qos(recorded: Sequence[Qos], depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """The profile to publish a recorded topic with: the recorded reliability and durability."""
    best_effort = any(q.reliability == QosReliability.BEST_EFFORT for q in recorded)
    latched = bool(recorded) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                     for q in recorded)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE,
                      liveliness=LivelinessPolicy.AUTOMATIC)
