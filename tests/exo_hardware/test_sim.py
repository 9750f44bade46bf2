"""Sim loopback: physics against the robot model as oracle, hard stops, servos, cables, states."""
from __future__ import annotations

import numpy as np
import pytest
from exo_description import load_robot

from exo_hardware.backend import ActuatorCommand, BridgeState
from exo_hardware.errors import BridgeStateError, ConfigError
from exo_hardware.sim import SimBackend, SimConfig

FRICTIONLESS = SimConfig(damping=0.0, coulomb=0.0)


@pytest.fixture(scope='module')
def rehab4():
    return load_robot('rehab4')


@pytest.fixture(scope='module')
def cable4():
    return load_robot('cable4')


def raised_arm(robot):
    """A posture inside the limits where gravity pulls (upper arm abducted, elbow bent)."""
    q = 0.5 * (robot.lower + robot.upper)
    assert np.linalg.norm(robot.gravity_torque(q)) > 1.0
    return q


def enabled(robot, q0, config=SimConfig()):
    sim = SimBackend(robot, config, initial_positions=q0)
    sim.open()
    sim.enable()
    return sim


def energy(robot, sim):
    q, v = sim.q, sim.v
    return 0.5 * v @ robot.mass_matrix(q) @ v + robot.potential_energy(q)


def test_nothing_moves_while_disabled(rehab4):
    q0 = raised_arm(rehab4)
    sim = SimBackend(rehab4, initial_positions=q0)
    sim.open()
    assert sim.state is BridgeState.DISABLED
    sim.write(ActuatorCommand(sim.names, effort=rehab4.effort_limit * 0.5))
    sim.step(1.0)
    np.testing.assert_array_equal(sim.q, q0)
    np.testing.assert_array_equal(sim.v, 0.0)


def test_zero_torque_starts_with_the_model_acceleration(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0, FRICTIONLESS)
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(rehab4.nq)))
    dt = 1e-4
    sim.step(dt)
    a_model = rehab4.forward_dynamics(q0, np.zeros(rehab4.nq), np.zeros(rehab4.nq))
    np.testing.assert_allclose(sim.v / dt, a_model, rtol=1e-6, atol=1e-6)


def test_gravity_drops_the_arm_when_enabled_with_zero_torque(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(rehab4.nq)))
    u0 = rehab4.potential_energy(q0)
    for _ in range(50):
        sim.step(0.01)
    assert rehab4.potential_energy(sim.q) < u0 - 1.0
    assert np.all(np.isfinite(sim.q)) and np.all(sim.q >= rehab4.lower) \
        and np.all(sim.q <= rehab4.upper)


def test_frictionless_swing_keeps_its_energy(rehab4):
    q0 = np.clip(np.array([-0.3, 0.3, 0.2, 0.4]), rehab4.lower, rehab4.upper)
    sim = enabled(rehab4, q0, SimConfig(physics_hz=10000.0, damping=0.0, coulomb=0.0))
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(rehab4.nq)))
    e0 = energy(rehab4, sim)
    swing = abs(rehab4.potential_energy(q0) - rehab4.potential_energy(np.zeros(4)))
    for _ in range(20):
        sim.step(0.01)
        assert not sim._at_stop.any(), 'the swing hit a hard stop; pick another start'
    assert abs(energy(rehab4, sim) - e0) < 0.02 * max(swing, 1.0)


def test_damping_removes_energy(rehab4):
    q0 = np.clip(np.array([-0.3, 0.3, 0.2, 0.4]), rehab4.lower, rehab4.upper)
    sim = enabled(rehab4, q0)
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(rehab4.nq)))
    e0 = energy(rehab4, sim)
    sim.step(1.0)
    assert energy(rehab4, sim) < e0


def test_hard_stop_clamps_the_joint_and_kills_its_velocity(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    tau = np.zeros(rehab4.nq)
    tau[-1] = rehab4.effort_limit[-1]
    for _ in range(200):
        sim.write(ActuatorCommand(sim.names, effort=tau))
        sim.step(0.01)
        assert sim.q[-1] <= rehab4.upper[-1]
    assert sim.q[-1] == rehab4.upper[-1]
    assert sim.v[-1] == 0.0
    statuses = sim.poll(10.0)
    statuses = sim.poll(10.01)
    assert any(rehab4.joint_names[-1] in s.values.get('at_hard_stop', '') for s in statuses)


@pytest.mark.parametrize('config', [SimConfig(), SimConfig(coulomb=0.0)], ids=['friction',
                                                                              'no_coulomb'])
def test_position_servo_converges_against_gravity(rehab4, config):
    sim = enabled(rehab4, np.clip(np.zeros(4), rehab4.lower, rehab4.upper), config)
    target = raised_arm(rehab4) + 0.1 * (rehab4.upper - rehab4.lower) * np.array([1, -1, 1, -1])
    sim.write(ActuatorCommand(sim.names, position=target))
    for _ in range(300):
        sim.step(0.01)
    np.testing.assert_allclose(sim.q, target, atol=1e-3)
    np.testing.assert_allclose(sim.v, 0.0, atol=1e-2)
    if config.coulomb == 0.0:      # with stiction the held torque may differ by the friction
        np.testing.assert_allclose(sim.read().effort, rehab4.gravity_torque(target), atol=0.05)


def test_enable_holds_the_position_until_the_first_command(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    for _ in range(200):
        sim.step(0.01)
    np.testing.assert_allclose(sim.q, q0, atol=5e-3)


def test_velocity_servo_tracks_and_quick_stop_holds(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    vel = np.array([0.0, 0.2, 0.0, 0.0])
    sim.write(ActuatorCommand(sim.names, velocity=vel))
    for _ in range(100):
        sim.step(0.01)
    np.testing.assert_allclose(sim.v, vel, atol=1e-2)
    sim.quick_stop()
    assert sim.state is BridgeState.QUICK_STOP
    sim.write(ActuatorCommand(sim.names, velocity=vel))   # discarded
    for _ in range(100):
        sim.step(0.01)
    q_stopped = sim.q
    for _ in range(100):
        sim.step(0.01)
    np.testing.assert_allclose(sim.v, 0.0, atol=1e-3)
    np.testing.assert_allclose(sim.q, q_stopped, atol=1e-3)


def test_fault_holds_until_reset_and_enable(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(4)))
    sim.inject_fault('test')
    q_fault = sim.q
    sim.step(0.5)
    np.testing.assert_array_equal(sim.q, q_fault)
    with pytest.raises(BridgeStateError, match='reset_fault'):
        sim.enable()
    sim.reset_fault()
    assert sim.state is BridgeState.DISABLED
    sim.step(0.5)
    np.testing.assert_array_equal(sim.q, q_fault)
    sim.enable()
    assert sim.state is BridgeState.ENABLED


def test_cable_tension_maps_to_joint_torque_and_cables_only_pull(cable4):
    q0 = raised_arm(cable4)
    sim = enabled(cable4, q0, FRICTIONLESS)
    assert sim.names == tuple(cable4.cable_names) and sim.interfaces == {'effort'}
    tension = np.linspace(-20.0, 40.0, len(sim.names))
    sim.write(ActuatorCommand(sim.names, effort=tension))
    dt = 1e-4
    sim.step(dt)
    applied = np.clip(tension, 0.0, cable4.tension_max)
    np.testing.assert_array_equal(sim.read().effort, applied)
    tau = cable4.cable_jacobian(q0) @ applied
    np.testing.assert_allclose(sim.read_joints().effort, tau, rtol=1e-9, atol=1e-9)
    a_model = cable4.forward_dynamics(q0, np.zeros(cable4.nq), tau)
    np.testing.assert_allclose(sim.v / dt, a_model, rtol=1e-6, atol=1e-6)


def test_all_slack_cables_drop_the_arm_like_zero_torque(cable4):
    q0 = raised_arm(cable4)
    slack = enabled(cable4, q0)
    slack.write(ActuatorCommand(slack.names, effort=-np.ones(len(slack.names))))
    free = SimBackend(cable4, initial_positions=q0, actuation='joint')
    assert free.names == tuple(cable4.joint_names)
    free.open()
    free.enable()
    free.write(ActuatorCommand(free.names, effort=np.zeros(cable4.nq)))
    for _ in range(20):
        slack.step(0.01)
        free.step(0.01)
    np.testing.assert_allclose(slack.q, free.q, atol=1e-12)
    assert np.linalg.norm(slack.q - q0) > 1e-3


def test_cable_states_are_lengths_and_their_rates(cable4):
    q0 = raised_arm(cable4)
    sim = enabled(cable4, q0)
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(len(sim.names))))
    sim.step(0.05)
    s1 = sim.read()
    np.testing.assert_allclose(s1.position, cable4.cable_lengths(sim.q), atol=1e-12)
    dt = 1e-4
    sim.step(dt)
    s2 = sim.read()
    rate = (s2.position - s1.position) / dt
    np.testing.assert_allclose(s1.velocity, rate, atol=0.02 * max(1e-3, np.abs(rate).max()))


def test_cable_robot_is_held_until_the_first_tension_command(cable4):
    q0 = raised_arm(cable4)
    sim = enabled(cable4, q0)
    sim.step(0.5)
    np.testing.assert_array_equal(sim.q, q0)


def test_poll_integrates_the_elapsed_time_and_caps_long_gaps(rehab4):
    sim = enabled(rehab4, raised_arm(rehab4), SimConfig(max_step_s=0.1))
    sim.write(ActuatorCommand(sim.names, effort=np.zeros(4)))
    sim.poll(100.0)
    st = sim.poll(100.01)
    assert st[0].values['substeps'] == '20'
    st = sim.poll(101.01)
    assert st[0].values['substeps'] == '200' and float(st[0].values['lost_time_s']) > 0.89
    assert sim.read().stamp_s == 101.01


def _stepped(robot, q0, pieces):
    """A sim driven by hand: for each (command, dt) write the command and step dt."""
    sim = enabled(robot, q0)
    for cmd, dt in pieces:
        sim.write(cmd)
        sim.step(dt)
    return sim


def _push_after_one_cycle(robot):
    """A 1 kHz sim holding a raised arm for one cycle, then written a 2 N m push (not yet
    polled): (q0, held, push, sim)."""
    q0 = raised_arm(robot)
    held = ActuatorCommand(robot.joint_names, effort=robot.gravity_torque(q0))
    push = ActuatorCommand(robot.joint_names, effort=robot.gravity_torque(q0) + 2.0)
    sim = SimBackend(robot, initial_positions=q0, cycle_s=1e-3)
    sim.open()
    sim.enable()
    sim.poll(10.0)
    sim.write(held)
    sim.poll(10.001)
    sim.write(push)
    return q0, held, push, sim


def test_a_stalled_bridge_cycle_runs_the_gap_on_the_command_in_force(rehab4):
    """Drives keep their last set-point while the master stalls: after a 100 ms gap the command
    written in the late cycle acts over that cycle's last period only, not over the whole gap."""
    q0, held, push, sim = _push_after_one_cycle(rehab4)
    st = sim.poll(10.101)
    assert st[0].values['substeps'] == '200'
    want = _stepped(rehab4, q0, [(held, 0.001), (held, 0.099), (push, 0.001)])
    np.testing.assert_allclose(sim.q, want.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.v, want.v, rtol=0, atol=1e-12)
    acausal = _stepped(rehab4, q0, [(held, 0.001), (push, 0.1)])
    assert np.abs(sim.q - acausal.q).max() > 1e-3     # the push over the whole gap: far off


def test_an_on_time_cycle_applies_its_command_over_the_whole_interval(rehab4):
    q0, held, push, sim = _push_after_one_cycle(rehab4)
    sim.poll(10.0024)                 # 1.4 periods: late, but not a stall
    want = _stepped(rehab4, q0, [(held, 0.001), (push, 0.0014)])
    np.testing.assert_array_equal(sim.q, want.q)
    with pytest.raises(ConfigError, match='cycle_s'):
        SimBackend(rehab4, cycle_s=0.0)


def test_close_is_idempotent_and_leaves_it_disabled(rehab4):
    sim = enabled(rehab4, raised_arm(rehab4))
    sim.close()
    sim.close()
    assert sim.state is BridgeState.DISABLED
    with pytest.raises(BridgeStateError):
        sim.enable()


def test_bad_configuration_is_refused(rehab4):
    with pytest.raises(ConfigError, match='physics_hz'):
        SimConfig(physics_hz=500.0)
    with pytest.raises(ConfigError, match='initial_positions'):
        SimBackend(rehab4, initial_positions=rehab4.upper + 0.1)
    with pytest.raises(ConfigError, match='damping'):
        SimBackend(rehab4, SimConfig(damping=[0.1, 0.2]))


def test_emulator_dynamics_moves_the_arm_as_the_sim_loopback(rehab4):
    from exo_hardware.sim import emulator_dynamics
    q0 = raised_arm(rehab4)
    on = {'value': False}
    dyn = emulator_dynamics(rehab4, initial_positions=q0, powered=lambda: on['value'],
                            measured=lambda: q0)
    ref = enabled(rehab4, q0)
    effort = np.array([5.0, -3.0, 1.0, 2.0])
    for _ in range(10):                                  # unpowered: brakes hold
        pos, vel = dyn(0.01, effort)
    np.testing.assert_array_equal(pos, q0)
    np.testing.assert_array_equal(vel, 0.0)
    on['value'] = True
    for _ in range(30):
        pos, vel = dyn(0.01, effort)
        ref.write(ActuatorCommand(ref.names, effort=effort))
        ref.step(0.01)
    np.testing.assert_allclose(pos, ref.q, atol=1e-12)
    np.testing.assert_allclose(vel, ref.v, atol=1e-12)
    assert np.linalg.norm(pos - q0) > 0.01


def test_emulator_dynamics_for_cables_reports_lengths(cable4):
    from exo_hardware.sim import emulator_dynamics
    q0 = raised_arm(cable4)
    dyn = emulator_dynamics(cable4, initial_positions=q0)
    pos, vel = dyn(0.0, np.zeros(6))
    np.testing.assert_allclose(pos, cable4.cable_lengths(q0), atol=1e-12)


def test_enable_takes_over_gravity_without_a_sag(rehab4):
    q0 = raised_arm(rehab4)
    sim = enabled(rehab4, q0)
    sag = 0.0
    for _ in range(100):
        sim.step(0.005)
        sag = max(sag, np.abs(sim.q - q0).max())
    assert sag < 1e-4
    np.testing.assert_allclose(sim.read().effort, rehab4.gravity_torque(q0), atol=1e-2)


def reference_cycle(robot, q, v, tension, dt, config):
    """One bridge cycle of the sim's scheme written out with the public model API: semi-implicit
    Euler substeps, implicit viscous and impulsive Coulomb friction with the effective inertia
    1 / diag(inv(M)) taken at the cycle's start, cable torque J(q0) T held over the cycle."""
    n_sub = max(1, int(np.ceil(dt * config.physics_hz - 1e-9)))
    h = dt / n_sub
    m_eff = 1.0 / np.diag(np.linalg.inv(robot.mass_matrix(q)))
    tau = robot.cable_jacobian(q) @ np.clip(tension, 0.0, robot.tension_max)
    visc = 1.0 / (1.0 + h * config.damping / m_eff)
    dv_c = h * config.coulomb / m_eff
    for _ in range(n_sub):
        v = (v + h * robot.forward_dynamics(q, v, tau)) * visc
        v = np.where(np.abs(v) <= dv_c, 0.0, v - np.sign(v) * dv_c)
        q = q + h * v
        lo, hi = q < robot.lower, q > robot.upper
        q = np.clip(q, robot.lower, robot.upper)
        v = np.where(lo, np.maximum(v, 0.0), np.where(hi, np.minimum(v, 0.0), v))
    return q, v


def test_cable_sim_matches_the_written_out_scheme_over_a_short_motion(cable4):
    """The per-cycle terms (cable Jacobian once per cycle, diag(M^-1) by pinocchio's Minverse
    instead of inverting M) change nothing beyond rounding: q, v within 1e-9 over 0.5 s."""
    config = SimConfig()
    q0 = raised_arm(cable4)
    sim = enabled(cable4, q0, config)
    q, v = q0.copy(), np.zeros(cable4.nq)
    sim.poll(0.0)
    moved = 0.0
    for k in range(1, 501):
        tension = 20.0 + 15.0 * np.sin(2 * np.pi * 2.0 * k * 1e-3 + np.arange(6))
        sim.write(ActuatorCommand(sim.names, effort=tension))
        sim.poll(k * 1e-3)
        q, v = reference_cycle(cable4, q, v, tension, 1e-3, config)
        np.testing.assert_allclose(sim.q, q, atol=1e-9)
        np.testing.assert_allclose(sim.v, v, atol=1e-9)
        moved = max(moved, float(np.max(np.abs(q - q0))))
    assert moved > 0.05
