"""Joint reactions of paper 002 Eq. 12 and the min-max safety allocation of Eq. 13."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_controller.errors import ControllerInputError
from exo_controller.reaction import CRITICAL_VALUES, REACTION_NAMES, ReactionModel
from exo_controller.tension import TensionAllocator

X_I = np.array([-0.4731, -0.1698, 0.2536])   # paper 002 Sec. V, start and goal wrist points [m]
X_F = np.array([-0.4321, -0.2044, 0.3156])
DURATION_S = 2.0
SAMPLES = 200


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


@pytest.fixture(scope='module')
def placed_robot(robot):
    """cable4 with its motors placed by the static-workspace optimiser (paper 002: motion after III-B)."""
    from exo_planner.static_workspace import MfuvGrid, StaticWorkspace, optimize_motor_angles
    ws = StaticWorkspace(robot, grid=MfuvGrid(n_radius=3, n_azimuth=7, n_elevation=7))
    res = optimize_motor_angles(ws, restarts=20, max_evaluations=250)
    return robot.with_motor_angles(res.angles_after_rad)


def paper_motion(robot):
    """x_i -> x_f by IK and the 4th-order polynomial of paper 002 Eqs. 6-9 (k = 0), 200 samples."""
    from exo_planner.poly_nullspace import poly_coefficients, poly_evaluate
    q_i, q_f = robot.inverse_kinematics(X_I), robot.inverse_kinematics(X_F)
    zero = np.zeros(robot.nq)
    a, _, _ = poly_coefficients(q_i, q_f, zero, zero, 0.0, DURATION_S, zero)
    return poly_evaluate(a, np.linspace(0.0, DURATION_S, SAMPLES))


def test_critical_values_are_the_papers():
    assert CRITICAL_VALUES == {'shoulder_force': 100.0, 'shoulder_moment': 4.0,
                               'elbow_force': 20.0, 'elbow_moment': 1.0}
    assert REACTION_NAMES[0] == 'shoulder_force'


def test_force_model_jacobian_matches_robot_cable_jacobian(robot):
    model = ReactionModel(robot)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper)
        np.testing.assert_allclose(model.cable_jacobian(q), robot.cable_jacobian(q), atol=1e-12)


@pytest.mark.parametrize('method', ['min_norm', 'safety'])
def test_reaction_moments_along_every_joint_axis_vanish_along_the_paper_motion(robot, method):
    """Paper 002 Fig. 10: the moment each joint transmits has no component along its axis."""
    model = ReactionModel(robot)
    alloc = TensionAllocator(robot, method)
    q, qd, qdd = paper_motion(robot)
    step = 1 if method == 'min_norm' else 10
    for k in range(0, SAMPLES, step):
        tau = robot.inverse_dynamics(q[k], qd[k], qdd[k])
        res = alloc.allocate(q[k], tau, qd[k], qdd[k])
        assert res.feasible, f'sample {k} infeasible: {res}'
        rx = model.reactions(q[k], qd[k], qdd[k], res.tensions_n)
        assert np.max(np.abs(rx.axis_moments_nm)) <= 1e-9, (k, rx.axis_moments_nm)
        # explicit form for the elbow and the upper-arm joint: moment . axis
        data = model.data
        pin.computeJointJacobians(robot.model, data, q[k])
        elbow_axis = data.J[3:, robot.nq - 1]
        shoulder_axis = data.J[3:, robot.nq - 2]
        assert abs(rx.elbow_moment_nm @ elbow_axis) <= 1e-9
        assert abs(rx.shoulder_moment_nm @ shoulder_axis) <= 1e-9


def test_reaction_forces_satisfy_newtons_law_of_each_subtree(robot):
    """Independent check of Eq. 12's force rows: sum m a_C = -f + cable forces + m g per subtree."""
    model = ReactionModel(robot)
    alloc = TensionAllocator(robot)
    rng = np.random.default_rng(3)
    m = robot.model
    data = m.createData()
    checked = 0
    for _ in range(40):
        q = rng.uniform(robot.lower, robot.upper)
        qd = rng.normal(scale=0.5, size=robot.nq)
        qdd = rng.normal(scale=1.0, size=robot.nq)
        t = rng.uniform(robot.tension_min, robot.tension_max)   # any tensions: forces still balance
        rx = model.reactions(q, qd, qdd, t)
        pin.centerOfMass(m, data, q, qd, qdd, True)
        points = robot.cable_points(q)
        for jid, force in ((model.shoulder_id, rx.shoulder_force_n), (model.elbow_id, rx.elbow_force_n)):
            cable = np.zeros(3)
            for i, pts in enumerate(points):
                # forces of cable i on the bodies of this subtree (route points after the motor)
                frames = [robot.cable_geometry.cuff.frame] + [p.frame for p in robot.cable_geometry.cables[i].route]
                for k in range(1, len(pts)):
                    joint = m.frames[m.getFrameId(frames[k])].parentJoint
                    if jid not in set(m.supports[joint]):
                        continue
                    f = (pts[k - 1] - pts[k]) / np.linalg.norm(pts[k - 1] - pts[k])
                    if k + 1 < len(pts):
                        f = f + (pts[k + 1] - pts[k]) / np.linalg.norm(pts[k + 1] - pts[k])
                    cable += t[i] * f
            mass = data.mass[jid]
            pin.forwardKinematics(m, data, q)
            lhs = mass * (data.oMi[jid].rotation @ data.acom[jid])   # acom is in joint jid's frame
            rhs = -force + cable + mass * robot.gravity
            np.testing.assert_allclose(lhs, rhs, atol=1e-9)
            checked += 1
    assert checked == 80


def test_safety_is_the_min_max_of_the_indices_against_a_brute_force_grid(robot):
    model = ReactionModel(robot)
    alloc = TensionAllocator(robot, 'safety')
    q, qd, qdd = paper_motion(robot)
    for k in (0, 120, 199):
        tau = robot.inverse_dynamics(q[k], qd[k], qdd[k])
        res = alloc.allocate(q[k], tau, qd[k], qdd[k])
        rmap = model.reaction_map(q[k], qd[k], qdd[k])
        best = np.max(rmap.safety_indices(res.tensions_n))
        # oracle: every admissible T = T_bar + N m on a fine grid of m
        jac = robot.cable_jacobian(q[k])
        t_bar = np.linalg.lstsq(jac, tau, rcond=None)[0]
        null = np.linalg.svd(jac)[2][robot.nq:].T
        g = np.linspace(-150.0, 150.0, 301)
        mm = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        ts = t_bar + mm @ null.T
        ok = np.all((ts >= robot.tension_min) & (ts <= robot.tension_max), axis=1)
        assert ok.sum() > 0
        vec = rmap.offset[None] + np.einsum('kim,sm->ski', rmap.gain, ts[ok])
        grid_best = np.min(np.max(np.linalg.norm(vec, axis=2) / rmap.critical, axis=1))
        assert best <= grid_best + 1e-9, (k, best, grid_best)


def indices_along_paper_motion(robot):
    """Safety indices (samples, 4) of min_norm and of safety at every 5th sample of the motion."""
    model = ReactionModel(robot)
    mn, sf = TensionAllocator(robot, 'min_norm'), TensionAllocator(robot, 'safety')
    q, qd, qdd = paper_motion(robot)
    r_mn, r_sf = [], []
    for k in range(0, SAMPLES, 5):
        tau = robot.inverse_dynamics(q[k], qd[k], qdd[k])
        a, b = mn.allocate(q[k], tau, qd[k], qdd[k]), sf.allocate(q[k], tau, qd[k], qdd[k])
        assert a.feasible and b.feasible
        r_mn.append(model.reactions(q[k], qd[k], qdd[k], a.tensions_n).safety_indices)
        r_sf.append(model.reactions(q[k], qd[k], qdd[k], b.tensions_n).safety_indices)
    return np.array(r_mn), np.array(r_sf)


def test_safety_lowers_the_largest_index_along_the_paper_motion(placed_robot):
    r_mn, r_sf = indices_along_paper_motion(placed_robot)
    assert np.all(r_sf.max(axis=1) <= r_mn.max(axis=1) + 1e-9)       # Eq. 13 at every sample
    assert r_sf.max() <= 0.9 * r_mn.max()                             # largest index over the motion


def test_safety_lowers_the_max_shoulder_force_index_by_ten_percent(placed_robot):
    """Paper 002 Sec. V: Eq. 13 lowers the largest shoulder force of the motion by 10-50 %.

    Needs the elbow cables' forearm points off the flexion plane (cable4_geometry.yaml): in the
    plane, the elbow moment normal to the flexion axis does not depend on T and bounds the
    min-max from below, so Eq. 13 need not lower the shoulder force at all.
    """
    r_mn, r_sf = indices_along_paper_motion(placed_robot)
    assert r_sf[:, 0].max() <= 0.9 * r_mn[:, 0].max()


def test_bad_input_raises(robot):
    model = ReactionModel(robot)
    with pytest.raises(ControllerInputError, match='tensions'):
        model.reactions(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(5))
    with pytest.raises(ControllerInputError, match='not finite'):
        model.reaction_map(np.full(4, np.nan), np.zeros(4), np.zeros(4))
    with pytest.raises(ControllerInputError, match='unknown'):
        ReactionModel(robot, critical={'knee_force': 1.0})


def test_reaction_map_matches_the_per_point_reactions(robot):
    """The plain-float affine map (offset + gain T) gives the same four vectors as
    `reactions`, the per-point loop of the force model, at 500 random states and tensions."""
    model = ReactionModel(robot)
    rng = np.random.default_rng(12)
    for _ in range(500):
        q = rng.uniform(robot.lower, robot.upper)
        qd, qdd = rng.normal(size=4), rng.normal(scale=3.0, size=4)
        t = rng.uniform(robot.tension_min, robot.tension_max)
        rmap = model.reaction_map(q, qd, qdd)
        ref = model.reactions(q, qd, qdd, t)
        expected = np.array([ref.shoulder_force_n, ref.shoulder_moment_nm, ref.elbow_force_n,
                             ref.elbow_moment_nm])
        np.testing.assert_allclose(rmap.vectors(t), expected, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(rmap.safety_indices(t), ref.safety_indices, rtol=1e-10)
        assert rmap.offset.shape == (4, 3) and rmap.gain.shape == (4, 3, len(robot.cable_names))


def test_coincident_cable_points_raise(robot):
    """A cable whose route point coincides with the previous one has no direction."""
    model = ReactionModel(robot)
    cur, prev, _, _ = model._edges[0]
    model._pt_local[cur] = list(model._pt_local[prev])
    model._pt_joint[cur] = model._pt_joint[prev]
    with pytest.raises(ControllerInputError, match='coincide'):
        model.reaction_map(np.zeros(4), np.zeros(4), np.zeros(4))
