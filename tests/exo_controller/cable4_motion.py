"""Shared set-up for the tracking tests: paper 002's motion on cable4 (Sec. V, Fig. 8)."""
import numpy as np

from exo_controller.reference import JointTrajectoryReference

X_I = np.array([-0.4731, -0.1698, 0.2536])
X_F = np.array([-0.4321, -0.2044, 0.3156])
X_I_ERR = np.array([-0.4684, -0.1757, 0.2612])     # the start with the "small error"
DURATION_S = 2.0


def poly4_reference(q_i, q_f, duration_s=DURATION_S, samples=201):
    """4th-order polynomial per joint, rest to rest (paper 002 Eqs. 6-9, k = 0 minimum norm)."""
    t_f = duration_s
    m = np.array([[1, 0, 0, 0, 0], [1, t_f, t_f ** 2, t_f ** 3, t_f ** 4],
                  [0, 1, 0, 0, 0], [0, 1, 2 * t_f, 3 * t_f ** 2, 4 * t_f ** 3]])
    coef = np.linalg.pinv(m) @ np.array([q_i, q_f, np.zeros_like(q_i), np.zeros_like(q_i)])
    t = np.linspace(0.0, t_f, samples)
    one, zero = np.ones_like(t), np.zeros_like(t)
    pos = np.column_stack([one, t, t ** 2, t ** 3, t ** 4]) @ coef
    vel = np.column_stack([zero, one, 2 * t, 3 * t ** 2, 4 * t ** 3]) @ coef
    acc = np.column_stack([zero, zero, 2 * one, 6 * t, 12 * t ** 2]) @ coef
    return JointTrajectoryReference(t, pos, vel, acc)


def rk4(robot, q, v, tau, dt):
    def f(q_, v_):
        return v_, robot.forward_dynamics(q_, v_, tau)
    k1 = f(q, v)
    k2 = f(q + dt / 2 * k1[0], v + dt / 2 * k1[1])
    k3 = f(q + dt / 2 * k2[0], v + dt / 2 * k2[1])
    k4 = f(q + dt * k3[0], v + dt * k3[1])
    return (q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def track(robot, law, ref, q0, t_end=4.0, dt=1e-3):
    """Closed loop at 1 kHz (torque held over each period); end-point error over time [m]."""
    q, v = q0.copy(), np.zeros(robot.nq)
    err, peak = [], 0.0
    for k in range(int(round(t_end / dt))):
        s = ref.sample(k * dt)
        tau = law.step(k * dt, q, v, s.q, s.v, s.a)
        peak = max(peak, float(np.max(np.abs(tau) / robot.effort_limit)))
        q, v = rk4(robot, q, v, tau, dt)
        err.append(np.linalg.norm(robot.end_point(q) - robot.end_point(ref.sample((k + 1) * dt).q)))
    err = np.array(err)
    bad = np.flatnonzero(err > 1e-3)
    settle_s = (bad[-1] + 1) * dt if bad.size else 0.0
    return err, settle_s, peak


def cable4_start(robot):
    q_i = robot.inverse_kinematics(X_I)
    q_f = robot.inverse_kinematics(X_F, q_seed=q_i)
    q_start = robot.inverse_kinematics(X_I_ERR, q_seed=q_i)
    return q_i, q_f, q_start
