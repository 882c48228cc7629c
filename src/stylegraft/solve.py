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
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.sparse.linalg import splu

from . import quat
from .constraints import Constraint, SolveState
from .kinematics import forward_arrays
from .motion import Motion
from .skeleton import Skeleton, ancestor_matrix

MAX_STEP_RAD = 0.5  # trust region per Gauss-Newton step and joint
SECONDARY_DAMPING = 1e-3  # secondary (joint-angle) rows often conflict: keep their solve tame
EXACT_ITERATIONS = 8  # of the per-frame pass on exact constraints: the spider's feet to 1e-12 units/s
CHUNK_FRAMES = 2048  # frames per batched IK solve: bounds memory on 100k-frame clips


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
    iterations: int = 4  # Gauss-Newton steps at the first level
    refine_iterations: int = 2  # at later levels, which start from the previous level's result
    coarse_spacing: int = 32  # knot spacing (frames) of the first level
    min_spacing: int = 2  # finest knot spacing: keeps the result as smooth as the input
    damping: float = 1e-3  # relative Levenberg damping: 1e-6 let near-singular chains overshoot
    priority: bool = False  # joint-angle rows yield to positional ones (task priority)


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
    options: SolveOptions | None = None
    met: dict[str, np.ndarray] = field(default_factory=dict)  # per constraint: [levels] within tolerance
    partial: bool = False  # only some blocks were solved again (resolve): levels report those


@dataclass
class Block:
    """Constraints that share variable joints; different blocks are independent systems."""

    constraints: list[Constraint]
    var_joints: np.ndarray  # [K]
    inv_w: np.ndarray  # [3K]
    driven: bool = False  # an earlier block moves its points: refresh kinematics first

    priority: bool = True  # secondary constraints in the primary's null space (else one system)

    @property
    def primary(self) -> list[Constraint]:
        return [c for c in self.constraints if not (self.priority and c.secondary)]

    @property
    def secondary(self) -> list[Constraint]:
        return [c for c in self.constraints if self.priority and c.secondary]


def partition(constraints: list[Constraint], var_joints: np.ndarray, stiffness: np.ndarray,
              ancestors: np.ndarray) -> list[Block]:
    """Split the per-frame system into blocks, ordered so each is solved after those moving it.

    Constraints sharing a variable joint form one block (union-find). Block A *drives* block B
    when one of A's joints is an ancestor of a point B constrains (a torso bend carries the head
    along); blocks are returned drivers first, and the solver refreshes forward kinematics
    between them. Blocks that drive each other are merged and their constraints may then use all
    of the merged joints, so their Jacobians stay exact.
    """
    var = set(var_joints.tolist())
    groups = _shared_mover_groups(constraints, var)
    drives = lambda a, b: any(
        ancestors[p, j] for j in _movers(a, var) for c in b for p in _points(c))
    groups = _merge_cycles(groups, drives)
    order = _drivers_first(groups, drives)
    blocks = []
    for members, merged in order:
        cs = members
        joints = np.array(sorted({j for c in cs for j in _movers([c], var)}), dtype=np.int64)
        if merged:
            cs = [replace(c, movers=joints) for c in cs]
        if len(joints):
            driven = any(drives(b.constraints, cs) for b in blocks)
            blocks.append(Block(cs, joints, np.repeat(1.0 / stiffness[joints], 3), driven))
    return blocks


def _points(c: Constraint) -> list[int]:
    return [getattr(c, a) for a in _JOINT_FIELDS if hasattr(c, a)]


def _movers(cs: list[Constraint], var: set[int]) -> list[int]:
    return [j for c in cs for j in c.movers.tolist() if j in var]


def _shared_mover_groups(constraints: list[Constraint], var: set[int]) -> list[list[Constraint]]:
    owner: dict[int, int] = {}
    parent = list(range(len(constraints)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, c in enumerate(constraints):
        for j in _movers([c], var):
            if j in owner:
                parent[find(i)] = find(owner[j])
            else:
                owner[j] = i
    comps: dict[int, list[Constraint]] = {}
    for i, c in enumerate(constraints):
        comps.setdefault(find(i), []).append(c)
    return list(comps.values())


def _merge_cycles(groups: list[list[Constraint]], drives) -> list[tuple[list[Constraint], bool]]:
    """Merge groups that drive each other (directly or through others): SCCs of a small graph."""
    n = len(groups)
    reach = np.array([[i == k or drives(groups[i], groups[k]) for k in range(n)] for i in range(n)])
    for k in range(n):  # transitive closure (Floyd-Warshall on booleans)
        reach |= reach[:, k : k + 1] & reach[k : k + 1, :]
    merged, seen = [], set()
    for i in range(n):
        if i in seen:
            continue
        scc = [k for k in range(n) if reach[i, k] and reach[k, i]]
        seen.update(scc)
        merged.append(([c for k in scc for c in groups[k]], len(scc) > 1))
    return merged


def _drivers_first(groups: list[tuple[list[Constraint], bool]], drives) -> list[tuple[list[Constraint], bool]]:
    remaining = list(groups)
    ordered = []
    while remaining:
        for g in remaining:
            if not any(drives(h[0], g[0]) for h in remaining if h is not g):
                ordered.append(g)
                remaining.remove(g)
                break
    return ordered


@dataclass
class Reduced:
    """The problem on the joints the constraints can see (closed under parents), re-indexed.

    A dragon's wing fingers and toes never enter the solve: forward kinematics, states and
    increments all live on this sub-skeleton, and only the result is written back.
    """

    joints: np.ndarray  # [S] full-skeleton indices, ascending
    skeleton: Skeleton
    translations: np.ndarray  # [F, S, 3]
    rot_local: np.ndarray  # [F, S, 4] the reference rotations
    constraints: list[Constraint]
    var: np.ndarray  # [K] sub-skeleton indices of the variable joints
    stiffness: np.ndarray  # [S]
    ancestors: np.ndarray  # [S, S]

    @classmethod
    def of(cls, problem: Problem) -> Reduced:
        sk = problem.motion.skeleton
        need = np.zeros(sk.num_joints, dtype=bool)
        for c in problem.constraints:
            for j in list(c.movers.tolist()) + [getattr(c, a) for a in _JOINT_FIELDS if hasattr(c, a)]:
                need[sk.chain_to_root(j)] = True
        joints = np.nonzero(need)[0]
        remap = -np.ones(sk.num_joints, dtype=np.int64)
        remap[joints] = np.arange(len(joints))
        parents = np.where(sk.parents[joints] >= 0, remap[np.maximum(sk.parents[joints], 0)], -1)
        sub = Skeleton(tuple(sk.names[j] for j in joints), parents, sk.offsets[joints])
        constraints = [_remapped(c, remap) for c in problem.constraints]
        var = remap[problem.var_joints]
        return cls(joints, sub, _translations(problem.motion, joints),
                   problem.motion.rot_local[:, joints], constraints, var,
                   problem.stiffness[joints], ancestor_matrix(parents))

    def state(self, rot_local: np.ndarray, frames: np.ndarray) -> SolveState:
        rot_world, pos_world = forward_arrays(self.skeleton, rot_local, self.translations[frames])
        return SolveState(frames, rot_local, rot_world, pos_world, self.var, self.ancestors)


_JOINT_FIELDS = ("lead", "base", "joint")


def _translations(m: Motion, joints: np.ndarray) -> np.ndarray:
    """[F, S, 3] local translations of a subset of joints, without building all [F, J, 3]."""
    if m.pos_local is None:
        t = np.repeat(m.skeleton.offsets[joints][None], m.num_frames, axis=0)
    else:
        t = m.pos_local[:, joints].copy()
    if joints[0] == 0:
        t[:, 0] = m.root_pos
    return t


def _remapped(c: Constraint, remap: np.ndarray) -> Constraint:
    fields = {a: int(remap[getattr(c, a)]) for a in _JOINT_FIELDS if hasattr(c, a)}
    return replace(c, movers=remap[c.movers], **fields)


def constraint_errors(constraints: list[Constraint], state: SolveState) -> list[np.ndarray]:
    """Per constraint, its error (own units) at the state's active frames."""
    return [c.error(state)[c.active[state.frames]] for c in constraints]


def within_tolerance(constraints: list[Constraint], errors: list[np.ndarray]) -> bool:
    for c, e in zip(constraints, errors):
        if len(e) and (e.mean() > c.tol_mean or e.max() > c.tol_max):
            return False
    return True


def _stack_system(constraints: list[Constraint], state: SolveState) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian [f, m, 3K] and residual [f, m] of some constraints (inactive rows zeroed)."""
    jacs, res = [], []
    for c in constraints:
        act = c.active[state.frames].astype(float)[:, None]
        scale = c.row_scale * np.sqrt(c.weight)
        res.append(c.residual(state) * act * scale)
        jac = c.jacobian(state) * (act * scale)[:, :, None, None]
        jacs.append(jac.reshape(len(state.frames), c.rows, -1))
    return np.concatenate(jacs, axis=1), np.concatenate(res, axis=1)


def _least_norm(jac: np.ndarray, rhs: np.ndarray, inv_w: np.ndarray, damping: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``x = W^-1 J^T (J W^-1 J^T + lambda I)^-1 rhs`` for all frames, and ``W^-1 J^T (..)^-1``."""
    jw = jac * inv_w
    a = jw @ np.swapaxes(jac, 1, 2)
    diag = np.einsum("fii->fi", a)
    idx = np.arange(a.shape[1])
    a[:, idx, idx] += damping * (diag.mean(axis=1, keepdims=True) + 1e-12) + 1e-12
    pinv = np.swapaxes(np.linalg.solve(a, jw), 1, 2)  # [f, n, m]
    return np.einsum("fnm,fm->fn", pinv, rhs), pinv


def gauss_newton_step(block: Block, state: SolveState, d_local: np.ndarray, damping: float) -> np.ndarray:
    """World-frame rotation increments [f, K, 3] towards the least-norm feasible displacement.

    ``d_local [f, K, 3]``: the block joints' displacement from the reference (local rotation
    vectors). Positional rows (primary) are met with the least stiffness-weighted displacement,
    ``x1 = W^-1 J1^T (J1 W^-1 J1^T + lambda I)^-1 (e1 + J1 d)``; joint-angle rows (secondary)
    are then met as far as they can be in the null space of the primary ones, so where an
    amplitude constraint conflicts with a position it yields instead of bending the path.
    """
    f = len(state.frames)
    d_world = quat.rotate(state.rot_world[:, block.var_joints], d_local).reshape(f, -1)
    x = np.zeros_like(d_world)
    if block.primary:
        j1, e1 = _stack_system(block.primary, state)
        x, pinv = _least_norm(j1, e1 + np.einsum("fmn,fn->fm", j1, d_world), block.inv_w, damping)
    if block.secondary:
        j2, e2 = _stack_system(block.secondary, state)
        r2 = e2 + np.einsum("fmn,fn->fm", j2, d_world - x)
        if block.primary:
            null = np.eye(x.shape[1]) - pinv @ j1
            z, _ = _least_norm(j2 @ null, r2, block.inv_w, SECONDARY_DAMPING)
            x = x + _clipped(np.einsum("fnk,fk->fn", null, z))
        else:
            x = x + _least_norm(j2, r2, block.inv_w, damping)[0]
    return _clipped(x - d_world).reshape(f, -1, 3)


def _clipped(step: np.ndarray) -> np.ndarray:
    """Scale each frame's whole step [f, 3K] so no joint turns more than MAX_STEP_RAD.

    One factor per frame keeps the step's direction, hence what it does for the constraints
    (clipping joints one by one would break the positional rows the secondary step must spare).
    """
    per_joint = np.linalg.norm(step.reshape(len(step), -1, 3), axis=-1).max(axis=1, keepdims=True)
    return step * np.minimum(1.0, MAX_STEP_RAD / np.maximum(per_joint, 1e-12))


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


def _ik(red: Reduced, blocks: list[Block], cur: np.ndarray, frames: np.ndarray, iterations: int,
        damping: float, ref: np.ndarray | None = None) -> np.ndarray:
    """Gauss-Newton on the sampled frames ``frames`` (independent per frame), block by block.

    ``ref``: the rotations whose displacement is least (default: the reference motion's).
    """
    ref = red.rot_local[frames] if ref is None else ref
    for _ in range(iterations):
        for k, b in enumerate(blocks):
            if k == 0 or b.driven:
                state = red.state(cur, frames)
            state.var_joints = b.var_joints
            d_local = displacement(ref[:, b.var_joints], cur[:, b.var_joints])
            omega = gauss_newton_step(b, state, d_local, damping)
            cur = apply_world_increment(cur, state.rot_world, b.var_joints, omega)
    return cur


def sample_frames(num_frames: int, spacing: int) -> np.ndarray:
    """Frames solved at one level: every ``spacing/2`` frames (and the last one)."""
    step = max(1, spacing // 2)
    return np.unique(np.r_[np.arange(0, num_frames, step), num_frames - 1])


def solve(problem: Problem, options: SolveOptions | None = None,
          progress: Callable[[int, int], None] | None = None,
          others_met: np.ndarray | None = None) -> SolveResult:
    """Solve the problem level by level; returns the edited motion and per-level errors.

    ``others_met [levels]``: whether constraints solved elsewhere (kept by :func:`resolve`) were
    within tolerance after each level; the solve stops early only where they were too.
    """
    opts = options or SolveOptions()
    t0 = time.perf_counter()
    m = problem.motion
    nf = m.num_frames
    var = problem.var_joints
    result = SolveResult(m, options=opts)
    if len(var) == 0 or not any(c.active.any() for c in problem.constraints):
        result.converged = True
        return result
    red = Reduced.of(problem)
    blocks = partition(red.constraints, red.var, red.stiffness, red.ancestors)
    for b in blocks:
        b.priority = opts.priority
    rot = red.rot_local.copy()
    spacing = max(opts.min_spacing, min(opts.coarse_spacing, nf // 4 or 1))
    for level in range(opts.levels):
        tl = time.perf_counter()
        frames = sample_frames(nf, spacing)
        iterations = opts.iterations if level == 0 else opts.refine_iterations
        cur = np.concatenate([_ik(red, blocks, rot[chunk], chunk, iterations, opts.damping)
                              for chunk in np.array_split(frames, -(-len(frames) // CHUNK_FRAMES))])
        var = red.var
        change = displacement(rot[frames][:, var], cur[:, var]).reshape(len(frames), -1)
        fitted = bspline_fit(frames, change, nf, spacing).reshape(nf, len(var), 3)
        rot[:, var] = quat.normalize(quat.mul(rot[:, var], quat.from_rotvec(fitted)))
        errors = constraint_errors(red.constraints, red.state(rot, np.arange(nf)))
        rel = np.concatenate([e / c.error_scale for c, e in zip(red.constraints, errors)] + [np.zeros(1)])
        result.levels.append(LevelReport(level, spacing, len(frames), float(rel.mean()), float(rel.max()),
                                         time.perf_counter() - tl))
        met = [within_tolerance([c], [e]) for c, e in zip(red.constraints, errors)]
        for c, ok in zip(red.constraints, met):
            result.met[c.name] = np.append(result.met.get(c.name, np.zeros(0, bool)), ok)
        if progress:
            progress(level + 1, opts.levels)
        if all(met) and (others_met is None or others_met[level]):
            result.converged = True
            break
        spacing = max(opts.min_spacing, spacing // 2)
    rot = _exact_pass(red, blocks, rot, EXACT_ITERATIONS, opts.damping)
    full = m.rot_local.copy()
    full[:, red.joints] = rot
    rot = full
    result.motion = m.with_rotations(quat.make_continuous(rot))
    result.seconds = time.perf_counter() - t0
    return result


def _exact_pass(red: Reduced, blocks: list[Block], rot: np.ndarray, iterations: int,
                damping: float) -> np.ndarray:
    """Blocks holding ``exact`` constraints solved again at every frame, without the spline.

    A planted foot must not move at all: what the spline levels leave of a foot's error, ~0.1%
    of the leg (the damped least-norm step's bias, ``lambda J d``), slid the spider's feet by
    0.1 units/s. Here every Gauss-Newton step is the least change from the current motion, so
    nothing pulls back towards the reference and the error goes to zero.
    """
    exact = [b for b in blocks if any(c.exact for c in b.constraints)]
    if not exact:
        return rot
    chunks = np.array_split(np.arange(len(rot)), -(-len(rot) // CHUNK_FRAMES))
    for _ in range(iterations):  # each step from where the last one ended: no pull back, no bias
        rot = np.concatenate([_ik(red, exact, rot[c], c, 1, damping, ref=rot[c]) for c in chunks])
    return rot


def resolve(problem: Problem, previous: SolveResult, changed_joints: np.ndarray,
            options: SolveOptions | None = None, changed_constraints: frozenset[str] = frozenset(),
            progress: Callable[[int, int], None] | None = None) -> SolveResult:
    """Solve again after an edit (the studio's edit loop): the same result as :func:`solve`.

    ``changed_joints``: joints whose stiffness or lock changed; ``changed_constraints``: names
    of constraints whose targets or weights changed (the set of names must be the previous
    one's). Only the blocks touched by the edit, and every block that drives them or is carried
    by them, are solved again; the other joints keep their previous solution, exact because
    blocks are independent systems. The re-solved blocks start from the original motion (the
    least-norm objective is a displacement from it) with the kept joints at their previous
    rotations, and stop at the level the full solve would stop at: the kept constraints' record
    of when they were met says where. When that level is not the previous one (the kept blocks
    would have run for more or fewer levels) the whole problem is solved again.
    """
    opts = options or SolveOptions()
    levels = len(previous.levels)
    names = {c.name for c in problem.constraints}
    if not levels or previous.options != opts or set(previous.met) != names:
        return solve(problem, opts, progress)
    red = Reduced.of(problem)
    blocks = partition(red.constraints, red.var, red.stiffness, red.ancestors)
    redo = _affected(blocks, red, np.asarray(changed_joints), changed_constraints)
    if not redo:
        return previous
    redo_names = {c.name for b in redo for c in b.constraints}
    kept = [previous.met[n] for n in names - redo_names]
    others = np.all(kept, axis=0) if kept else np.ones(levels, bool)
    keep = np.setdiff1d(red.joints[red.var], red.joints[np.concatenate([b.var_joints for b in redo])])
    start = problem.motion.rot_local.copy()
    start[:, keep] = previous.motion.rot_local[:, keep]
    sub = Problem(problem.motion.with_rotations(start),
                  [c for c in problem.constraints if c.name in redo_names],
                  problem.stiffness, problem.locked)
    part = solve(sub, replace(opts, levels=levels), progress, others_met=others)
    if len(part.levels) != levels or (levels < opts.levels and not part.converged):
        return solve(problem, opts, progress)
    part.met = {**previous.met, **part.met}
    part.options, part.partial = opts, True
    return part


def _affected(blocks: list[Block], red: Reduced, changed_joints: np.ndarray,
              changed_constraints: frozenset[str]) -> list[Block]:
    """Blocks an edit touches, closed under driving both ways (a driver's own solve history
    shapes what its driven blocks see at every level, so the two are solved again together)."""
    changed = set(np.nonzero(np.isin(red.joints, changed_joints))[0].tolist())
    redo = [b for b in blocks if changed.intersection(b.var_joints.tolist())
            or any(c.name in changed_constraints for c in b.constraints)]

    def drives(a: Block, b: Block) -> bool:
        return any(red.ancestors[p, j] for j in a.var_joints for c in b.constraints for p in _points(c))

    grown = True
    while grown:
        more = [b for b in blocks if b not in redo and any(drives(b, r) or drives(r, b) for r in redo)]
        redo += more
        grown = bool(more)
    return redo
