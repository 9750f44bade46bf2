"""The URDF files themselves: every movable joint carries its limits, every body a valid inertia."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from exo_description import load_robot, package_path

ROBOTS = ('cable4', 'industrial6', 'rehab4')


@pytest.mark.parametrize('name', ROBOTS)
def test_every_movable_joint_has_position_velocity_and_effort_limits(name):
    root = ET.parse(package_path('urdf', f'{name}.urdf')).getroot()
    movable = [j for j in root.iter('joint') if j.get('type') != 'fixed']
    assert len(movable) == load_robot(name).nq
    for joint in movable:
        assert joint.get('type') == 'revolute', joint.get('name')
        limit = joint.find('limit')
        assert limit is not None, joint.get('name')
        lower, upper = float(limit.get('lower')), float(limit.get('upper'))
        assert lower < upper
        assert float(limit.get('velocity')) > 0 and float(limit.get('effort')) > 0


@pytest.mark.parametrize('name', ROBOTS)
def test_every_inertia_is_positive_definite_and_masses_positive(name):
    root = ET.parse(package_path('urdf', f'{name}.urdf')).getroot()
    inertials = list(root.iter('inertial'))
    assert inertials
    for inertial in inertials:
        assert float(inertial.find('mass').get('value')) > 0
        i = {k: float(v) for k, v in inertial.find('inertia').attrib.items()}
        tensor = np.array([[i['ixx'], i['ixy'], i['ixz']], [i['ixy'], i['iyy'], i['iyz']],
                           [i['ixz'], i['iyz'], i['izz']]])
        eig = np.linalg.eigvalsh(tensor)
        assert eig.min() > 0
        # triangle inequality of principal moments: a physical rigid body
        assert eig[2] <= eig[0] + eig[1] + 1e-12


def test_industrial6_urdf_says_which_theta3_offset_it_follows():
    text = package_path('urdf', 'industrial6.urdf').read_text()
    assert 'theta3 - pi/2' in text and 'Table 1' in text


def test_total_masses_are_the_documented_ones():
    masses = {name: sum(i.mass for i in load_robot(name).model.inertias) for name in ROBOTS}
    assert masses["rehab4"] == pytest.approx(4.0 + 3.0 + 2 * 0.5)
    assert masses['industrial6'] == pytest.approx(3.0 + 2.0 + 1.0 + 0.2)
    assert masses['cable4'] == pytest.approx(2.3 + 1.8 + 0.02)
