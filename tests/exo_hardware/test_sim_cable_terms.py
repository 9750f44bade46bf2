"""The sim's cable terms (one-pass CableKinematics) equal Robot's lengths and Jacobian."""
import numpy as np
from exo_description import load_robot

from exo_hardware.backend import ActuatorCommand
from exo_hardware.sim import SimBackend, SimConfig


def test_cable_samples_are_robot_lengths_and_minus_jacobian_transpose_v():
    robot = load_robot('cable4')
    sim = SimBackend(robot, SimConfig(), initial_positions=0.5 * (robot.lower + robot.upper))
    sim.open()
    sim.enable()
    rng = np.random.default_rng(12)
    t = 0.0
    sim.poll(t)
    for _ in range(300):
        sim.write(ActuatorCommand(sim.names, effort=rng.uniform(0.0, 60.0, size=6)))
        t += 1e-3
        sim.poll(t)
        sample = sim.read()
        q, v = sim.q, sim.v
        np.testing.assert_allclose(sample.position, robot.cable_lengths(q), atol=1e-14, rtol=0)
        np.testing.assert_allclose(sample.velocity, -(robot.cable_jacobian(q).T @ v),
                                   atol=1e-12, rtol=0)
