"""CableKinematics (what Robot.cable_lengths / cable_jacobian use): the one-pass lengths and cable
Jacobian agree with a segment-by-segment computation from pinocchio's frame Jacobians and with
finite differences, also for points in frames offset from their joint and for segments on one
link."""
import numpy as np
import pinocchio as pin
import pytest
import yaml

from exo_description import GeometryError, load_robot, package_path, parse_cable_geometry
from exo_description.cable_geometry import CableKinematics

GEOMETRY = package_path('config', 'cable4_geometry.yaml')


def _geometry(edit=None):
    raw = yaml.safe_load(GEOMETRY.read_text())
    if edit is not None:
        edit(raw)
    return parse_cable_geometry(raw)


def _segment_by_segment(robot, geometry, q):
    """(lengths, jacobian) summed over the segments: d L / dq = sum u^T (J_b - J_a), J_k the
    linear Jacobian of point k in W, its frame's plus omega x (p_k - frame origin)."""
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    lengths, jac = np.zeros(len(geometry.cables)), np.zeros((model.nv, len(geometry.cables)))
    for j, cable in enumerate(geometry.cables):
        ends = [(geometry.cuff.frame, geometry.motor_position(cable.motor))]
        ends += [(point.frame, point.position_m) for point in cable.route]
        world = []
        for frame, local in ends:
            fid = model.getFrameId(frame)
            p = data.oMf[fid].act(np.asarray(local, dtype=float))
            j6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            world.append((p, j6[:3] + np.cross(j6[3:].T, p - data.oMf[fid].translation).T))
        for (pa, ja), (pb, jb) in zip(world, world[1:]):
            length = np.linalg.norm(pb - pa)
            lengths[j] += length
            if length > 1e-12:
                jac[:, j] -= (pb - pa) / length @ (jb - ja)
    return lengths, jac


def _offset_frames(raw):
    """Cable 5 via an eyelet in `elbow` (0.32 m from its joint) and an anchor in `end_point`;
    cable 6 gains a segment between two points of the forearm (constant length)."""
    raw['cables'][4]['route'] = [{'frame': 'elbow', 'position_m': [-0.09, 0.12, 0.02]},
                                 {'frame': 'end_point', 'position_m': [-0.05, 0.17, 0.02]}]
    raw['cables'][5]['route'].append({'frame': 'forearm', 'position_m': [0.05, -0.05, 0.02]})


@pytest.mark.parametrize('angles', [None, (0.1, 0.9, 1.7, 2.5, 0.5, 2.9)])
def test_matches_the_segment_by_segment_form_on_many_postures(angles):
    robot = load_robot('cable4')
    if angles is not None:
        robot = robot.with_motor_angles(angles)
    kin = CableKinematics(robot.model, robot.cable_geometry)
    rng = np.random.default_rng(31)
    span = robot.upper - robot.lower
    for q in rng.uniform(robot.lower - 0.2 * span, robot.upper + 0.2 * span, size=(500, 4)):
        lengths, jac = kin.lengths_and_jacobian(q)
        ref_lengths, ref_jac = _segment_by_segment(robot, robot.cable_geometry, q)
        np.testing.assert_allclose(lengths, ref_lengths, atol=1e-14, rtol=0)
        np.testing.assert_allclose(jac, ref_jac, atol=1e-13, rtol=0)
        np.testing.assert_array_equal(robot.cable_lengths(q), lengths)
        np.testing.assert_array_equal(robot.cable_jacobian(q), jac)


@pytest.mark.parametrize('edit', [None, _offset_frames])
def test_jacobian_is_minus_the_transposed_length_gradient(edit):
    base = load_robot('cable4')
    robot = load_robot(base.urdf_path, cable_geometry=_geometry(edit),
                       gravity=base.gravity, anterior=base.anterior)
    kin = CableKinematics(robot.model, robot.cable_geometry)
    rng = np.random.default_rng(32)
    h = 1e-6
    for q in rng.uniform(robot.lower, robot.upper, size=(200, 4)):
        dl = np.column_stack([(kin.lengths_and_jacobian(q + h * e)[0]
                               - kin.lengths_and_jacobian(q - h * e)[0]) / (2 * h)
                              for e in np.eye(4)])
        lengths, jac = kin.lengths_and_jacobian(q)
        np.testing.assert_allclose(jac, -dl.T, atol=1e-8, rtol=0)
        ref_lengths, ref_jac = _segment_by_segment(robot, robot.cable_geometry, q)
        np.testing.assert_allclose(lengths, ref_lengths, atol=1e-14, rtol=0)
        np.testing.assert_allclose(jac, ref_jac, atol=1e-13, rtol=0)


def test_a_zero_length_segment_pulls_on_nothing():
    def coincide(raw):
        anchor = raw['cables'][4]['route'][1]
        raw['cables'][4]['route'].append(dict(anchor))
    robot = load_robot('cable4')
    kin = CableKinematics(robot.model, _geometry(coincide))
    q = 0.5 * (robot.lower + robot.upper)
    lengths, jac = kin.lengths_and_jacobian(q)
    np.testing.assert_allclose(lengths, robot.cable_lengths(q), atol=1e-14)
    np.testing.assert_allclose(jac, robot.cable_jacobian(q), atol=1e-14)
    ref_lengths, ref_jac = _segment_by_segment(robot, _geometry(coincide), q)
    np.testing.assert_allclose(jac, ref_jac, atol=1e-13)
    assert np.all(np.isfinite(jac))


def test_an_unknown_frame_is_a_geometry_error():
    def unknown(raw):
        raw['cables'][0]['route'][0]['frame'] = 'no_such_link'
    with pytest.raises(GeometryError, match='no_such_link'):
        CableKinematics(load_robot('cable4').model, _geometry(unknown))
