"""Safety supervisor: each limit trips with a message naming it; normal motion does not trip."""
from __future__ import annotations

import math

import numpy as np
import pytest
from exo_description import load_robot

from exo_hardware.backend import ActuatorCommand, ActuatorSample
from exo_hardware.errors import ConfigError
from exo_hardware.sim import SimBackend, SimConfig
from exo_hardware.supervisor import REDUCED_SPEED_M_S, StopCategory1, Supervisor, \
    SupervisorConfig, cable_hold_tensions, supervisor_limits

IND6 = load_robot('industrial6')
REHAB4 = load_robot('rehab4')
CABLE4 = load_robot('cable4')
Q0_IND6 = np.array([0.471238898, 0.628318531, 0.0, 1.256637061, -0.628318531, 0.942477796])


def sample(robot, q, v=None, tau=None, names=None):
    n = robot.nq
    return ActuatorSample(tuple(names or robot.joint_names), np.asarray(q, dtype=float),
                          np.zeros(n) if v is None else np.asarray(v, dtype=float),
                          np.zeros(n) if tau is None else np.asarray(tau, dtype=float), 0.0)


def supervisor(robot=IND6, **cfg):
    config = SupervisorConfig(**cfg)
    return Supervisor(supervisor_limits(robot, config), config, robot)


def test_velocity_breach_names_the_limit_joint_and_value_after_confirm_cycles():
    sup = supervisor()
    sup.rearm(sample(IND6, Q0_IND6))
    v = np.zeros(6)
    v[4] = 3.12
    assert sup.check(sample(IND6, Q0_IND6, v)) is None          # one sample: jitter
    breach = sup.check(sample(IND6, Q0_IND6, v))
    assert breach.message == 'velocity limit: joint_5 at 3.12 rad/s > 2.50 rad/s'
    sup.rearm(sample(IND6, Q0_IND6))
    v[4] = 2.49
    assert all(sup.check(sample(IND6, Q0_IND6, v)) is None for _ in range(10))


def test_velocity_factor_scales_the_urdf_limit():
    sup = supervisor(velocity_factor=1.2)
    v = np.full(6, 2.9)
    assert all(sup.check(sample(IND6, Q0_IND6, v)) is None for _ in range(5))
    v[0] = 3.1
    sup.check(sample(IND6, Q0_IND6, v))
    assert 'joint_1 at 3.10 rad/s > 3.00 rad/s' in sup.check(sample(IND6, Q0_IND6, v)).message


def test_position_trips_only_on_motion_into_the_margin_band():
    sup = supervisor(REHAB4)
    # elbow starts at its lower limit (0): resting there, or leaving the band, is fine
    q = np.array([-0.5, 0.3, 0.0, 0.0])
    sup.rearm(sample(REHAB4, q))
    for elbow in (0.0, 0.0, 0.004, 0.01, 0.03, 0.5):
        q[3] = elbow
        assert sup.check(sample(REHAB4, q)) is None, elbow
    # back into the band: trips beyond the tolerance
    q[3] = 0.017
    assert sup.check(sample(REHAB4, q)) is None
    q[3] = 0.012
    breach = sup.check(sample(REHAB4, q))
    assert breach is not None and breach.limit == 'position limit'
    assert breach.message == 'position limit: elbow_flexion at 0.01 rad < 0.02 rad'


def test_position_upper_band_and_a_joint_started_inside_it_may_not_go_deeper():
    sup = supervisor(IND6, position_margin_rad=0.05)
    q = Q0_IND6.copy()
    q[0] = 2.95                                # inside the band (upper 2.9671 - 0.05)
    sup.rearm(sample(IND6, q))
    q[0] = 2.953
    assert sup.check(sample(IND6, q)) is None  # within the tolerance
    q[0] = 2.9601
    breach = sup.check(sample(IND6, q))
    assert breach is not None and 'joint_1' in breach.message and '>' in breach.message


def test_effort_and_tension_bounds_and_non_finite_measurements():
    sup = supervisor()
    tau = np.zeros(6)
    tau[5] = 5.2
    breach = sup.check(sample(IND6, Q0_IND6, tau=tau))
    assert breach.message == 'effort limit: joint_6 at 5.20 N m > 5.00 N m'
    v = np.zeros(6)
    v[2] = math.nan
    assert 'measured velocity' in supervisor().check(sample(IND6, Q0_IND6, v)).message
    cab = supervisor(CABLE4)
    q = np.array([1.05812, 0.632265, 0.809743, 0.488101])
    tension = np.full(6, 50.0)
    cables = ActuatorSample(CABLE4.cable_names, np.zeros(6), np.zeros(6), tension, 0.0)
    assert cab.check(sample(CABLE4, q), cables) is None
    tension[4] = 120.0
    breach = cab.check(sample(CABLE4, q), cables)
    assert breach.message == 'tension limit: cable_5 at 120.00 N > 100.00 N'


def test_runaway_needs_sustained_saturation_with_growing_speed():
    sup = supervisor(runaway_cycles=4)
    tau = np.zeros(6)
    tau[1] = 39.0                              # 97.5 % of 40 N m
    # saturated against a stop, not moving: no runaway
    assert all(sup.check(sample(IND6, Q0_IND6, tau=tau)) is None for _ in range(20))
    sup.rearm(None)
    hits = []
    for k in range(8):
        v = np.zeros(6)
        v[1] = 0.1 * k
        hits.append(sup.check(sample(IND6, Q0_IND6, v, tau)))
    first = next(i for i, b in enumerate(hits) if b is not None)
    assert first == 3 and hits[first].joint == 'joint_2' and 'runaway' in hits[first].limit


def test_end_point_speed_cap_and_reduced_speed():
    assert SupervisorConfig(reduced_speed=True).end_point_speed_cap_m_s == REDUCED_SPEED_M_S
    assert SupervisorConfig(end_point_speed_max_m_s=0.1,
                            reduced_speed=True).end_point_speed_cap_m_s == 0.1
    assert SupervisorConfig().end_point_speed_cap_m_s == 0.0
    sup = supervisor(reduced_speed=True)
    J = IND6.end_point_jacobian(Q0_IND6)
    v = np.linalg.pinv(J) @ np.array([0.3, 0.0, 0.0])      # 0.30 m/s at the tool
    assert sup.check(sample(IND6, Q0_IND6, v)) is None
    breach = sup.check(sample(IND6, Q0_IND6, v))
    assert breach.message == 'end-point speed limit: end point at 0.30 m/s > 0.25 m/s'
    off = supervisor()
    assert all(off.check(sample(IND6, Q0_IND6, v)) is None for _ in range(3))


def test_forecast_refuses_a_torque_that_would_pass_the_velocity_limit():
    sup = supervisor()
    at_rest = sample(IND6, Q0_IND6)
    g = IND6.gravity_torque(Q0_IND6)
    assert sup.forecast(at_rest, g) is None
    assert sup.forecast(at_rest, g + 0.01 * IND6.effort_limit) is None
    rogue = g.copy()
    rogue[4] = 20.0
    breach = sup.forecast(at_rest, rogue)
    assert breach is not None and breach.joint == 'joint_5' and 'forecast' in breach.limit
    # pushing into a hard stop does not move the joint
    q = Q0_IND6.copy()
    q[4] = IND6.lower[4]
    push = IND6.gravity_torque(q)
    push[4] -= 20.0
    assert supervisor(forecast_s=0.05).forecast(sample(IND6, q), push) is None
    assert supervisor(forecast_s=0.0).forecast(at_rest, rogue) is None


def test_normal_motion_in_the_sim_does_not_trip():
    """A computed-torque loop along a 2 s cosine move, checked every 5 ms cycle: no breach."""
    t = [0.0]
    sim = SimBackend(IND6, SimConfig(damping=0.0, coulomb=0.0), Q0_IND6, clock=lambda: t[0])
    sim.open()
    sim.enable()
    sup = supervisor()
    sup.rearm(sim.read_joints())
    q_goal = Q0_IND6 + np.array([0.6, -0.4, 0.5, -0.5, 0.6, -0.8])
    for k in range(500):
        s = sim.read_joints()
        phase = min(1.0, t[0] / 2.0)
        q_d = Q0_IND6 + (q_goal - Q0_IND6) * 0.5 * (1 - math.cos(math.pi * phase))
        tau = IND6.inverse_dynamics(s.position, s.velocity, 100.0 * (q_d - s.position)
                                    - 20.0 * s.velocity)
        tau = np.clip(tau, -IND6.effort_limit, IND6.effort_limit)
        assert sup.forecast(s, tau) is None, k
        sim.write(ActuatorCommand(IND6.joint_names, effort=tau))
        t[0] += 0.005
        sim.poll(t[0])
        assert sup.check(sim.read_joints()) is None, k


def test_stop_category_1_disables_at_rest_or_after_the_timeout():
    stop = StopCategory1(SupervisorConfig(stop_timeout_s=0.5))
    assert not stop.step(0.0, np.zeros(3))
    stop.begin(10.0)
    assert not stop.step(10.01, np.array([0.5, 0.0, 0.0]))
    assert not stop.step(10.02, np.array([0.01, 0.0, 0.0]))
    assert stop.step(10.03, np.zeros(3)) and not stop.active
    stop.begin(20.0)
    assert not stop.step(20.4, np.array([1.0, 0, 0]))
    assert stop.step(20.5, np.array([1.0, 0, 0]))


@pytest.mark.parametrize('field,value,says', [
    ('position_margin_rad', -0.1, 'position_margin_rad'),
    ('velocity_factor', 0.0, 'velocity_factor'),
    ('velocity_factor', 3.0, '<= 2.0'),
    ('runaway_cycles', 0, 'runaway_cycles'),
    ('saturation_fraction', 0.2, 'saturation_fraction'),
    ('forecast_s', math.nan, 'forecast_s'),
    ('stop_timeout_s', -1.0, 'stop_timeout_s'),
])
def test_bad_config_names_the_field_and_the_bound(field, value, says):
    with pytest.raises(ConfigError, match=says):
        SupervisorConfig(**{field: value})


def test_summary_lists_the_limits():
    values = supervisor(CABLE4).summary()
    assert values['velocity_max_rad_s'] == '3,3,3,3'
    assert values['tension_max_n'] == '150,150,150,150,100,100'
    assert values['position_margin_rad'] == '0.02'


def test_cable_hold_tensions_stop_a_sagging_arm():
    q0 = np.array([1.05812, 0.632265, 0.809743, 0.488101])
    t = [0.0]
    sim = SimBackend(CABLE4, SimConfig(damping=0.3, coulomb=0.05), q0, clock=lambda: t[0])
    sim.open()
    sim.enable()
    for _ in range(5):                          # no tension: it sags
        sim.write(ActuatorCommand(CABLE4.cable_names, effort=np.zeros(6)))
        t[0] += 0.01
        sim.poll(t[0])
    q_hold = sim.q
    assert np.abs(sim.v).max() > 0.3
    for _ in range(200):
        s = sim.read_joints()
        tension = cable_hold_tensions(CABLE4, s.position, s.velocity, q_hold)
        assert np.all(tension >= 0) and np.all(tension <= CABLE4.tension_max)
        sim.write(ActuatorCommand(CABLE4.cable_names, effort=tension))
        t[0] += 0.01
        sim.poll(t[0])
    assert np.abs(sim.v).max() < 0.01
    assert np.abs(sim.q - q_hold).max() < 0.1
