"""Constraints on the target motion (paper §5.1–5.2, foot placement and ``keep`` of §6).

Each constraint is a small object with one job (after mink's tasks): given the solver's state at
a set of frames it returns its residual ``[f, rows]`` and its Jacobian ``[f, rows, K, 3]`` with
respect to small world-frame rotations ``omega_k`` of the K variable joints, each about its own
joint position. The solver only assembles and solves.

Derivatives: rotating joint k by ``omega`` moves a descendant point c by ``omega x (p_c - p_k)``;
it changes joint k's own local angle about axis ``a`` by ``(R_world_k a) . omega``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quat
from .features import joint_angle


@dataclass
class SolveState:
    """Forward-kinematics state at the frames being solved."""

    frames: np.ndarray  # [f] clip frame indices
    rot_local: np.ndarray  # [f, J, 4]
    rot_world: np.ndarray  # [f, J, 4]
    pos_world: np.ndarray  # [f, J, 3]
    var_joints: np.ndarray  # [K] joints the solver may rotate
    ancestors: np.ndarray  # [J, J] bool, ancestors[c, k]: k is a proper ancestor of c


def point_jacobian(state: SolveState, joint: int) -> np.ndarray:
    """[f, 3, K, 3] derivative of joint's world position w.r.t. omega of each variable joint."""
    k = state.var_joints
    r = state.pos_world[:, joint, None, :] - state.pos_world[:, k, :]  # [f, K, 3]
    r = r * state.ancestors[joint, k][None, :, None]
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    jac = np.zeros((len(r), 3, len(k), 3))
    jac[:, 0, :, 1], jac[:, 0, :, 2] = rz, -ry
    jac[:, 1, :, 0], jac[:, 1, :, 2] = -rz, rx
    jac[:, 2, :, 0], jac[:, 2, :, 1] = ry, -rx
    return jac


@dataclass(eq=False)
class Constraint:
    """Base: ``active [F]`` frames, tolerance on its error, rows per frame, a name for reports."""

    name: str
    active: np.ndarray  # [F] bool
    weight: float = 1.0
    rows: int = 3
    row_scale: float = 1.0  # residual rows are multiplied by this (positions -> ~radians)
    tol_mean: float = np.inf
    tol_max: float = np.inf
    error_scale: float = 1.0  # errors are reported relative to this (e.g. the RV length)
    movers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # joints it may rotate
    secondary: bool = False  # met only in the null space of the primary (positional) rows
    exact: bool = False  # also met frame by frame after the spline levels (planted feet)

    def column_mask(self, state: SolveState) -> np.ndarray:
        """[K] which of the solver's variable joints this constraint may use."""
        return np.isin(state.var_joints, self.movers)

    def residual(self, state: SolveState) -> np.ndarray:
        raise NotImplementedError

    def jacobian(self, state: SolveState) -> np.ndarray:
        raise NotImplementedError

    def error(self, state: SolveState) -> np.ndarray:
        """[f] the constraint's error in its own units (distance or radians)."""
        return np.linalg.norm(self.residual(state), axis=-1)


@dataclass(eq=False)
class RelativePosition(Constraint):
    """§5.1: the leading joint at ``target_world(t)`` relative to the base joint.

    ``length_weight < 1`` softens the part of the residual along the target direction: the RV's
    direction (the paper's rotation alpha(t)) is then held firmly and its length (the paper's
    stretch ratio) only loosely. A target chain often cannot stretch like the source: its base
    may be the locked root, or amplitude constraints fix how far it is folded. ``error`` then
    measures the direction error (the residual across the target direction) and
    ``length_error`` the rest.
    """

    lead: int = 0
    base: int = 0
    target_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # [F, 3]
    length_weight: float = 1.0

    def _split(self, state: SolveState) -> np.ndarray:
        """[f, 3, 3] residual weighting: across the target direction 1, along it sqrt(length_weight)."""
        d = self.target_world[state.frames]
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
        along = d[:, :, None] * d[:, None, :]
        return np.eye(3) - (1.0 - np.sqrt(self.length_weight)) * along

    def residual(self, state: SolveState) -> np.ndarray:
        rv = state.pos_world[:, self.lead] - state.pos_world[:, self.base]
        r = self.target_world[state.frames] - rv
        return r if self.length_weight == 1.0 else np.einsum("fij,fj->fi", self._split(state), r)

    def jacobian(self, state: SolveState) -> np.ndarray:
        jac = point_jacobian(state, self.lead) - point_jacobian(state, self.base)
        jac = jac * self.column_mask(state)[None, None, :, None]
        return jac if self.length_weight == 1.0 else np.einsum("fij,fjkl->fikl", self._split(state), jac)

    def error(self, state: SolveState) -> np.ndarray:
        rv = state.pos_world[:, self.lead] - state.pos_world[:, self.base]
        r = self.target_world[state.frames] - rv
        if self.length_weight < 1.0:
            d = self.target_world[state.frames]
            d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
            r = r - np.sum(r * d, axis=-1, keepdims=True) * d
        return np.linalg.norm(r, axis=-1)

    def length_error(self, state: SolveState) -> np.ndarray:
        """[f] difference between the reached and the requested RV length."""
        rv = state.pos_world[:, self.lead] - state.pos_world[:, self.base]
        return np.abs(np.linalg.norm(rv, axis=-1) - np.linalg.norm(self.target_world[state.frames], axis=-1))


@dataclass(eq=False)
class WorldPosition(Constraint):
    """Foot placement: a joint held at ``target_world(t)`` (NaN frames are inactive)."""

    joint: int = 0
    target_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # [F, 3]

    def residual(self, state: SolveState) -> np.ndarray:
        return np.nan_to_num(self.target_world[state.frames] - state.pos_world[:, self.joint])

    def jacobian(self, state: SolveState) -> np.ndarray:
        return point_jacobian(state, self.joint) * self.column_mask(state)[None, None, :, None]


@dataclass(eq=False)
class JointAngle(Constraint):
    """§5.2: a joint's signed angle about its dominant axis set to ``target_rad(t)``."""

    joint: int = 0
    axis_local: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the ref frame
    ref_rot: np.ndarray = field(default_factory=lambda: np.zeros(4))
    target_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [F]
    rows: int = 1
    secondary: bool = True

    def residual(self, state: SolveState) -> np.ndarray:
        angle = joint_angle(state.rot_local[:, self.joint], self.ref_rot, self.axis_local)
        return (self.target_rad[state.frames] - angle)[:, None]

    def jacobian(self, state: SolveState) -> np.ndarray:
        k = state.var_joints
        jac = np.zeros((len(state.frames), 1, len(k), 3))
        slot = np.nonzero(k == self.joint)[0]
        if len(slot):
            jac[:, 0, slot[0]] = quat.rotate(state.rot_world[:, self.joint], self.axis_local)
        return jac

    def error(self, state: SolveState) -> np.ndarray:
        return np.abs(self.residual(state)[:, 0])
