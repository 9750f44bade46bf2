"""Offline replay: feed a bag's inputs through a controller without DDS, outputs to a new bag.

The replay mirrors a controller node: inputs are delivered at their receive time (callbacks)
and the controller steps on a fixed tick grid of `rate_hz` (its timer) starting at the first
joint state, tick k at t0 + round(k * 1e9 / rate_hz) ns of bag time; `rate_hz=None` steps
once after every joint state instead. Inputs with a receive time <= a tick are delivered
before that tick's step. Outputs are written with the tick time as bag timestamp and header
stamp, so the same bag and controller configuration give bit-identical output bags.

The controller is anything with the `ReplayController` interface; `JointControlLoopAdapter`
wraps `joint_control.JointControlLoop` (and optionally a `tension.TensionAllocator`), and
`controller_from_config` builds that from a YAML mapping (robot, controller parameters,
allocator). Bags are read and written with `exo_msgs_py.bag`; no rclpy.init, no DDS.
"""
from __future__ import annotations

import gc
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Protocol, Sequence

import numpy as np
from rosbags.serde import SerdeError

from exo_description.model import load_robot
from exo_msgs_py.bag.errors import BagError, TopicNotFoundError
from exo_msgs_py.bag.info import bag_info, read_messages
from exo_msgs_py.bag.types import joint_state_arrays_from_cdr, joint_state_cdr, typestore
from exo_msgs_py.bag.writer import BagWriter
from exo_msgs_py.conversions import (JointStateArrays, TrajectoryArrays, joint_state_to_arrays,
                                     point_stamped_to_array, trajectory_to_arrays)
from exo_msgs_py.errors import MessageError

from .joint_control import (GoalInput, JointControlLoop, LoopParams, RejectedInput, StateInput,
                            TrajectoryInput)
from .reference import JointTrajectoryReference
from .tension import TensionAllocator

__all__ = ['ControllerOutput', 'ReplayController', 'ReplayTopics', 'ReplayResult',
           'replay_bag', 'JointControlLoopAdapter', 'controller_from_config']


@dataclass(frozen=True)
class ControllerOutput:
    """One step's outputs: joint_command fields (None = not filled) and optional cable tensions."""

    names: tuple
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    effort: Optional[np.ndarray] = None
    cable_names: Optional[tuple] = None
    cable_tension_n: Optional[np.ndarray] = None
    levels: tuple = ()


class ReplayController(Protocol):
    """What replay needs from a controller (all times in seconds of bag time from its start)."""

    joint_names: Sequence[str]

    def on_joint_state(self, state: JointStateArrays, t_s: float) -> None: ...

    def on_trajectory(self, trajectory: TrajectoryArrays, start_s: float, t_s: float) -> None: ...

    def on_goal_point(self, point: np.ndarray, t_s: float) -> None: ...

    def on_rejected(self, what: str, reason: str, t_s: float) -> None: ...

    def step(self, t_s: float) -> Optional[ControllerOutput]: ...


@dataclass(frozen=True)
class ReplayTopics:
    """Topic names read from the input bag and written to the output bag."""

    joint_states: str = '/joint_states'
    joint_trajectory: str = '/joint_trajectory'
    goal_point: str = '/goal_point'
    joint_command: str = '/joint_command'
    cable_command: str = '/cable_command'


@dataclass
class ReplayResult:
    """What a replay did; `realtime_factor` = bag time covered / wall time spent."""

    output: Path
    steps: int = 0
    joint_commands: int = 0
    cable_commands: int = 0
    inputs: dict = field(default_factory=dict)
    rejected: int = 0
    bag_duration_s: float = 0.0
    wall_s: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return self.bag_duration_s / self.wall_s if self.wall_s > 0 else float('inf')


def replay_bag(bag: Path | str, output: Path | str, controller: ReplayController, *,
               rate_hz: Optional[float] = 200.0, storage: str = 'mcap',
               topics: ReplayTopics = ReplayTopics()) -> ReplayResult:
    """Replay `bag` through `controller`, writing its outputs to the new bag `output`."""
    from exo_msgs_py import qos as exo_qos        # rclpy.qos: only when a bag is written
    from exo_msgs_py.bag.qos import to_bag_qos

    if rate_hz is not None and not rate_hz > 0.0:
        raise BagError(f'{rate_hz=} must be > 0 (or None: step on every joint state)')
    info = bag_info(bag)
    names = {t.name: t.type for t in info.topics}
    if topics.joint_states not in names:
        raise TopicNotFoundError(f'{bag} has no {topics.joint_states} topic (it has '
                                 f'{sorted(names)}); replay needs the joint states', bag)
    expected = {topics.joint_states: 'sensor_msgs/msg/JointState',
                topics.joint_trajectory: 'trajectory_msgs/msg/JointTrajectory',
                topics.goal_point: 'geometry_msgs/msg/PointStamped'}
    for topic, typ in expected.items():
        if topic in names and names[topic] != typ:
            raise BagError(f'{topic} in {bag} has type {names[topic]}, replay expects {typ}', bag)
    inputs = [t for t in expected if t in names]
    deserialize = typestore().deserialize_cdr
    joint_names = tuple(controller.joint_names)
    base_ns = info.start_ns
    result = ReplayResult(Path(output), inputs={t: 0 for t in inputs},
                          bag_duration_s=info.duration_s)

    wall0 = time.perf_counter()
    # offline: no crash window to bound, and chunking must not depend on wall time
    with _frozen_gc(), BagWriter(output, storage, flush_interval_s=math.inf,
                                 flush_bytes=2**62) as writer:
        cmd_conn = writer.add_topic(topics.joint_command, 'sensor_msgs/msg/JointState',
                                    [to_bag_qos(exo_qos.COMMAND)])
        cable_conn = None

        def step(tick_ns: int) -> None:
            nonlocal cable_conn
            out = controller.step((tick_ns - base_ns) * 1e-9)
            result.steps += 1
            if out is None:
                return
            writer.write(cmd_conn, tick_ns, joint_state_cdr(out.names, out.position, out.velocity,
                                                            out.effort, stamp_ns=tick_ns))
            result.joint_commands += 1
            if out.cable_tension_n is not None:
                if cable_conn is None:
                    cable_conn = writer.add_topic(topics.cable_command,
                                                  'sensor_msgs/msg/JointState',
                                                  [to_bag_qos(exo_qos.COMMAND)])
                writer.write(cable_conn, tick_ns, joint_state_cdr(
                    out.cable_names, effort=out.cable_tension_n, stamp_ns=tick_ns))
                result.cable_commands += 1

        period_ns = None if rate_hz is None else 1e9 / rate_hz
        t0_ns = None
        k = 0
        next_tick = None
        last_ns = None
        for topic, _, ts, data in read_messages(bag, inputs):
            last_ns = ts
            while next_tick is not None and next_tick < ts:
                step(next_tick)
                k += 1
                next_tick = t0_ns + round(k * period_ns)
            t_s = (ts - base_ns) * 1e-9
            result.inputs[topic] += 1
            is_state = topic == topics.joint_states
            try:
                if is_state:
                    state = joint_state_arrays_from_cdr(data, joint_names)
                    if state is None:              # not a clean message: decode and check it all
                        state = joint_state_to_arrays(deserialize(data, expected[topic]),
                                                      joint_names)
                    controller.on_joint_state(state, t_s)
                elif topic == topics.joint_trajectory:
                    msg = deserialize(data, expected[topic])
                    traj = trajectory_to_arrays(msg, joint_names)
                    start_s = (traj.stamp_ns - base_ns) * 1e-9 if traj.stamp_ns else t_s
                    controller.on_trajectory(traj, start_s, t_s)
                else:
                    msg = deserialize(data, expected[topic])
                    controller.on_goal_point(point_stamped_to_array(msg), t_s)
            except (MessageError, SerdeError) as err:
                result.rejected += 1
                controller.on_rejected('state' if is_state else 'reference', str(err), t_s)
            if is_state:
                if period_ns is None:
                    step(ts)
                elif t0_ns is None:
                    t0_ns = next_tick = ts
        while next_tick is not None and last_ns is not None and next_tick <= last_ns:
            step(next_tick)
            k += 1
            next_tick = t0_ns + round(k * period_ns)
    result.wall_s = time.perf_counter() - wall0
    return result


@contextmanager
def _frozen_gc():
    """The objects that exist before the replay (modules, robot models, the controller) outlive
    it: frozen (`gc.freeze`), a full collection during the replay does not scan them (one takes
    about 50 ms on this VM, 2 % of the cable4 bench replay). Unfrozen after; nothing is done
    when the collector is off or something else froze objects."""
    freeze = gc.isenabled() and gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        yield
    finally:
        if freeze:
            gc.unfreeze()


# --- the suite's controller ------------------------------------------------------------------

class JointControlLoopAdapter:
    """`ReplayController` over a `JointControlLoop` (+ a `TensionAllocator` for cable robots)."""

    def __init__(self, loop: JointControlLoop,
                 allocator: Optional[TensionAllocator] = None) -> None:
        self.loop = loop
        self.allocator = allocator
        self.joint_names = tuple(loop.names)
        self._q = None
        self._qd = None
        robot = getattr(loop, 'robot', None)
        self._cable_names = tuple(getattr(robot, 'cable_names', ()) or ()) if allocator else None

    def on_joint_state(self, state: JointStateArrays, t_s: float) -> None:
        self._q = state.position
        # as the cable_allocator node: the safety method's reaction map needs the velocity
        self._qd = state.velocity if state.velocity is not None else np.zeros(len(state.position))
        self.loop.set_state(StateInput(state.position, state.velocity, t_s, state.names))

    def on_trajectory(self, trajectory: TrajectoryArrays, start_s: float, t_s: float) -> None:
        ref = JointTrajectoryReference.from_arrays(trajectory)
        self.loop.set_reference(TrajectoryInput(ref, start_s, t_s))

    def on_goal_point(self, point: np.ndarray, t_s: float) -> None:
        self.loop.set_reference(GoalInput(point, t_s))

    def on_rejected(self, what: str, reason: str, t_s: float) -> None:
        self.loop.set_reference(RejectedInput(what, reason, t_s))

    def step(self, t_s: float) -> Optional[ControllerOutput]:
        cmd, statuses = self.loop.step(t_s)
        if cmd is None:
            return None
        levels = tuple([int(s.level) for s in statuses])
        tension = None
        if self.allocator is not None and cmd.effort is not None and self._q is not None:
            tension = np.asarray(self.allocator.allocate(self._q, cmd.effort, qd=self._qd).tensions_n, float)
        return ControllerOutput(tuple(cmd.names), cmd.position, cmd.velocity, cmd.effort,
                                self._cable_names if tension is not None else None, tension,
                                levels)


def controller_from_config(config: Mapping[str, Any]) -> tuple[JointControlLoopAdapter, float]:
    """(controller, rate_hz) from {robot, controller: {LoopParams fields}, allocator: {...}}."""
    unknown = sorted(set(config) - {'robot', 'controller', 'allocator', 'topics'})
    if unknown:
        raise BagError(f'unknown replay configuration keys {unknown}; expected robot, '
                       'controller, allocator, topics')
    if 'robot' not in config:
        raise BagError('replay configuration needs a robot (e.g. robot: rehab4)')
    robot = load_robot(str(config['robot']))
    params = LoopParams.from_mapping(dict(config.get('controller') or {}))
    loop = JointControlLoop(robot, params)
    allocator = None
    if config.get('allocator'):
        allocator = TensionAllocator(robot, **dict(config['allocator']))
    return JointControlLoopAdapter(loop, allocator), float(params.rate_hz)
