"""VSDH (paper 001, Eqs. 15-19 and 51) in closed loop on rehab4's forward dynamics, Sec. 4.1."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cable4_motion import rk4

from exo_description import load_robot
from exo_controller.errors import ControllerInputError
from exo_controller.joint_control import load_loop_params
from exo_controller.vsdh import PlaneConstraint, Vsdh

Q0 = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
X_D = np.array([0.4989, 0.0887, -0.3229])
PAPER_EQ19 = dict(damping=[8, 10, 6, 2], stiffness=[25, 35, 30, 20], lambda_gain=50.0)
PAPER_EQ51 = dict(damping=[1, 2.5, 0.3, 0.5], stiffness=[10, 15, 15, 1])


@pytest.fixture(scope='module')
def robot():
    return load_robot('rehab4')


def suite_vsdh(robot, **kw):
    p = load_loop_params('rehab4')
    args = dict(damping=p.vsdh_damping, stiffness=p.vsdh_stiffness, lambda_mode=p.lambda_mode,
                plane_omega_rad_s=p.plane_omega_rad_s or 0.3 * p.rate_hz,
                spring_saturation_m=p.spring_saturation_m, posture_gain=p.posture_gain)
    args.update(kw)
    return Vsdh(robot, **args)


def continuous(robot, law, t_end, joints=False):
    """Eq. 20's closed loop (law evaluated continuously), stiff-capable LSODA, 100 samples/s."""
    law.set_goal(X_D, p_start=robot.end_point(Q0))
    plane = PlaneConstraint(robot.end_point(Q0), X_D)

    def f(t, y):
        q, v = y[:4], y[4:]
        return np.r_[v, robot.forward_dynamics(q, v, law.step(t, q, v))]
    ts = np.linspace(0.0, t_end, int(round(t_end * 100)) + 1)
    sol = solve_ivp(f, (0.0, t_end), np.r_[Q0, np.zeros(4)], method='LSODA', t_eval=ts,
                    rtol=1e-9, atol=1e-10)
    assert sol.success, sol.message
    x = np.array([robot.end_point(y[:4]) for y in sol.y.T])
    err = np.linalg.norm(x - X_D, axis=1)
    dist = np.array([plane.distance(p) for p in x])
    return (ts, err, dist, sol.y[:4].T) if joints else (ts, err, dist)


def report(label, ts, err, dist, every_s=1.0):
    step = int(round(every_s / (ts[1] - ts[0])))
    rows = ' '.join(f'{ts[i]:.1f}s:{1e3 * err[i]:.1f}/{1e3 * dist[i]:+.2f}' for i in range(0, len(ts), step))
    print(f'{label}: error/plane distance [mm] {rows}; max |plane distance| '
          f'{np.max(np.abs(dist)):.2e} m')


def test_start_point_matches_paper_sec_4_1(robot):
    np.testing.assert_allclose(robot.end_point(Q0), [0.4473, -0.2968, 0.1713], atol=1e-4)


def test_paper_gains_eq19_and_eq51_both_converge(robot):
    t_end = 20.0
    for label, law in (('Eq. 19 paper gains (constraint force)', Vsdh(robot, **PAPER_EQ19)),
                       ('Eq. 51 paper gains', Vsdh(robot, **PAPER_EQ51, lambda_mode='none'))):
        ts, err, dist = continuous(robot, law, t_end)
        report(label, ts, err, dist, every_s=2.0)
        i5, i10 = int(5 * 100), int(10 * 100)
        assert err[-1] < 0.1 * err[0]                    # 0.63 m -> below 63 mm
        assert err[-1] < err[i10] < err[i5] < err[0]     # slow, but converging


def test_suite_gains_reach_1mm_in_5s_and_keep_the_plane(robot):
    ts, err, dist, q = continuous(robot, suite_vsdh(robot), 5.0, joints=True)
    report('Eq. 19 suite gains (constraint force)', ts, err, dist, every_s=0.5)
    print(f'final posture {np.rad2deg(q[-1]).round(1).tolist()} deg, paper q(inf) = '
          '(-60, 100, -20, 45) deg')
    assert err[-1] <= 1e-3
    assert np.max(np.abs(dist)) <= 1e-6
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)     # the posture term
    ts51, err51, dist51 = continuous(robot, suite_vsdh(robot, lambda_mode='none'), 5.0)
    report('Eq. 51 suite gains', ts51, err51, dist51, every_s=0.5)
    assert np.max(np.abs(dist51)) >= 0.01               # without the term: tens of mm off


def test_lambda_readings_constant_and_penalty_do_not_keep_the_plane(robot):
    out = {}
    for mode in ('constraint', 'penalty', 'constant', 'none'):
        _, _, dist = continuous(robot, Vsdh(robot, **PAPER_EQ19, lambda_mode=mode), 5.0)
        out[mode] = np.max(np.abs(dist))
    print('max plane distance with the paper Eq. 19 gains [m]:',
          {k: f'{v:.2e}' for k, v in out.items()})
    assert out['constraint'] <= 1e-6
    assert out['penalty'] > 1e-3 and out['constant'] > 1e-3


def test_suite_gains_as_a_1khz_sampled_controller(robot):
    """Torque held over each 1 ms period (zero-order hold), plant integrated by RK4."""
    dt = 1e-3
    law = suite_vsdh(robot, sample_period_s=dt, plane_omega_rad_s=0.3 / dt)
    law.set_goal(X_D, p_start=robot.end_point(Q0))
    plane = PlaneConstraint(robot.end_point(Q0), X_D)
    q, v = Q0.copy(), np.zeros(4)
    dists, errs, peak = [], [], np.zeros(4)
    for k in range(5000):
        tau = law.step(k * dt, q, v)
        peak = np.maximum(peak, np.abs(tau))
        q, v = rk4(robot, q, v, tau, dt)
        x = robot.end_point(q)
        dists.append(plane.distance(x))
        errs.append(np.linalg.norm(x - X_D))
    print(f'1 kHz: error at 1/2/3/4/5 s [mm] '
          f'{[round(1e3 * float(errs[i]), 3) for i in (999, 1999, 2999, 3999, 4999)]}, '
          f'max |plane distance| {np.max(np.abs(dists)):.2e} m, peak |tau|/limit '
          f'{np.round(peak / robot.effort_limit, 2).tolist()}')
    assert errs[-1] <= 1e-3
    assert np.max(np.abs(dists)) <= 1e-6
    assert np.all(peak <= robot.effort_limit)


def test_constraint_force_obeys_the_decay_law(robot):
    """phi_ddot = -2 zeta w phi_dot - w^2 phi, checked by finite differences of the motion."""
    law = Vsdh(robot, [2, 2, 1, 1], [300, 300, 300], 'constraint', plane_omega_rad_s=20.0)
    q = np.deg2rad([-40.0, 50.0, -10.0, 70.0])
    v = np.array([0.3, -0.2, 0.4, 0.1])
    p_start = robot.end_point(q) + np.array([0.0, 0.02, 0.0])   # start off the plane
    law.set_goal(X_D, p_start=p_start)
    tau = law.step(0.0, q, v)
    n = law.plane.normal
    h = 1e-5
    a = robot.forward_dynamics(q, v, tau)
    phi = lambda s: n @ robot.end_point(q + v * s + 0.5 * a * s * s)
    phi_dd = (phi(h) - 2 * phi(0.0) + phi(-h)) / h ** 2
    phi_d = n @ robot.end_point_jacobian(q) @ v
    assert phi_dd == pytest.approx(-2 * 20.0 * phi_d - 400.0 * phi(0.0), rel=1e-4, abs=1e-6)


def test_bad_inputs_raise_typed_errors(robot):
    with pytest.raises(ControllerInputError, match='collinear'):
        PlaneConstraint([0.1, 0.2, 0.3], [0.2, 0.4, 0.6])
    with pytest.raises(ControllerInputError, match='stiffness has 2 values'):
        Vsdh(robot, [1, 1, 1, 1], [1, 2])
    with pytest.raises(ControllerInputError, match='lambda_mode'):
        Vsdh(robot, [1, 1, 1, 1], [1, 1, 1], lambda_mode='push')
    with pytest.raises(ControllerInputError, match='no target'):
        Vsdh(robot, [1, 1, 1, 1], [1, 1, 1], lambda_mode='none').step(0.0, Q0, np.zeros(4))
