"""The full-body solve (paper §5.3, after Lee & Shin 1999).

Minimise the stiffness-weighted displacement from the reference motion,
``1/2 sum_k w_k |d_k|^2``, subject to the constraints, where ``d_k`` is joint k's rotation
displacement from the reference. Each level of the hierarchy:

1. picks sample frames (sparser at coarse levels: the paper's constraint subsampling),
2. runs a few Gauss–Newton steps of the equality-constrained least-norm problem at those frames,
   all frames batched: ``x = W^-1 J^T (J W^-1 J^T + lambda I)^-1 (e + J d)`` is the displacement
   that satisfies the linearised constraints with least weighted norm (stiffer joints move less),
3. fits the change of displacement with a uniform cubic B-spline whose knot spacing halves from
   level to level, and adds it to the motion everywhere.

It stops after ``levels`` levels or once every constraint is within tolerance. The body root and
everything above it are locked unless ``root="rotate"``, which lets the root turn with its own
stiffness (how a spider whose legs all hang on the root can take a style at all).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.sparse.linalg import splu

from . import quat
from .constraints import Constraint, SolveState
from .kinematics import forward_arrays
from .motion import Motion

MAX_STEP_RAD = 0.5  # trust region per Gauss-Newton step and joint


@dataclass(eq=False)
class Problem:
    """A reference motion, its constraints and the rigidity (stiffness) of every joint."""

    motion: Motion
    constraints: list[Constraint]
    stiffness: np.ndarray  # [J] > 0
    locked: np.ndarray  # [J] bool: joints the solver never rotates

    @property
    def var_joints(self) -> np.ndarray:
        """Unlocked joints that some constraint may rotate."""
        needed = np.zeros(self.motion.skeleton.num_joints, dtype=bool)
        for c in self.constraints:
            needed[c.movers] = True
        return np.nonzero(needed & ~self.locked)[0]


@dataclass
class SolveOptions:
    levels: int = 6
    iterations: int = 4
    coarse_spacing: int = 32  # knot spacing (frames) of the first level
    min_spacing: int = 2  # finest knot spacing: keeps the result as smooth as the input
    damping: float = 1e-6


@dataclass
class LevelReport:
    level: int
    knot_spacing: int
    sample_frames: int
    mean_error_rel: float
    max_error_rel: float
    seconds: float


@dataclass
class SolveResult:
    motion: Motion
    levels: list[LevelReport] = field(default_factory=list)
    converged: bool = False
    seconds: float = 0.0


def ancestor_matrix(parents: np.ndarray) -> np.ndarray:
    """[J, J] bool: entry [c, k] is True when k is a proper ancestor of c."""
    n = len(parents)
    anc = np.zeros((n, n), dtype=bool)
    for c in range(1, n):
        anc[c] = anc[parents[c]]
        anc[c, parents[c]] = True
    return anc


def make_state(problem: Problem, rot_local: np.ndarray, frames: np.ndarray, var: np.ndarray,
               anc: np.ndarray) -> SolveState:
    m = problem.motion
    trans = _translations(m, frames)
    rot_world, pos_world = forward_arrays(m.skeleton, rot_local, trans)
    return SolveState(frames, rot_local, rot_world, pos_world, var, anc)


def _translations(m: Motion, frames: np.ndarray) -> np.ndarray:
    if m.pos_local is None:
        t = np.broadcast_to(m.skeleton.offsets, (len(frames), m.skeleton.num_joints, 3)).copy()
    else:
        t = m.pos_local[frames].copy()
    t[:, 0] = m.root_pos[frames]
    return t


def constraint_errors(problem: Problem, state: SolveState) -> list[np.ndarray]:
    """Per constraint, its error (own units) at the state's active frames."""
    return [c.error(state)[c.active[state.frames]] for c in problem.constraints]


def within_tolerance(problem: Problem, errors: list[np.ndarray]) -> bool:
    for c, e in zip(problem.constraints, errors):
        if len(e) and (e.mean() > c.tol_mean or e.max() > c.tol_max):
            return False
    return True


def _stack_system(problem: Problem, state: SolveState) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian [f, m, 3K] and residual [f, m] of all constraints (inactive rows zeroed)."""
    jacs, res = [], []
    for c in problem.constraints:
        act = c.active[state.frames].astype(float)[:, None]
        scale = c.row_scale * np.sqrt(c.weight)
        r = c.residual(state) * act * scale
        j = c.jacobian(state) * (act * scale)[:, :, None, None]
        res.append(r)
        jacs.append(j.reshape(len(state.frames), c.rows, -1))
    return np.concatenate(jacs, axis=1), np.concatenate(res, axis=1)


def gauss_newton_step(problem: Problem, state: SolveState, d_local: np.ndarray,
                      inv_w: np.ndarray, damping: float) -> np.ndarray:
    """World-frame rotation increments [f, K, 3] towards the least-norm feasible displacement.

    ``d_local [f, K, 3]``: current displacement from the reference (joint-local rotation vectors).
    """
    var = state.var_joints
    jac, e = _stack_system(problem, state)  # [f, m, 3K], [f, m]
    d_world = quat.rotate(state.rot_world[:, var], d_local).reshape(len(e), -1)
    jw = jac * inv_w[None, None, :]
    a = jw @ np.swapaxes(jac, 1, 2)
    diag = np.einsum("fii->fi", a)
    lam = damping * (diag.mean(axis=1, keepdims=True) + 1e-12)
    a[:, np.arange(a.shape[1]), np.arange(a.shape[1])] += lam + 1e-12
    rhs = e + np.einsum("fmn,fn->fm", jac, d_world)
    y = np.linalg.solve(a, rhs[..., None])[..., 0]
    x = np.einsum("fmn,fm->fn", jw, y)
    step = (x - d_world).reshape(len(e), len(var), 3)
    norm = np.linalg.norm(step, axis=-1, keepdims=True)
    return step * np.minimum(1.0, MAX_STEP_RAD / np.maximum(norm, 1e-12))


def apply_world_increment(rot_local: np.ndarray, rot_world: np.ndarray, var: np.ndarray,
                          omega: np.ndarray) -> np.ndarray:
    """Rotate each variable joint by world ``omega [f, K, 3]`` about itself: q <- q exp(R^T omega)."""
    out = rot_local.copy()
    delta = quat.rotate(quat.inv(rot_world[:, var]), omega)
    out[:, var] = quat.normalize(quat.mul(rot_local[:, var], quat.from_rotvec(delta)))
    return out


def displacement(rot_ref: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Joint-local rotation vectors d with rot = rot_ref exp(d)."""
    return quat.to_rotvec(quat.mul(quat.inv(rot_ref), rot))


def bspline_fit(frames: np.ndarray, values: np.ndarray, num_frames: int, spacing: int) -> np.ndarray:
    """Least-squares uniform cubic B-spline through ``values [S, C]`` at ``frames``, evaluated
    at every frame ``[num_frames, C]``. Banded normal equations: cost linear in frames."""
    if spacing <= 1 and len(frames) == num_frames:
        return values
    knots = np.arange(-3, (num_frames - 1) / spacing + 4) * spacing
    basis = BSpline.design_matrix(frames.astype(float), knots, 3)
    normal = (basis.T @ basis).tocsc()
    ridge = 1e-8 * normal.diagonal().mean()
    lu = splu((normal + ridge * sp.identity(normal.shape[0], format="csc")).tocsc())
    coef = lu.solve(np.asarray(basis.T @ values))
    return BSpline.design_matrix(np.arange(num_frames, dtype=float), knots, 3) @ coef


def sample_frames(num_frames: int, spacing: int, active: np.ndarray) -> np.ndarray:
    """Frames solved at one level: every ``spacing/2`` frames (and the last one)."""
    step = max(1, spacing // 2)
    frames = np.unique(np.r_[np.arange(0, num_frames, step), num_frames - 1])
    return frames


def solve(problem: Problem, options: SolveOptions | None = None,
          progress: Callable[[int, int], None] | None = None) -> SolveResult:
    """Solve the problem level by level; returns the edited motion and per-level errors."""
    opts = options or SolveOptions()
    t0 = time.perf_counter()
    m = problem.motion
    nf = m.num_frames
    var = problem.var_joints
    anc = ancestor_matrix(m.skeleton.parents)
    inv_w = np.repeat(1.0 / problem.stiffness[var], 3)
    rot = m.rot_local.copy()
    result = SolveResult(m)
    active = np.any([c.active for c in problem.constraints], axis=0) if problem.constraints else np.zeros(nf, bool)
    if len(var) == 0 or not active.any():
        result.converged = True
        return result
    spacing = max(opts.min_spacing, min(opts.coarse_spacing, nf // 4 or 1))
    for level in range(opts.levels):
        tl = time.perf_counter()
        frames = sample_frames(nf, spacing, active)
        cur = rot[frames]
        for _ in range(opts.iterations):
            state = make_state(problem, cur, frames, var, anc)
            d_local = displacement(m.rot_local[frames][:, var], cur[:, var])
            omega = gauss_newton_step(problem, state, d_local, inv_w, opts.damping)
            cur = apply_world_increment(cur, state.rot_world, var, omega)
        change = displacement(rot[frames][:, var], cur[:, var]).reshape(len(frames), -1)
        fitted = bspline_fit(frames, change, nf, spacing).reshape(nf, len(var), 3)
        rot[:, var] = quat.normalize(quat.mul(rot[:, var], quat.from_rotvec(fitted)))
        full = make_state(problem, rot, np.arange(nf), var, anc)
        errors = constraint_errors(problem, full)
        rel = np.concatenate([e / c.error_scale for c, e in zip(problem.constraints, errors)] + [np.zeros(1)])
        result.levels.append(LevelReport(level, spacing, len(frames), float(rel.mean()), float(rel.max()),
                                         time.perf_counter() - tl))
        if progress:
            progress(level + 1, opts.levels)
        if within_tolerance(problem, errors):
            result.converged = True
            break
        if spacing <= opts.min_spacing:
            continue
        spacing = max(opts.min_spacing, spacing // 2)
    result.motion = m.with_rotations(quat.make_continuous(rot))
    result.seconds = time.perf_counter() - t0
    return result
