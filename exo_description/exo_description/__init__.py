"""exo_description: the three exoskeletons (URDF), a pinocchio-backed model API, cable geometry.

    from exo_description import load_robot, robot_names
    robot = load_robot('rehab4')
    robot.end_point(q), robot.gravity_torque(q), robot.inverse_kinematics(p), ...
"""
from .cable_geometry import (Cable, CableGeometry, CablePoint, ShoulderCuff, load_cable_geometry,
                             parse_cable_geometry)
from .errors import GeometryError, ModelError, UnreachableError
from .model import Robot, load_robot, package_path, robot_names

__all__ = ['load_robot', 'robot_names', 'Robot', 'ModelError', 'UnreachableError',
           'GeometryError', 'CableGeometry', 'Cable', 'CablePoint', 'ShoulderCuff',
           'load_cable_geometry', 'parse_cable_geometry', 'package_path']
