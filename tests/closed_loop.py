"""An offline closed loop: the suite's `JointControlLoop` against its `SimBackend`, in simulated time.

The same code the nodes run (controller loop, sim physics, the cable allocator for cable4) is
wired through delay queues that stand in for DDS, so a loop's delay margin can be found by
bisection and its figures measured under the disturbances a busy machine causes, exactly and
repeatably (a seeded generator draws the random delays):

- a steady added transport delay on the state path, the command path, or both;
- random per-message delays (log-normal, median 2 ms, p99 20 ms), delivered in order as a
  reliable DDS reader does;
- stalls of `stall_s` every `stall_every_s`: the controller frozen (no cycles; states queue up
  and only the newest is taken, as its depth-1 state subscription does), the states not
  arriving (held back, then delivered at once), or the bridge frozen while the physics goes on
  (no cycles and no states; the arm moves on the last command, as a stopped bridge process's
  sim integrates the gap at its next cycle).

The bridge side models what the hardware_bridge does each cycle: poll the sim (integrate to
now on the command in force), publish the joint state stamped with the measurement time, apply
commands on arrival. The controller is fed exactly as the joint_controller node feeds it
(`StateInput` with the measurement stamp, references, the bridge-measured command delay).
Used by tests/exo_controller/test_loop_margin.py and benchmarks/bench_loop_margin.py.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Callable, Optional

import numpy as np

from exo_controller.joint_control import (GoalInput, JointControlLoop, StateInput, TrajectoryInput,
                                          load_loop_params)
from exo_controller.reference import JointTrajectoryReference
from exo_description import load_robot
from exo_hardware.backend import ActuatorCommand
from exo_hardware.supervisor import cable_hold_tensions, cable_tensions
from exo_hardware.sim import SimBackend, SimConfig

DEG = math.pi / 180.0
X_D_001 = (0.4989, 0.0887, -0.3229)
Q0_001 = (-30 * DEG, 20 * DEG, 0.0, 60 * DEG)
Q_INF_001 = tuple(v * DEG for v in (-60.0, 100.0, -20.0, 45.0))
Q0_000 = (0.471238898, 0.628318531, 0.0, 1.256637061, -0.628318531, 0.942477796)
Q0_002 = (1.05812, 0.632265, 0.809743, 0.488101)
X_F_002 = (-0.4321, -0.2044, 0.3156)

STALL_KINDS = ('controller', 'states', 'bridge')
# offline scenario -> its row of demo/bands.py
BAND_NAME = {'paper000_circle': 'paper000_circle', 'paper001_vsdh': 'paper001_vsdh_constraint',
             'paper001_sndf': 'paper001_sndf', 'paper002_cable': 'paper002_min_norm',
             'paper002_pd_gravity': 'paper002_pd_gravity', 'hold_industrial6': 'hold_industrial6',
             'hold_rehab4': 'hold_rehab4'}


@dataclass(frozen=True)
class Disturbance:
    """What the loop between controller and bridge does to the messages."""

    state_delay_s: float = 0.0
    command_delay_s: float = 0.0
    jitter: bool = False            # random per-message delays, median 2 ms, p99 20 ms
    stall: Optional[str] = None     # one of STALL_KINDS
    stall_s: float = 0.1
    stall_every_s: float = 0.5
    stall_phase_s: float = 0.0      # the stalls start this much earlier in each period
    seed: int = 1

    def __post_init__(self) -> None:
        if self.stall is not None and self.stall not in STALL_KINDS:
            raise ValueError(f'stall={self.stall!r} is not one of {STALL_KINDS}')

    def label(self) -> str:
        parts = []
        if self.state_delay_s or self.command_delay_s:
            parts.append(f'delay {1e3 * self.state_delay_s:.0f}+{1e3 * self.command_delay_s:.0f} ms')
        if self.jitter:
            parts.append('random delays')
        if self.stall:
            parts.append(f'{self.stall} stalled {1e3 * self.stall_s:.0f} ms '
                         f'every {self.stall_every_s:g} s'
                         + (f' (phase {self.stall_phase_s:g} s)' if self.stall_phase_s else ''))
        return ', '.join(parts) or 'no disturbance'


@dataclass(frozen=True)
class Scenario:
    """One of the demo's scenarios, as the offline loop runs it."""

    name: str
    robot: str
    q0: tuple
    duration_s: float                 # simulated time after the motion starts
    overrides: dict = field(default_factory=dict)   # LoopParams fields
    goal_point: Optional[tuple] = None
    plan: Optional[Callable] = None   # robot, q0 -> (times, q, qd, qdd)
    sim: SimConfig = SimConfig()
    bridge_hz: float = 200.0
    allocator: Optional[str] = None   # cable4: the allocation method
    settle_s: float = 0.3             # hold before the motion starts
    command_deadline_s: float = 0.05  # the bridge holds the arm when the newest torque is older
    hold_coast_s: float = 0.10        # ... after coasting this long (hardware_bridge hold_coast_s)
    kick_rad_s: float = 0.0           # a push: every joint's velocity changed by this at the start


@dataclass
class Result:
    """Time series of one run (bridge-cycle rate) and its figures."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray                   # torque applied by the sim's actuators
    clamped_cycles: int               # controller cycles whose effort was clamped at the limits
    saturated_run: int                # longest run of consecutive clamped cycles
    plan: Optional[tuple]
    figures: dict


def _circle_plan(robot, q0, duration_s=3.0):
    from exo_planner.planner_core import CircleConfig, PlannerConfig, PlannerCore
    from exo_planner.zd import ZDOptions
    cfg = PlannerConfig(method='zd', zd=ZDOptions(gamma=100.0, pe_constraint=True, rate_hz=100.0,
                                                  substeps=10),
                        circle=CircleConfig(radius_m=0.10, plane='xz', period_s=10.0,
                                            duration_s=duration_s))
    p = PlannerCore(robot, cfg).plan_circle(np.asarray(q0))
    return p.times_s, p.positions, p.velocities, p.accelerations


def _sndf_plan(robot, q0):
    from exo_planner.planner_core import PlannerConfig, PlannerCore
    from exo_planner.zd import ZDOptions
    cfg = PlannerConfig(method='sndf', duration_s=3.0, zd=ZDOptions(rate_hz=100.0))
    p = PlannerCore(robot, cfg).plan_joint(np.asarray(q0), np.asarray(Q_INF_001))
    return p.times_s, p.positions, p.velocities, p.accelerations


def _poly_plan(robot, q0):
    from exo_planner.planner_core import PlannerConfig, PlannerCore
    from exo_planner.zd import ZDOptions
    cfg = PlannerConfig(method='poly_nullspace', duration_s=2.0, zd=ZDOptions(rate_hz=100.0))
    p = PlannerCore(robot, cfg).plan_point(np.asarray(q0), np.asarray(X_F_002))
    return p.times_s, p.positions, p.velocities, p.accelerations


@lru_cache(maxsize=None)
def cached_plan(name: str, robot_name: str, q0: tuple):
    fn = {'circle': _circle_plan, 'sndf': _sndf_plan, 'poly': _poly_plan}[name]
    return fn(load_robot(robot_name), q0)


def scenarios() -> dict:
    """The four demo scenarios (shortened as in the e2e test) and the hold law."""
    return {s.name: s for s in (
        Scenario('paper000_circle', 'industrial6', Q0_000, 3.5,
                 overrides={'friction_viscous': (0.0,), 'friction_coulomb': (0.0,)},
                 plan=lambda r, q0: cached_plan('circle', r.name, tuple(q0)),
                 sim=SimConfig(damping=0.0, coulomb=0.0)),
        Scenario('paper001_vsdh', 'rehab4', Q0_001, 3.0,
                 overrides={'law': 'vsdh', 'lambda_mode': 'constraint'}, goal_point=X_D_001),
        Scenario('paper001_sndf', 'rehab4', Q0_001, 5.0,
                 overrides={'law': 'computed_torque'},
                 plan=lambda r, q0: cached_plan('sndf', r.name, tuple(q0))),
        Scenario('paper002_cable', 'cable4', Q0_002, 3.0,
                 overrides={'law': 'computed_torque', 'ct_kp': (200.0,) * 4,
                            'ct_kd': (28.0,) * 4, 'ct_ki': (400.0,) * 4,
                            'friction_viscous': (0.3,), 'friction_coulomb': (0.05,)},
                 plan=lambda r, q0: cached_plan('poly', r.name, tuple(q0)),
                 sim=SimConfig(damping=0.3, coulomb=0.05), allocator='min_norm'),
        Scenario('paper002_pd_gravity', 'cable4', Q0_002, 3.0,
                 overrides={'law': 'pd_gravity', 'friction_viscous': (0.3,),
                            'friction_coulomb': (0.05,)},
                 plan=lambda r, q0: cached_plan('poly', r.name, tuple(q0)),
                 sim=SimConfig(damping=0.3, coulomb=0.05), allocator='min_norm'),
        Scenario('hold_industrial6', 'industrial6', Q0_000, 2.0,
                 overrides={'friction_viscous': (0.0,), 'friction_coulomb': (0.0,)},
                 sim=SimConfig(damping=0.0, coulomb=0.0), kick_rad_s=0.5),
        Scenario('hold_rehab4', 'rehab4', Q0_001, 2.0, kick_rad_s=0.5),
    )}


class _Channel:
    """A reliable, in-order message path with per-message delays and optional hold-back."""

    def __init__(self, steady_s: float, jitter: bool, rng: np.random.Generator) -> None:
        self.steady_s = steady_s
        self.jitter = jitter
        self.rng = rng
        self._last_arrival = -math.inf

    def arrival(self, sent_s: float, held_until_s: float = -math.inf) -> float:
        d = self.steady_s
        if self.jitter:   # log-normal: median 2 ms, p99 20 ms (sigma = ln 10 / 2.326)
            d += 0.002 * math.exp(0.99 * self.rng.standard_normal())
        t = max(sent_s + d, held_until_s, self._last_arrival)
        self._last_arrival = t
        return t


def _stalled(dist: Disturbance, kind: str, t: float) -> Optional[float]:
    """End of the stall of `kind` that covers `t`, or None."""
    if dist.stall != kind:
        return None
    shifted = t + dist.stall_phase_s
    k = math.floor(shifted / dist.stall_every_s)
    start = k * dist.stall_every_s + 0.5 * dist.stall_every_s
    end = start + dist.stall_s - dist.stall_phase_s
    return end if start <= shifted < start + dist.stall_s and end > t else None


def run(sc: Scenario, dist: Disturbance = Disturbance(), **overrides) -> Result:
    """Run `sc` under `dist`; `overrides` are further LoopParams fields."""
    robot = load_robot(sc.robot)
    params = replace(load_loop_params(sc.robot), **{**sc.overrides, **overrides})
    loop = JointControlLoop(robot, params)
    sim = SimBackend(robot, sc.sim, initial_positions=list(sc.q0), clock=lambda: 0.0,
                     actuation=None)
    sim.open()
    sim.poll(0.0)
    allocator = None
    if sc.allocator:
        from exo_controller.tension import TensionAllocator
        allocator = TensionAllocator(robot, sc.allocator)
    rng = np.random.default_rng(dist.seed)
    state_ch = _Channel(dist.state_delay_s, dist.jitter, rng)
    cmd_ch = _Channel(dist.command_delay_s, dist.jitter, rng)
    ctrl_period = 1.0 / params.rate_hz
    bridge_period = 1.0 / sc.bridge_hz
    t_enable = 0.1            # as the demo does: once the controller's commands flow
    t_motion = t_enable + sc.settle_s
    t_end = t_motion + sc.duration_s
    plan = sc.plan(robot, sc.q0) if sc.plan is not None else None

    events: list = []
    seq = [0]

    def push(t, kind, payload=None):
        seq[0] += 1
        heapq.heappush(events, (t, seq[0], kind, payload))

    push(0.0, 'bridge')
    push(t_enable, 'enable')
    push(0.37 * ctrl_period, 'ctrl')
    push(t_motion, 'reference')
    pending_state = None
    last_cmd = None
    newest_sent = math.inf
    hold = hold_q = None
    coast_until = 0.0
    last_cycle = -math.inf
    pending_cmds: list = []
    apply_delays: list = []
    delay_reported_s = None
    log_t, log_q, log_v, log_tau = [], [], [], []
    clamped = run_len = longest = 0
    joint_names = tuple(robot.joint_names)

    while events:
        t, _, kind, payload = heapq.heappop(events)
        if t > t_end:
            break
        if kind == 'bridge':
            push(t + bridge_period, 'bridge')
            if _stalled(dist, 'bridge', t) is not None:
                continue
            sim.poll(t)
            if pending_cmds:          # as the bridge: the newest pending command wins
                sent_s, cmd = pending_cmds[-1]
                sim.write(cmd)
                newest_sent = sent_s
                hold = None
                if t >= t_enable:
                    apply_delays.append(t - sent_s)
            pending_cmds = []
            if sc.command_deadline_s > 0 and t > t_enable and \
                    t - newest_sent > sc.command_deadline_s:
                # the bridge's command deadline: the arm coasts (no acceleration) for
                # hold_coast_s, then is held where it is then
                j = sim.read_joints()
                if hold is None:
                    hold, coast_until = 'coast', t + sc.hold_coast_s
                if hold == 'coast' and t >= coast_until:
                    hold, hold_q = 'hold', j.position.copy()
                if hold == 'coast':
                    tau = robot.nonlinear_effects(j.position, j.velocity)
                    sim.write(ActuatorCommand(tuple(robot.cable_names),
                                              effort=cable_tensions(robot, j.position, tau))
                              if allocator is not None else ActuatorCommand(joint_names,
                                                                            effort=tau))
                elif allocator is not None:
                    sim.write(ActuatorCommand(tuple(robot.cable_names), effort=cable_hold_tensions(
                        robot, j.position, j.velocity, hold_q)))
                else:
                    sim.write(ActuatorCommand(joint_names, position=hold_q,
                                              effort=robot.gravity_torque(hold_q)))
            s = sim.read_joints()
            log_t.append(t)
            log_q.append(s.position)
            log_v.append(s.velocity)
            log_tau.append(sim._tau.copy())
            held = _stalled(dist, 'states', t)
            push(state_ch.arrival(t, held if held is not None else -math.inf), 'state',
                 StateInput(s.position, s.velocity, 0.0, joint_names, stamp_s=t))
        elif kind == 'state':
            if _stalled(dist, 'controller', t) is not None:
                pending_state = payload
                continue
            loop.set_state(replace(payload, received_s=t))
            push(t, 'ctrl', 'on state')
        elif kind == 'reference':
            if sc.kick_rad_s:
                sim._v = sim._v + sc.kick_rad_s * np.where(np.arange(len(sim._v)) % 2, -1.0, 1.0)
            if plan is not None:
                times, q, qd, qdd = plan
                ref = JointTrajectoryReference(times, q, qd, qdd, joint_names)
                loop.set_reference(TrajectoryInput(ref, t, t))
            elif sc.goal_point is not None:
                loop.set_reference(GoalInput(np.asarray(sc.goal_point), t))
        elif kind == 'ctrl':      # the node's cycle: on each state, and its timer in between
            resume = _stalled(dist, 'controller', t)
            if resume is not None:
                if payload is None:
                    push(resume, 'ctrl')
                continue
            if payload is None:
                push(t + ctrl_period, 'ctrl')
                if t - last_cycle < 0.75 * ctrl_period:
                    continue
            last_cycle = t
            if pending_state is not None:
                loop.set_state(replace(pending_state, received_s=t))
                pending_state = None
            if len(apply_delays) >= 20 and (delay_reported_s is None
                                            or t - delay_reported_s >= 1.0):
                loop.set_command_delay(float(np.median(apply_delays[-200:])))
                delay_reported_s = t
            cmd, _ = loop.step(t)
            if cmd is None or cmd.effort is None:
                continue
            if loop.last_clamped:
                clamped += 1
                run_len += 1
                longest = max(longest, run_len)
            else:
                run_len = 0
            if allocator is not None:
                q_meas = loop.measured_q
                res = allocator.allocate(q_meas, cmd.effort)
                act = ActuatorCommand(tuple(robot.cable_names), effort=np.asarray(res.tensions_n))
            else:
                act = ActuatorCommand(joint_names, effort=np.asarray(cmd.effort))
            push(cmd_ch.arrival(t), 'command', (t, act))
        elif kind == 'command':
            pending_cmds.append(payload)
            last_cmd = payload
        elif kind == 'enable':   # the bridge applies the newest command at enable
            sim.enable()
            if last_cmd is not None:
                sim.write(last_cmd[1])
    res = Result(np.asarray(log_t), np.asarray(log_q), np.asarray(log_v), np.asarray(log_tau),
                 clamped, longest, plan, {})
    res.figures = figures(sc, robot, res, t_motion)
    return res


def band_values(figures: dict) -> dict:
    """A run's figures under the names demo/bands.py judges (the allocator keeps tensions in
    bounds by construction here)."""
    return dict(figures, saturated_run_cycles=figures['saturated_run'],
                tensions_within_bounds=True)


def figures(sc: Scenario, robot, res: Result, t_motion: float) -> dict:
    """The scenario's figures (the demo's, from the same quantities) plus saturation/velocity."""
    vel_lim = np.asarray(robot.velocity_limit, dtype=float)
    after = res.t >= t_motion
    out = {'max_velocity_ratio': float(np.max(np.abs(res.v[after]) / vel_lim)),
           'clamped_cycles': res.clamped_cycles, 'saturated_run': res.saturated_run}
    x = np.array([robot.end_point(q) for q in res.q[after]])
    t = res.t[after] - t_motion
    if sc.goal_point is not None:
        xd = np.asarray(sc.goal_point)
        out['final_error_mm'] = 1e3 * float(np.linalg.norm(x[-1] - xd))
        normal = np.cross(x[0], xd)      # B where the reach starts, as demo/analysis.reach
        out['plane_distance_max_mm'] = 1e3 * float(np.max(np.abs(x @ normal)) / np.linalg.norm(normal))
    elif res.plan is not None:
        times, q_plan, _, _ = res.plan
        q_ref = np.array([np.interp(np.clip(t, 0, times[-1]), times, q_plan[:, j])
                          for j in range(q_plan.shape[1])]).T
        err_q = np.abs(res.q[after] - q_ref).max(axis=1)
        x_ref = np.array([robot.end_point(q) for q in q_ref])
        err_x = 1e3 * np.linalg.norm(x - x_ref, axis=1)
        out['joint_error_max_rad'] = float(err_q.max())
        out['tracking_error_max_mm'] = float(err_x.max())
        late = t >= 1.0
        out['tracking_error_after_1s_mm'] = float(err_x[late].max()) if late.any() else float('nan')
        out['final_error_mm'] = float(err_x[-1])
    else:
        q0 = np.asarray(sc.q0)
        out['hold_drift_max_rad'] = float(np.abs(res.q[after] - q0).max())
    return out
