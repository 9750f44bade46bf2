"""Figures of each scenario, computed from its recorded bag (plus the robot model for kinematics).

Time bases: joint_states carry the bridge's header stamps; a joint_trajectory's header stamp is
the instant its first point is due (the controller starts it then), so the plan is sampled at
`stamp(joint_state) - stamp(trajectory)`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exo_description import load_robot

from bagdata import RunData


@dataclass
class Figures:
    """Named figures of one run, plus the time series the plots need."""

    values: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict)


def _plan_at(run: RunData, stamps_s: np.ndarray):
    """Planned joint positions at the given stamps (held before the start and after the end)."""
    if not run.trajectories:
        raise ValueError(f'{run.path}: no joint_trajectory recorded')
    tr = run.trajectories[-1]
    t = stamps_s - tr['stamp_s']
    pos = np.column_stack([np.interp(t, tr['times_s'], tr['positions'][:, j])
                           for j in range(tr['positions'].shape[1])])
    inside = (t >= 0.0) & (t <= tr['times_s'][-1])
    if not inside.any():
        raise ValueError(
            f'{run.path}: no joint_states recorded during the plan (plan {tr["stamp_s"]:.3f} to '
            f'{tr["stamp_s"] + tr["times_s"][-1]:.3f} s, joint_states {stamps_s[0]:.3f} to '
            f'{stamps_s[-1]:.3f} s, longest gap {_longest_gap_s(stamps_s):.3f} s): the '
            f'recording lost them')
    return pos, t, inside, tr


def _longest_gap_s(stamps_s: np.ndarray) -> float:
    return float(np.max(np.diff(stamps_s))) if len(stamps_s) > 1 else float('nan')


def loop_health(run: RunData, robot_name: str) -> dict:
    """The loop-health figures (`bands.HEALTH` judges the last two): the longest gap between
    recorded joint states after the recording's first second (reported, not judged: the
    recorder still loses 0.25-1.5 s of a stream in some runs, see the README's Bags section),
    the largest |velocity| / URDF limit held for
    two consecutive joint states (one sample does not count: a CAN drive's velocity jitters when
    a feedback frame is late, and the bridge's supervisor confirms over two samples too), and
    the longest run of consecutive joint_command messages with an effort at the URDF effort
    limit (the controller clamped it)."""
    robot = load_robot(robot_name)
    js = run.joint('joint_states')
    vel_lim = np.asarray(robot.velocity_limit, dtype=float)
    ratio = np.abs(js.velocity) / vel_lim if js.velocity is not None else None
    # a recorder's first second is its DDS matching (a writer may see it a few hundred ms after
    # it sees the writer: 0.26 s once); from then on a gap is a loss
    settled = js.stamp_s[js.stamp_s >= js.stamp_s[0] + 1.0]
    out = {'joint_states_gap_max_s': _longest_gap_s(settled),
           'max_velocity_ratio': (float(np.max(np.minimum(ratio[1:], ratio[:-1])))
                                  if ratio is not None and len(ratio) > 1 else float('nan'))}
    longest = 0
    cmd = run.streams.get('joint_command')
    if cmd is not None and cmd.effort is not None:
        at_limit = np.any(np.abs(cmd.effort) >= 0.999 * np.asarray(robot.effort_limit), axis=1)
        run_len = 0
        for hit in at_limit:
            run_len = run_len + 1 if hit else 0
            longest = max(longest, run_len)
    out['saturated_run_cycles'] = longest
    return out


def pevi(times_s: np.ndarray, energy_j: np.ndarray) -> float:
    """Paper 000, Eq. 4: |integral of (U - max U) dt| [J s] (trapezoidal)."""
    if times_s.size < 2:
        return 0.0
    return float(abs(np.trapezoid(energy_j - energy_j.max(), times_s)))


def tracking(run: RunData, robot_name: str) -> Figures:
    """Measured end point against the plan's, over the plan's duration."""
    robot = load_robot(robot_name)
    js = run.joint('joint_states')
    q_plan, t_rel, inside, tr = _plan_at(run, js.stamp_s)
    x_meas = np.array([robot.end_point(q) for q in js.position])
    x_plan = np.array([robot.end_point(q) for q in q_plan])
    err = np.linalg.norm(x_meas - x_plan, axis=1)
    u_meas = np.array([robot.potential_energy(q) for q in js.position])
    u_plan = np.array([robot.potential_energy(q) for q in tr['positions']])
    f = Figures()
    sel = inside
    f.values['tracking_error_max_mm'] = float(err[sel].max() * 1e3) if sel.any() else float('nan')
    late = sel & (t_rel >= 1.0)
    f.values['tracking_error_after_1s_mm'] = (float(err[late].max() * 1e3) if late.any()
                                              else float('nan'))
    f.values['tracking_error_rms_mm'] = (float(np.sqrt(np.mean(err[sel] ** 2)) * 1e3)
                                         if sel.any() else float('nan'))
    f.values['pevi_measured_js'] = pevi(t_rel[sel], u_meas[sel])
    f.values['pevi_plan_js'] = pevi(tr['times_s'], u_plan)
    f.values['pe_range_measured_j'] = float(np.ptp(u_meas[sel])) if sel.any() else float('nan')
    f.values['plan_duration_s'] = float(tr['times_s'][-1])
    f.values['samples'] = int(sel.sum())
    f.series.update(t=t_rel, x_meas=x_meas, x_plan=x_plan, err=err, u_meas=u_meas,
                    t_plan=tr['times_s'], u_plan=u_plan, q=js.position, inside=inside,
                    x_plan_full=np.array([robot.end_point(q) for q in tr['positions']]))
    return f


def circle_fit(points: np.ndarray) -> dict:
    """Radius, in-plane radial error and out-of-plane distance of points on a circle [m]."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    normal = vt[2]
    off_plane = (points - c) @ normal
    radial = np.linalg.norm((points - c) - np.outer(off_plane, normal), axis=1)
    return {'radius_m': float(radial.mean()), 'radial_dev_m': float(np.ptp(radial)),
            'off_plane_m': float(np.abs(off_plane).max()), 'normal': normal}


def settling_time(t: np.ndarray, err: np.ndarray, radius: float) -> float:
    """The first time from which `err` stays within `radius` to the end of the run (NaN when
    it ends outside): a pass through the target that swings out again does not count."""
    outside = np.flatnonzero(err > radius)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(err) - 1:
        return float('nan')
    return float(t[outside[-1] + 1])


def reach(run: RunData, robot_name: str, x_d) -> Figures:
    """Paper 001: final error, distance from the plane O-B-B', straightness of B's path."""
    robot = load_robot(robot_name)
    js = run.joint('joint_states')
    x = np.array([robot.end_point(q) for q in js.position])
    x0, xd = x[0], np.asarray(x_d, dtype=float)
    n = np.cross(x0, xd)
    n /= np.linalg.norm(n)
    plane = x @ n
    seg = xd - x0
    s = np.clip((x - x0) @ seg / (seg @ seg), 0.0, 1.0)
    line_dev = np.linalg.norm(x - (x0 + np.outer(s, seg)), axis=1)
    err = np.linalg.norm(x - xd, axis=1)
    moved = np.flatnonzero(np.linalg.norm(x - x0, axis=1) > 5e-4)
    onset = js.stamp_s[moved[0]] if moved.size else js.stamp_s[0]
    t = js.stamp_s - onset                  # time since the end point started to move
    f = Figures()
    f.values['final_error_mm'] = float(err[-1] * 1e3)
    f.values['plane_distance_max_mm'] = float(np.abs(plane).max() * 1e3)
    f.values['line_deviation_max_mm'] = float(line_dev.max() * 1e3)
    path_len = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    f.values['path_length_ratio'] = path_len / float(np.linalg.norm(seg))
    f.values['time_to_1mm_s'] = settling_time(t, err, 1e-3)
    f.values['time_to_5mm_s'] = settling_time(t, err, 5e-3)
    f.series.update(t=t, x=x, err=err, plane=plane, q=js.position)
    return f


def cables(run: RunData, robot_name: str) -> Figures:
    """Paper 002: tracking, tensions against their bounds, shoulder/elbow safety indices."""
    from exo_controller.reaction import ReactionModel
    robot = load_robot(robot_name)
    f = tracking(run, robot_name)
    js = run.joint('joint_states')
    cmd = run.joint('cable_command')
    tens = cmd.effort
    f.values['tension_min_n'] = float(tens.min())
    f.values['tension_max_n'] = float(tens.max())
    f.values['tension_bound_min_n'] = float(np.min(robot.tension_min))
    f.values['tension_bound_max_n'] = float(np.max(robot.tension_max))
    f.values['tensions_within_bounds'] = bool(
        np.all(tens >= robot.tension_min - 1e-6) and np.all(tens <= robot.tension_max + 1e-6))
    q_plan, t_rel, inside, _ = _plan_at(run, js.stamp_s)
    f.values['joint_error_max_rad'] = float(np.abs(js.position - q_plan)[inside].max())
    # reaction forces over the plan from the measured motion and the commanded tensions
    t = js.stamp_s
    qd = js.velocity if js.velocity is not None else np.gradient(js.position, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    k = 5
    kernel = np.ones(k) / k
    qdd = np.column_stack([np.convolve(qdd[:, j], kernel, mode='same') for j in range(qdd.shape[1])])
    t_cmd = cmd.stamp_s
    tens_at = np.column_stack([np.interp(t, t_cmd, tens[:, i]) for i in range(tens.shape[1])])
    model = ReactionModel(robot)
    idx = np.array([model.reactions(js.position[i], qd[i], qdd[i], tens_at[i]).safety_indices
                    for i in range(len(t))])
    sel = inside
    f.values['shoulder_force_index_max'] = float(idx[sel, 0].max())
    f.values['safety_index_max'] = float(idx[sel].max())
    # both allocation methods on this run's recorded motion (same q, qd, qdd), every 5th sample
    from exo_controller.tension import TensionAllocator
    alloc = {m: TensionAllocator(robot, method=m) for m in ('min_norm', 'safety')}
    offline = {m: [] for m in alloc}
    for i in np.flatnonzero(sel)[::5]:
        tau = robot.inverse_dynamics(js.position[i], qd[i], qdd[i])
        for m, a in alloc.items():
            res = a.allocate(js.position[i], tau, qd[i], qdd[i])
            offline[m].append(model.reactions(js.position[i], qd[i], qdd[i],
                                              res.tensions_n).safety_indices[0])
    if offline['min_norm']:
        f.values['offline_shoulder_index_min_norm'] = float(np.max(offline['min_norm']))
        f.values['offline_shoulder_index_safety'] = float(np.max(offline['safety']))
    f.series.update(t_cmd=t_cmd - js.stamp_s[0], tensions=tens, safety=idx, t_js=t - js.stamp_s[0],
                    inside=inside, t_rel=t_rel)
    return f
