"""Cable lengths and the cable Jacobian of cable4, and validation of geometry files."""
import copy
import math

import numpy as np
import pinocchio as pin
import pytest
import yaml
from scipy.optimize import linprog

from exo_description import (GeometryError, ModelError, load_cable_geometry, load_robot,
                             package_path, parse_cable_geometry)

GEOMETRY = package_path('config', 'cable4_geometry.yaml')


def raw_geometry():
    return yaml.safe_load(GEOMETRY.read_text())


def reference_lengths(robot, q):
    """Lengths from an independent forward kinematics and the YAML numbers themselves."""
    raw = raw_geometry()
    cuff = raw['shoulder_cuff']
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)

    def world(frame, p):
        return data.oMf[robot.model.getFrameId(frame)].act(np.asarray(p, dtype=float))

    out = []
    for cable in raw['cables']:
        angle = robot.cable_geometry.motor_angles_rad[cable['motor']]
        motor = (np.asarray(cuff['center_m']) + cuff['radius_m']
                 * (math.cos(angle) * np.asarray(cuff['axis_a'])
                    + math.sin(angle) * np.asarray(cuff['axis_b'])))
        points = [world(cuff['frame'], motor)] + [world(p['frame'], p['position_m'])
                                                  for p in cable['route']]
        out.append(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:])))
    return np.array(out)


def test_cable4_has_six_cables_four_to_the_upper_arm_and_two_routed_to_the_forearm():
    robot = load_robot('cable4')
    assert robot.is_cable_driven and len(robot.cable_names) == 6
    frames = [[p.frame for p in c.route] for c in robot.cable_geometry.cables]
    assert sum(f == ['upper_arm'] for f in frames) == 4
    assert sum(f == ['upper_arm', 'forearm'] for f in frames) == 2
    assert np.all(robot.tension_max > robot.tension_min) and np.all(robot.tension_min >= 0)


def test_cable_lengths_are_sums_of_segments_motor_eyelet_anchor():
    robot = load_robot('cable4')
    rng = np.random.default_rng(20)
    for q in rng.uniform(robot.lower, robot.upper, size=(20, 4)):
        np.testing.assert_allclose(robot.cable_lengths(q), reference_lengths(robot, q),
                                   atol=1e-12)


@pytest.mark.parametrize('angles', [None, (0.1, 0.9, 1.7, 2.5, 0.5, 2.9)])
def test_cable_jacobian_is_minus_the_transposed_length_gradient(angles):
    robot = load_robot('cable4')
    if angles is not None:
        robot = robot.with_motor_angles(angles)
    rng = np.random.default_rng(21)
    h = 1e-6
    for q in rng.uniform(robot.lower, robot.upper, size=(20, 4)):
        dl = np.column_stack([(robot.cable_lengths(q + h * e) - robot.cable_lengths(q - h * e))
                              / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(robot.cable_jacobian(q), -dl.T, atol=1e-8, rtol=0)


def test_moving_one_motor_changes_only_its_cable():
    robot = load_robot('cable4')
    angles = np.array(robot.cable_geometry.motor_angles_rad)
    angles[2] += 0.3
    moved = robot.with_motor_angles(angles)
    q = 0.5 * (robot.lower + robot.upper)
    changed = ~np.isclose(moved.cable_lengths(q), robot.cable_lengths(q), atol=1e-12)
    assert changed.tolist() == [c.motor == 2 for c in robot.cable_geometry.cables]
    assert moved.model is robot.model and moved.joint_names == robot.joint_names
    with pytest.raises(GeometryError, match='motor_angles_rad'):
        robot.with_motor_angles([0.0, 1.0])


@pytest.mark.parametrize('p', [(-0.4731, -0.1698, 0.2536), (-0.4321, -0.2044, 0.3156)])
def test_default_geometry_holds_the_arm_at_the_paper_002_wrist_points(p):
    robot = load_robot('cable4')
    q = robot.inverse_kinematics(p)
    res = linprog(np.ones(6), A_eq=robot.cable_jacobian(q), b_eq=robot.gravity_torque(q),
                  bounds=list(zip(robot.tension_min, robot.tension_max)), method='highs')
    assert res.status == 0, res.message
    np.testing.assert_allclose(robot.cable_jacobian(q) @ res.x, robot.gravity_torque(q),
                               atol=1e-6)


def test_a_user_geometry_file_is_loaded_with_the_urdf(tmp_path):
    raw = raw_geometry()
    raw['shoulder_cuff']['radius_m'] = 0.2
    raw['cables'][0]['tension_max_n'] = 77.0
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump(raw))
    builtin = load_robot('cable4')
    mine = load_robot(builtin.urdf_path, cable_geometry=path, gravity=builtin.gravity)
    assert mine is not builtin
    assert mine.tension_max[0] == 77.0
    assert mine.cable_geometry.cuff.radius_m == 0.2
    q = 0.5 * (builtin.lower + builtin.upper)
    assert not np.allclose(mine.cable_lengths(q), builtin.cable_lengths(q))


def _mutate(path, value):
    raw = raw_geometry()
    node = raw
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return raw


@pytest.mark.parametrize('path, value, match', [
    (('cables',), KeyError, "missing key 'cables'"),
    (('shoulder_cuff', 'radius_m'), 'wide', r'shoulder_cuff.radius_m'),
    (('shoulder_cuff', 'center_m'), [0.0, 1.0], r'shoulder_cuff.center_m'),
    (('shoulder_cuff', 'axis_a'), [0.0, 0.0, 0.0], r'shoulder_cuff.axis_a'),
    (('motor_angles_rad',), [], 'motor_angles_rad'),
    (('cables', 1, 'motor'), 6, r'cables\[1\].motor'),
    (('cables', 2, 'tension_max_n'), 1.0, r'cables\[2\]: tension_max_n'),
    (('cables', 3, 'tension_min_n'), -1.0, r'cables\[3\].tension_min_n'),
    (('cables', 4, 'route'), [], r'cables\[4\].route'),
    (('cables', 5, 'route', 1, 'position_m'), [0.0, float('nan'), 0.0],
     r'cables\[5\].route\[1\].position_m'),
    (('cables', 5, 'name'), 'cable_1', 'duplicate'),
])
def test_malformed_geometry_raises_a_geometry_error_naming_the_field(path, value, match):
    with pytest.raises(GeometryError, match=match):
        parse_cable_geometry(_mutate(path, value))


def test_geometry_naming_an_unknown_frame_is_rejected_by_the_robot(tmp_path):
    raw = _mutate(('cables', 0, 'route', 0, 'frame'), 'tibia')
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ModelError, match="'tibia'"):
        load_robot(load_robot('cable4').urdf_path, cable_geometry=path)


def test_unreadable_or_invalid_yaml_is_a_geometry_error(tmp_path):
    with pytest.raises(GeometryError, match='cannot read'):
        load_cable_geometry(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('shoulder_cuff: [unclosed')
    with pytest.raises(GeometryError, match='invalid YAML'):
        load_cable_geometry(bad)


def test_geometry_is_frozen_data():
    geom = load_robot('cable4').cable_geometry
    with pytest.raises(AttributeError):
        geom.motor_angles_rad = (0.0,) * 6
    assert copy.deepcopy(geom) == geom
