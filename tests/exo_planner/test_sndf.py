"""SNDF bell-shaped profile (paper 001, Eqs. 47-50): peak at mid-time, symmetric, exact end."""
import numpy as np
import pytest

from exo_planner.errors import PlannerInputError
from exo_planner.sndf import SNDF_PEAK_FACTOR, sndf_duration_for_limits, sndf_joint, sndf_profile

Q0 = np.radians([-30.0, 20.0, 0.0, 60.0])      # paper 001, Section 4.1 q(0)
QF = np.radians([-60.0, 100.0, -20.0, 45.0])   # q(inf)


@pytest.mark.parametrize('zero_end', [False, True])
def test_joint_speed_peaks_at_mid_time_symmetric_and_reaches_the_end_exactly(zero_end):
    T = 2.0
    t, q, qd, qdd = sndf_joint(Q0, QF, T, rate_hz=1000.0, zero_end_velocity=zero_end)
    assert t.size == 2001
    mid = t.size // 2
    assert t[mid] == pytest.approx(T / 2)
    for j in range(4):
        assert int(np.argmax(np.abs(qd[:, j]))) == mid
    np.testing.assert_allclose(qd, qd[::-1], rtol=0, atol=1e-9)          # symmetric about T/2
    np.testing.assert_array_equal(q[-1], QF)
    np.testing.assert_array_equal(q[0], Q0)
    if not zero_end:
        peak = SNDF_PEAK_FACTOR * np.abs(QF - Q0) / T
        np.testing.assert_allclose(np.abs(qd[mid]), peak, rtol=1e-12)
    else:
        np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-15)


def test_profile_derivatives_agree_with_finite_differences_and_its_integral_is_one():
    T = 1.7
    t = np.linspace(0.01, T - 0.01, 200)
    h = 1e-6
    for zero_end in (False, True):
        s, ds, dds = sndf_profile(t, T, zero_end)
        sp, dsp, _ = sndf_profile(t + h, T, zero_end)
        sm, dsm, _ = sndf_profile(t - h, T, zero_end)
        np.testing.assert_allclose(ds, (sp - sm) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(dds, (dsp - dsm) / (2 * h), rtol=1e-5, atol=1e-6)
        fine = np.linspace(0.0, T, 200001)
        area = np.trapezoid(sndf_profile(fine, T, zero_end)[1], fine)
        assert area == pytest.approx(1.0, abs=1e-9)


def test_duration_for_limits_keeps_the_peak_speed_inside_the_scaled_limit():
    dq = QF - Q0
    vlim = np.array([1.0, 1.0, 0.5, 2.0])
    T = sndf_duration_for_limits(dq, vlim, velocity_scale=0.5, min_duration_s=0.1)
    _, _, qd, _ = sndf_joint(Q0, QF, T, rate_hz=2000.0)
    assert np.all(np.max(np.abs(qd), axis=0) <= 0.5 * vlim + 1e-12)


def test_bad_sndf_input_is_rejected():
    with pytest.raises(PlannerInputError, match='duration_s'):
        sndf_profile(0.1, 0.0)
    with pytest.raises(PlannerInputError, match='non-finite'):
        sndf_joint([0.0, np.nan], [1.0, 1.0], 1.0)
    with pytest.raises(PlannerInputError, match='joint limits'):
        sndf_joint([0.0], [2.0], 1.0, lower=np.array([-1.0]), upper=np.array([1.0]))


PAPER_X_D = np.array([0.4989, 0.0887, -0.3229])   # paper 001, Sec. 4.1 (4 decimals)


def test_rehab4_joint_sndf_from_paper_q0_to_q_inf_arrives_at_x_d():
    exo_description = pytest.importorskip('exo_description')
    robot = exo_description.load_robot('rehab4')
    t, q, qd, qdd = sndf_joint(Q0, QF, 3.0, rate_hz=1000.0, lower=robot.lower, upper=robot.upper)
    x_end = robot.end_point(q[-1])
    np.testing.assert_allclose(x_end, robot.end_point(QF), atol=1e-12)
    np.testing.assert_allclose(x_end, PAPER_X_D, atol=1e-6 + 1.5e-4)   # paper rounds x_d
    np.testing.assert_allclose(robot.end_point(q[0]), [0.4473, -0.2968, 0.1713], atol=1e-4)
    ends = np.array([robot.end_point(qk) for qk in q[::100]])
    assert np.all(np.isfinite(ends))


def test_rehab4_cartesian_sndf_arrives_at_the_paper_x_d_within_1e_6_m():
    exo_description = pytest.importorskip('exo_description')
    from exo_planner.zd import ZDOptions, sndf_cartesian
    robot = exo_description.load_robot('rehab4')
    plan = sndf_cartesian(robot, Q0, PAPER_X_D, 3.0,
                          ZDOptions(pe_constraint=False, rate_hz=200.0, substeps=5))
    assert plan.ok, plan.message
    assert np.linalg.norm(plan.end_points[-1] - PAPER_X_D) <= 1e-6
    assert np.linalg.norm(robot.end_point(plan.positions[-1]) - PAPER_X_D) <= 1e-6
    # straight line with a bell-shaped speed peaking at mid-time
    speed = np.linalg.norm(np.gradient(plan.end_points, plan.times_s, axis=0), axis=1)
    assert abs(plan.times_s[np.argmax(speed)] - 1.5) < 0.02
    d = PAPER_X_D - plan.end_points[0]
    rel = plan.end_points - plan.end_points[0]
    off_line = np.linalg.norm(np.cross(rel, d), axis=1) / np.linalg.norm(d)
    assert off_line.max() < 1e-6
    assert np.all(plan.positions >= robot.lower - 1e-9)
    assert np.all(plan.positions <= robot.upper + 1e-9)
