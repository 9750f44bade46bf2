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
        """The force model of `_unit_forces` as index arrays, for the vectorised reaction map."""
        joints, local, cur, prev, nxt, cable = [], [], [], [], [], []
        for i, path in enumerate(self._paths):
            first = len(joints)
            for j, p in path:
                joints.append(j)
                local.append(p)
            for k in range(1, len(path)):
                if path[k][0] == 0:
                    continue
                cur.append(first + k)
                prev.append(first + k - 1)
                nxt.append(first + k + 1 if k + 1 < len(path) else first + k)
                cable.append(i)
        self._pt_joint = np.array(joints, dtype=np.intp)
        self._pt_local = np.array(local, dtype=float).reshape(-1, 3)
        groups = [(int(j), np.flatnonzero(self._pt_joint == j))
                  for j in np.unique(self._pt_joint)]
        # per joint: its points as a slice when they are consecutive, and their local positions
        self._pt_blocks = [(j, slice(int(idx[0]), int(idx[-1]) + 1)
                            if idx[-1] - idx[0] + 1 == idx.size else idx, self._pt_local[idx])
                           for j, idx in groups]
        self._f_cur = np.array(cur, dtype=np.intp)
        self._f_prev = np.array(prev, dtype=np.intp)
        self._f_next = np.array(nxt, dtype=np.intp)
        self._f_has_next = (self._f_next != self._f_cur).astype(float)[:, None]
        self._f_ends = np.concatenate([self._f_prev, self._f_next])
        self._f_starts = np.concatenate([self._f_cur, self._f_cur])
        # (E, m), transposed: sum of the entries of one cable, restricted to the subtree of each
        # joint
        onehot = np.zeros((self.n_cables, len(cur)))
        onehot[cable, np.arange(len(cur))] = 1.0
        self._f_sum_t = {}
        for jid in (self.shoulder_id, self.elbow_id):
            carried = np.array([jid in self._supports[self._pt_joint[c]] for c in cur], float)
            self._f_sum_t[jid] = np.ascontiguousarray((onehot * carried).T)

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
        checks them once per call)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.rnea(self.model, self.data, q, qd, qdd)
        points = np.empty_like(self._pt_local)
        for j, rows, local in self._pt_blocks:
            placement = self.data.oMi[j]
            points[rows] = local @ placement.rotation.T + placement.translation
        p = points[self._f_cur]
        # unit vectors toward the previous point, then toward the next one, in one pass
        toward = points[self._f_ends] - points[self._f_starts]
        norm = np.sqrt(np.einsum('ij,ij->i', toward, toward))
        short = norm < 1e-12
        edges = p.shape[0]
        if short[:edges].any():
            raise ControllerInputError('two consecutive cable points coincide; direction undefined')
        unit = toward / np.where(short, np.inf, norm)[:, None]
        force = unit[:edges] + self._f_has_next * unit[edges:]
        offset = np.empty((4, 3))
        gain = np.empty((4, 3, self.n_cables))
        for row, jid in ((0, self.shoulder_id), (2, self.elbow_id)):
            placement, f = self.data.oMi[jid], self.data.f[jid]
            rotation = placement.rotation
            offset[row] = -(rotation @ f.linear)
            offset[row + 1] = -(rotation @ f.angular)
            select_t = self._f_sum_t[jid]
            gain[row] = force.T @ select_t
            gain[row + 1] = _cross_rows(p - placement.translation, force).T @ select_t
        return ReactionMap(offset=offset, gain=gain, critical=self.critical.copy())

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


def _cross_rows(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise u x v for (E, 3) arrays (np.cross costs more than the product for small E)."""
    out = np.empty(u.shape)
    u0, u1, u2 = u.T
    v0, v1, v2 = v.T
    out[:, 0] = u1 * v2 - u2 * v1
    out[:, 1] = u2 * v0 - u0 * v2
    out[:, 2] = u0 * v1 - u1 * v0
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ControllerInputError('two consecutive cable points coincide; direction undefined')
    return v / n
