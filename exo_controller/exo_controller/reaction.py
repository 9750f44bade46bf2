"""Shoulder and elbow reaction forces and moments of a cable-driven arm (paper 002, Eq. 12).

Frames: W = the robot's base frame (the shoulder cuff, inertial); O_s = origin of the joint
that carries the upper arm (the shoulder centre), O_e = origin of the elbow joint. Every vector
below is expressed in W; moments are taken about the joint origin they belong to.

Newton-Euler (Eq. 12) for the upper arm (body 3) and forearm (body 4) with the cable forces as
external forces is what pinocchio's RNEA computes: after `rnea(q, qd, qdd)` without external
forces, `data.f[j]` is the wrench that joint j must pass from its parent to the subtree it
carries for the motion (inertia and gravity). The cables act on that subtree with forces F_p at
points p, so the wrench the joint really transmits is

    w_j(T) = w_j,dyn - sum_{p in subtree(j)} [F_p ; (p - O_j) x F_p],                      [N, N m]

affine in the tensions T since F_p is T_i times unit vectors along the cable segments (each
eyelet of a cable's route is pulled toward both neighbouring points, the anchor toward the
previous one; points on the base carry no arm load). With paper 002's signs (Figs. 6-7: the
forearm receives -f_e, the upper arm -f_s), f_s, tau_s = -w_shoulder and f_e, tau_e = -w_elbow:
the load the arm puts on the human shoulder and elbow.

The joint moments along the rotation axes, a_j . w_j,moment, must vanish when the tensions make
the torque of the motion, J(q)^T T = D qdd + C qd + g (paper 002 Fig. 10 checks this);
`JointReactions.axis_moments_nm` reports them for every joint. The safety indices are
R = |vector| / critical (shoulder force 100 N, shoulder moment 4 N m, elbow force 20 N, elbow
moment 1 N m; paper 002 Sec. V, after Ikuta et al. [14]).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np
import pinocchio as pin

from .errors import ControllerInputError
from .safety import check_vector

__all__ = ['CRITICAL_VALUES', 'REACTION_NAMES', 'JointReactions', 'ReactionMap',
           'ReactionModel']

REACTION_NAMES = ('shoulder_force', 'shoulder_moment', 'elbow_force', 'elbow_moment')
# paper 002, Sec. V: f_s,crit = 100 N, tau_s,crit = 4 N m, f_e,crit = 20 N, tau_e,crit = 1 N m
CRITICAL_VALUES: Mapping[str, float] = {'shoulder_force': 100.0, 'shoulder_moment': 4.0,
                                        'elbow_force': 20.0, 'elbow_moment': 1.0}


@dataclass(frozen=True)
class JointReactions:
    """Reactions at one instant, in the base frame W (paper 002 signs: load on the human joint).

    shoulder_force_n, shoulder_moment_nm (about O_s), elbow_force_n, elbow_moment_nm (about
    O_e): (3,) each; axis_moments_nm (n,): component along joint j's axis of the moment joint j
    transmits; safety_indices (4,) in REACTION_NAMES order.
    """

    shoulder_force_n: np.ndarray
    shoulder_moment_nm: np.ndarray
    elbow_force_n: np.ndarray
    elbow_moment_nm: np.ndarray
    axis_moments_nm: np.ndarray
    safety_indices: np.ndarray

    @property
    def max_safety_index(self) -> float:
        return float(np.max(self.safety_indices))


@dataclass(frozen=True)
class ReactionMap:
    """The four reaction vectors as affine functions of the tensions at one state.

    w_k(T) = offset[k] + gain[k] @ T, k in REACTION_NAMES order; offset (4, 3), gain (4, 3, m),
    critical (4,). This is what `TensionSolver` needs for the `safety` method (Eq. 13).
    """

    offset: np.ndarray
    gain: np.ndarray
    critical: np.ndarray

    def vectors(self, tensions) -> np.ndarray:
        """(4, 3) f_s [N], tau_s [N m], f_e [N], tau_e [N m] for tensions (m,) [N]."""
        return self.offset + self.gain @ np.asarray(tensions, dtype=float)

    def safety_indices(self, tensions) -> np.ndarray:
        """(4,) |w_k| / critical_k."""
        return np.linalg.norm(self.vectors(tensions), axis=1) / self.critical


class ReactionModel:
    """Eq. 12 for a cable-driven robot (exo_description `Robot` with `cable_geometry`).

    Built once per robot: it keeps its own pinocchio Data and the cable points in their joint
    frames. `shoulder_joint` / `elbow_joint` default to the parent of the last joint and the
    last joint (shoulder_rotation and elbow_flexion on cable4).
    """

    def __init__(self, robot, critical: Optional[Mapping[str, float]] = None,
                 shoulder_joint: Optional[str] = None, elbow_joint: Optional[str] = None) -> None:
        geometry = getattr(robot, 'cable_geometry', None)
        if geometry is None:
            name = getattr(robot, 'name', robot)
            raise ControllerInputError(f'robot {name!r} has no cable geometry')
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        crit = dict(CRITICAL_VALUES)
        if critical:
            unknown = set(critical) - set(crit)
            if unknown:
                raise ControllerInputError(f'critical: unknown names {sorted(unknown)}; '
                                           f'expected {list(REACTION_NAMES)}')
            crit.update(critical)
        self.critical = np.array([float(crit[k]) for k in REACTION_NAMES])
        if not np.all(np.isfinite(self.critical)) or np.any(self.critical <= 0.0):
            raise ControllerInputError(f'critical values {self.critical} must be finite and > 0')
        self.elbow_id = self._joint_id(elbow_joint, self.model.njoints - 1, 'elbow_joint')
        self.shoulder_id = self._joint_id(shoulder_joint, int(self.model.parents[self.elbow_id]),
                                          'shoulder_joint')
        self.n_cables = len(geometry.cables)
        # cable paths: per cable a list of (joint id, position in that joint's frame)
        self._paths = []
        cuff_frame = self._frame(geometry.cuff.frame)
        for i, cable in enumerate(geometry.cables):
            motor = geometry.motor_position(cable.motor)
            path = [self._in_joint(cuff_frame, motor)]
            for k, point in enumerate(cable.route):
                path.append(self._in_joint(self._frame(point.frame, f'cables[{i}].route[{k}]'),
                                           np.asarray(point.position_m)))
            self._paths.append(path)
        self._supports = [set(int(j) for j in self.model.supports[k])
                          for k in range(self.model.njoints)]
        # velocity index of each (1-dof) joint; its axis comes from the world joint Jacobian
        self._v_index = [int(self.model.joints[j].idx_v) for j in range(1, self.model.njoints)]
        self._flatten_paths()

    def _flatten_paths(self) -> None:
        """The force model of `_unit_forces` as plain-float tables for `reaction_map_checked`:
        the points (joint, local position), the force edges (point, previous, next or None,
        cable) and, per reaction joint, the edges its subtree carries."""
        self._pt_joint, self._pt_local, edges = [], [], []
        for i, path in enumerate(self._paths):
            first = len(self._pt_joint)
            for j, p in path:
                self._pt_joint.append(int(j))
                self._pt_local.append([float(x) for x in p])
            for k in range(1, len(path)):
                if path[k][0] == 0:
                    continue
                edges.append((first + k, first + k - 1,
                              first + k + 1 if k + 1 < len(path) else None, i))
        self._edges = edges
        self._moving = sorted(set(j for j in self._pt_joint if j != 0)
                              | {self.shoulder_id, self.elbow_id})
        self._carried = {jid: [e for e, (cur, _, _, _) in enumerate(edges)
                               if jid in self._supports[self._pt_joint[cur]]]
                         for jid in (self.shoulder_id, self.elbow_id)}

    # -- construction helpers --------------------------------------------------------------
    def _joint_id(self, name, default: int, field: str) -> int:
        if name is None:
            return default
        if not self.model.existJointName(name):
            raise ControllerInputError(f'{field}={name!r} is not a joint of {self.robot.name}')
        return int(self.model.getJointId(name))

    def _frame(self, name: str, field: str = 'shoulder_cuff.frame'):
        if not self.model.existFrame(name):
            raise ControllerInputError(f'{field}: frame {name!r} is not in the model')
        return self.model.frames[self.model.getFrameId(name)]

    @staticmethod
    def _in_joint(frame, position) -> tuple:
        return int(frame.parentJoint), np.asarray(frame.placement.act(np.asarray(position, float)))

    # -- kinematics of the cable forces ----------------------------------------------------
    def _update(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.computeJointJacobians(self.model, self.data, q)

    def _unit_forces(self):
        """Per cable: list of (joint id, world point (3,), world force (3,)) for T_i = 1 N."""
        out = []
        for path in self._paths:
            pts = [self.data.oMi[j].act(p) for j, p in path]
            forces = []
            for k in range(1, len(pts)):
                joint = path[k][0]
                if joint == 0:
                    continue
                f = _unit(pts[k - 1] - pts[k])
                if k + 1 < len(pts):
                    f = f + _unit(pts[k + 1] - pts[k])
                forces.append((joint, pts[k], f))
            out.append(forces)
        return out

    def _axes(self) -> np.ndarray:
        """(n, 3) rotation axis of each joint in W (angular rows of the world Jacobian)."""
        return np.array([self.data.J[3:, iv] for iv in self._v_index])

    def cable_jacobian(self, q) -> np.ndarray:
        """(n, m) joint torque per newton of cable tension from the force model above.

        An independent check of `robot.cable_jacobian` (= -(d lengths / d q)^T).
        """
        q = check_vector(q, self.model.nq, 'q')
        self._update(q)
        axes = self._axes()
        jac = np.zeros((self.model.nv, self.n_cables))
        for i, forces in enumerate(self._unit_forces()):
            for joint, p, f in forces:
                for j in self._supports[joint]:
                    if j == 0:
                        continue
                    origin = self.data.oMi[j].translation
                    jac[self._v_index[j - 1], i] += axes[j - 1] @ np.cross(p - origin, f)
        return jac

    # -- Eq. 12 ----------------------------------------------------------------------------
    def _transmitted(self, q, qd, qdd):
        """Dynamic part w_j,dyn (world, about O_j) of the shoulder and elbow joints, and of all."""
        pin.rnea(self.model, self.data, q, qd, qdd)
        out = np.empty((self.model.njoints, 6))
        for j in range(1, self.model.njoints):
            rot = self.data.oMi[j].rotation
            f = self.data.f[j]
            out[j, :3] = rot @ f.linear
            out[j, 3:] = rot @ f.angular
        return out

    def reaction_map(self, q, qd, qdd) -> ReactionMap:
        """Eq. 12 as affine functions of T at the state (q, qd, qdd)."""
        q = check_vector(q, self.model.nq, 'q')
        qd = check_vector(qd, self.model.nq, 'qd')
        qdd = check_vector(qdd, self.model.nq, 'qdd')
        return self.reaction_map_checked(q, qd, qdd)

    def reaction_map_checked(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> ReactionMap:
        """`reaction_map` for (n,) float arrays already checked finite (`TensionAllocator`
        checks them once per call). In plain floats: the map has about 100 entries, made of
        14 points and 8 forces, where each numpy call on such tiny arrays costs more than its
        arithmetic."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        pin.rnea(model, data, q, qd, qdd)
        frames = {j: data.oMi[j].homogeneous.tolist() for j in self._moving}
        points = []
        for j, (x, y, z) in zip(self._pt_joint, self._pt_local):
            if j == 0:                         # the base (universe) frame is the world frame
                points.append((x, y, z))
                continue
            r0, r1, r2, _ = frames[j]
            points.append((r0[0] * x + r0[1] * y + r0[2] * z + r0[3],
                           r1[0] * x + r1[1] * y + r1[2] * z + r1[3],
                           r2[0] * x + r2[1] * y + r2[2] * z + r2[3]))
        forces = []
        for cur, prev, nxt, _ in self._edges:
            px, py, pz = points[cur]
            ax, ay, az = points[prev]
            dx, dy, dz = ax - px, ay - py, az - pz
            norm = (dx * dx + dy * dy + dz * dz) ** 0.5
            if norm < 1e-12:
                raise ControllerInputError('two consecutive cable points coincide; '
                                           'direction undefined')
            fx, fy, fz = dx / norm, dy / norm, dz / norm
            if nxt is not None:
                bx, by, bz = points[nxt]
                dx, dy, dz = bx - px, by - py, bz - pz
                norm = (dx * dx + dy * dy + dz * dz) ** 0.5
                if norm >= 1e-12:
                    fx, fy, fz = fx + dx / norm, fy + dy / norm, fz + dz / norm
            forces.append((fx, fy, fz))
        offset, gain = [], []
        m = self.n_cables
        for jid in (self.shoulder_id, self.elbow_id):
            r0, r1, r2, _ = frames[jid]
            ox, oy, oz = r0[3], r1[3], r2[3]
            w = data.f[jid].vector.tolist()     # linear, then angular, in the joint frame
            for lin in (w[:3], w[3:]):
                offset.append([-(r0[0] * lin[0] + r0[1] * lin[1] + r0[2] * lin[2]),
                               -(r1[0] * lin[0] + r1[1] * lin[1] + r1[2] * lin[2]),
                               -(r2[0] * lin[0] + r2[1] * lin[1] + r2[2] * lin[2])])
            fx_row, fy_row, fz_row = [0.0] * m, [0.0] * m, [0.0] * m
            mx_row, my_row, mz_row = [0.0] * m, [0.0] * m, [0.0] * m
            for e in self._carried[jid]:
                cur, _, _, cable = self._edges[e]
                fx, fy, fz = forces[e]
                px, py, pz = points[cur]
                px, py, pz = px - ox, py - oy, pz - oz
                fx_row[cable] += fx
                fy_row[cable] += fy
                fz_row[cable] += fz
                mx_row[cable] += py * fz - pz * fy
                my_row[cable] += pz * fx - px * fz
                mz_row[cable] += px * fy - py * fx
            gain.append([fx_row, fy_row, fz_row])
            gain.append([mx_row, my_row, mz_row])
        return ReactionMap(offset=np.array(offset), gain=np.array(gain),
                           critical=self.critical.copy())

    def reactions(self, q, qd, qdd, tensions) -> JointReactions:
        """Shoulder and elbow reactions, axis moments and safety indices for tensions T [N]."""
        q = check_vector(q, self.model.nq, 'q')
        qd = check_vector(qd, self.model.nq, 'qd')
        qdd = check_vector(qdd, self.model.nq, 'qdd')
        t = np.asarray(tensions, dtype=float)
        if t.shape != (self.n_cables,) or not np.all(np.isfinite(t)):
            raise ControllerInputError(f'tensions.shape={t.shape} must be ({self.n_cables},) '
                                       'and finite')
        self._update(q)
        dyn = self._transmitted(q, qd, qdd)
        axes = self._axes()
        wrench = dyn.copy()                      # w_j(T), world, about O_j, for every joint
        for i, forces in enumerate(self._unit_forces()):
            for joint, p, f in forces:
                force = t[i] * f
                for j in self._supports[joint]:
                    if j == 0:
                        continue
                    wrench[j, :3] -= force
                    wrench[j, 3:] -= np.cross(p - self.data.oMi[j].translation, force)
        axis = np.einsum('jk,jk->j', axes, wrench[1:, 3:])
        axis_moments = np.zeros(self.model.nv)
        axis_moments[self._v_index] = axis
        vec = np.array([-wrench[self.shoulder_id, :3], -wrench[self.shoulder_id, 3:],
                        -wrench[self.elbow_id, :3], -wrench[self.elbow_id, 3:]])
        return JointReactions(shoulder_force_n=vec[0], shoulder_moment_nm=vec[1],
                              elbow_force_n=vec[2], elbow_moment_nm=vec[3],
                              axis_moments_nm=axis_moments,
                              safety_indices=np.linalg.norm(vec, axis=1) / self.critical)


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ControllerInputError('two consecutive cable points coincide; direction undefined')
    return v / n
