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


# column order of [p, p rotated once, p rotated twice]: a x b = a[1,2,0] b[2,0,1] - a[2,0,1] b[1,2,0]
_ROTATIONS = np.array([0, 1, 2, 1, 2, 0, 2, 0, 1])


class _OldCableKinematics:
    """The vectorised numpy CableKinematics this module had before the float one, kept verbatim
    (less its docstring and type hints) as an oracle."""

    def __init__(self, model, geometry):
        self.model = model
        self._data = model.createData()
        points, segments = [], []          # (joint id, position in the joint frame), (a, b, cable)
        for j, cable in enumerate(geometry.cables):
            points.append(self._in_joint_frame(geometry.cuff.frame,
                                               geometry.motor_position(cable.motor)))
            for point in cable.route:
                points.append(self._in_joint_frame(point.frame, point.position_m))
                segments.append((len(points) - 2, len(points) - 1, j))
        joints = sorted({joint for joint, _ in points if joint != 0})
        block = {0: 0, **{joint: g for g, joint in enumerate(joints, 1)}}
        self._blocks = [(joint, slice(4 * g, 4 * g + 4)) for g, joint in enumerate(joints, 1)]
        # stacked [R^T; t^T] (4, 3) per moving joint after the universe's identity block
        self._placements = np.zeros((4 * (len(joints) + 1), 3))
        self._placements[:3] = np.eye(3)

        def homogeneous_row(k: int) -> np.ndarray:
            joint, position = points[k]
            row = np.zeros(self._placements.shape[0])
            row[4 * block[joint]:4 * block[joint] + 3] = position
            row[4 * block[joint] + 3] = 1.0
            return row

        def moved_by(k: int) -> np.ndarray:
            mask = np.zeros(model.nv)
            for joint in model.supports[points[k][0]]:
                if joint > 0:
                    mask[model.idx_vs[joint]] = 1.0
            return mask

        n_seg = len(segments)
        self._n_seg = n_seg
        self._ends = np.array([homogeneous_row(a) for a, _, _ in segments]
                              + [homogeneous_row(b) for _, b, _ in segments])
        self._moved = np.array([moved_by(b) - moved_by(a) for a, b, _ in segments])
        self._seg_sum = np.zeros((len(geometry.cables), n_seg))
        self._seg_sum[[c for _, _, c in segments], np.arange(n_seg)] = 1.0
        self._neg_seg_sum = -self._seg_sum

    def _in_joint_frame(self, frame: str, position_m) -> tuple:
        if not self.model.existFrame(frame):
            raise AssertionError(f'frame {frame!r} is not in the model {self.model.name!r}')
        placement = self.model.frames[self.model.getFrameId(frame)]
        return (int(placement.parentJoint),
                placement.placement.act(np.asarray(position_m, dtype=float)))

    def lengths_and_jacobian(self, q):
        """(lengths (m,) [m], jacobian (n, m)) at joint positions q (n,) [rad], not validated.

        joint torque = jacobian @ tensions; jacobian = -(d lengths / dq)^T.
        """
        data = self._data
        pin.computeJointJacobians(self.model, data, q)
        stacked = self._placements
        for joint, rows in self._blocks:
            stacked[rows] = data.oMi[joint].homogeneous[:3].T
        ends = self._ends @ stacked[:, _ROTATIONS]
        pa, pb = ends[:self._n_seg], ends[self._n_seg:]
        seg = pb[:, :3] - pa[:, :3]
        wrench = np.concatenate((seg, pa[:, 3:6] * pb[:, 6:9] - pa[:, 6:9] * pb[:, 3:6]), axis=1)
        length = np.sqrt(np.einsum('si,si->s', seg, seg))
        inverse = np.divide(1.0, length, out=np.zeros(self._n_seg), where=length > 1e-12)
        jacobian = ((self._neg_seg_sum * inverse) @ (self._moved * (wrench @ data.J))).T
        return self._seg_sum @ length, jacobian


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


def _coincide(raw):
    """Cable 5 gains a zero-length segment at its anchor."""
    raw['cables'][4]['route'].append(dict(raw['cables'][4]['route'][1]))


@pytest.mark.parametrize('edit', [None, _offset_frames, _coincide])
@pytest.mark.parametrize('angles', [None, (0.1, 0.9, 1.7, 2.5, 0.5, 2.9)])
def test_matches_the_former_numpy_implementation(edit, angles):
    """Thousands of postures, inside and 20 % beyond the limits: lengths and Jacobian within
    1e-14 of the former vectorised form (measured: a few 1e-16), Jacobian-only path identical."""
    base = load_robot('cable4')
    geometry = _geometry(edit)
    if angles is not None:
        geometry = geometry.with_motor_angles(angles)
    kin = CableKinematics(base.model, geometry)
    oracle = _OldCableKinematics(base.model, geometry)
    rng = np.random.default_rng(33)
    span = base.upper - base.lower
    qs = rng.uniform(base.lower - 0.2 * span, base.upper + 0.2 * span, size=(2000, 4))
    qs[:4] = [base.lower, base.upper, np.zeros(4), 0.5 * (base.lower + base.upper)]
    for q in qs:
        lengths, jac = kin.lengths_and_jacobian(q)
        ref_lengths, ref_jac = oracle.lengths_and_jacobian(q)
        assert lengths.shape == ref_lengths.shape and jac.shape == ref_jac.shape
        np.testing.assert_allclose(lengths, ref_lengths, atol=1e-14, rtol=0)
        np.testing.assert_allclose(jac, ref_jac, atol=1e-14, rtol=0)
        np.testing.assert_array_equal(kin.jacobian(q), jac)
        assert np.all(np.isfinite(jac)) and np.all(np.isfinite(lengths))


def test_robot_results_are_fresh_arrays():
    robot = load_robot('cable4')
    q = 0.5 * (robot.lower + robot.upper)
    jac = robot.cable_jacobian(q)
    lengths, jac2 = robot.cable_lengths_and_jacobian(q)
    expected = jac.copy()
    jac[:] = 99.0
    lengths[:] = 99.0
    np.testing.assert_array_equal(robot.cable_jacobian(q), expected)
    np.testing.assert_array_equal(jac2, expected)
    assert not np.any(robot.cable_lengths(q) == 99.0)
