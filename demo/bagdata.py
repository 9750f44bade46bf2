"""Read a recorded run back from its rosbag2 bag into numpy arrays for the scenario analysis.

Every figure of the demo report comes from these arrays, i.e. from what crossed DDS and was
recorded, not from in-process shortcuts.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass
class JointSeries:
    """A JointState stream: bag receive time t_s (N,), stamp_s (N,), per-field arrays (N, n)."""

    names: tuple
    t_s: np.ndarray
    stamp_s: np.ndarray
    position: Optional[np.ndarray]
    velocity: Optional[np.ndarray]
    effort: Optional[np.ndarray]

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass
class RunData:
    """Everything a scenario's analysis needs from one bag."""

    path: Path
    start_ns: int
    streams: dict = field(default_factory=dict)
    trajectories: list = field(default_factory=list)
    paths: list = field(default_factory=list)
    diagnostics: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)

    def joint(self, topic: str) -> JointSeries:
        if topic not in self.streams:
            raise KeyError(f'{topic} was not recorded in {self.path} '
                           f'(recorded: {sorted(self.counts)})')
        return self.streams[topic]


def _field(rows: list, n: int) -> Optional[np.ndarray]:
    if not rows or any(len(r) != n for r in rows):
        return None
    return np.asarray(rows, dtype=float)


def load_run(bag: Path) -> RunData:
    """Read joint-state-like topics, trajectories, paths and diagnostics of one bag."""
    bag = Path(bag)
    with AnyReader([bag], default_typestore=_TYPESTORE) as reader:
        data = RunData(path=bag, start_ns=reader.start_time)
        raw: dict = {}
        for conn, t_ns, payload in reader.messages():
            topic = conn.topic.lstrip('/')
            data.counts[topic] = data.counts.get(topic, 0) + 1
            msg = reader.deserialize(payload, conn.msgtype)
            t_s = (t_ns - reader.start_time) * 1e-9
            if conn.msgtype == 'sensor_msgs/msg/JointState':
                r = raw.setdefault(topic, {'names': tuple(msg.name), 't': [], 'stamp': [],
                                                'position': [], 'velocity': [], 'effort': []})
                if tuple(msg.name) != r['names']:
                    continue
                r['t'].append(t_s)
                r['stamp'].append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                for f in ('position', 'velocity', 'effort'):
                    r[f].append(np.asarray(getattr(msg, f), dtype=float))
            elif conn.msgtype == 'trajectory_msgs/msg/JointTrajectory':
                times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                                  for p in msg.points])
                pos = np.array([np.asarray(p.positions, dtype=float) for p in msg.points])
                data.trajectories.append({'t_s': t_s, 'joint_names': tuple(msg.joint_names),
                                          'stamp_s': msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                                          'times_s': times, 'positions': pos})
            elif conn.msgtype == 'nav_msgs/msg/Path':
                pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                                for p in msg.poses])
                data.paths.append({'t_s': t_s, 'topic': topic, 'positions': pts})
            elif conn.msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
                for st in msg.status:
                    data.diagnostics.append({'t_s': t_s, 'name': st.name, 'level': int(st.level),
                                             'message': st.message,
                                             'values': {kv.key: kv.value for kv in st.values}})
    for topic, r in raw.items():
        n = len(r['names'])
        data.streams[topic] = JointSeries(
            names=r['names'], t_s=np.asarray(r['t']), stamp_s=np.asarray(r['stamp']),
            position=_field(r['position'], n), velocity=_field(r['velocity'], n),
            effort=_field(r['effort'], n))
    return data
