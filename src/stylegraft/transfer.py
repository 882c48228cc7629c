"""Feature extraction and transfer: the stages of the paper composed on in-memory motions.

``extract_style`` turns a neutral and a stylized source clip plus source groups into a
:class:`~stylegraft.features.Style` (§4); ``build_problem`` turns a style, a target motion,
target groups and the mapping into constraints and stiffness (§5.1–5.2, feet, keep);
``transfer`` solves it (§5.3) and measures the result. No file I/O here: see ``pipeline``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt

from . import quat, timing
from .constraints import Constraint, JointAngle, RelativePosition, WorldPosition
from .contacts import contact_targets, detect_contacts, find_feet_in_motion, is_in_place
from .errors import SolveError
from .features import (
    MIN_SWING_RAD,
    GroupStyle,
    Style,
    amplitude_feature,
    axis_in_heading,
    bridge_seams,
    dominant_axis,
    joint_angle,
    mean_rotation,
    positional_feature,
    range_and_midpoint,
    sample_rows,
)
from .groups import (
    Group,
    alignment,
    body_root,
    heading_rotation,
    lateral_axis,
    make_group,
    mean_direction,
    mirror_matrix,
    rest_rv_direction,
    rv_heading,
    unit,
)
from .kinematics import forward
from .motion import Motion
from .skeleton import Skeleton
from .solve import Problem, SolveOptions, SolveResult, resolve, solve


@dataclass(eq=False)
class Character:
    """A motion with its forward kinematics and heading frame, computed once."""

    motion: Motion
    rot_world: np.ndarray
    pos_world: np.ndarray
    root: int
    rot_heading: np.ndarray

    @classmethod
    def of(cls, motion: Motion) -> Character:
        rot_world, pos_world = forward(motion)
        root = body_root(motion)
        return cls(motion, rot_world, pos_world, root, heading_rotation(rot_world[:, root], motion.fps))

    def rv(self, base: int, lead: int) -> np.ndarray:
        return rv_heading(self.pos_world, self.rot_heading, base, lead)

    def gait_curve(self) -> np.ndarray:
        """[F, 2] mean near-ground joint height and speed: comparable across bodies."""
        curves = timing.alignment_curves(self.pos_world, fps=self.motion.fps)
        k = curves.shape[1] // 2
        return np.stack([curves[:, :k].mean(1), curves[:, k:].mean(1)], axis=1)


def _group(sk, name: str, spec: Any, where: str) -> Group:
    stiff = [spec.stiffness_of(n) for n in spec.joints]
    return make_group(sk, name, spec.joints, spec.features, spec.base, spec.lead,
                      spec.window, stiff, spec.keep, where=where)


def _is_cyclic(curve: np.ndarray, fps: float) -> bool:
    return timing.cycle_period(curve, fps) is not None


def extract_style(neutral: Motion, styled: Motion, group_specs: dict[str, Any],
                  timing_spec: Any, smoothing_s: float, provenance: dict | None = None) -> Style:
    """§4: source groups -> positional and angle-amplitude features of the stylized clip."""
    if neutral.skeleton.names != styled.skeleton.names:
        raise SolveError("the neutral and stylized source clips must have the same skeleton")
    cn, cs = Character.of(neutral), Character.of(styled)
    sk = neutral.skeleton
    n_of_s = _neutral_frames_of_styled(cn, cs, timing_spec.neutral)
    groups = {}
    for name, spec in group_specs.items():
        g = _group(sk, name, spec, where=f"source.groups.{name}")
        window = _window_mask(styled, g.window_s)
        pos = amp = None
        if g.has_rv:
            pos = positional_feature(cs.rv(g.base, g.lead), cn.rv(g.base, g.lead), n_of_s,
                                     rest_rv_direction(sk, g.base, g.lead), styled.fps, smoothing_s)
        if "amplitude" in g.features:
            js = g.joints[g.joints > 0]
            par = np.maximum(sk.parents[js], 0)
            amp = amplitude_feature(
                [sk.names[j] for j in js], neutral.rot_local[:, js], styled.rot_local[window][:, js],
                cn.rot_world[:, par], cn.rot_heading, neutral.fps, styled.fps, smoothing_s, group=name)
        groups[name] = GroupStyle(name, tuple(sk.names[j] for j in g.joints), g.features,
                                  sk.names[g.base] if g.has_rv else None,
                                  sk.names[g.lead] if g.has_rv else None, g.window_s, pos, amp)
    curve = cs.gait_curve()
    return Style(groups, styled.fps, styled.num_frames, _is_cyclic(curve, styled.fps),
                 lateral_axis(cs.pos_world, cs.rot_heading, cs.root), curve, dict(provenance or {}))


def _window_mask(m: Motion, window_s: tuple[float, float] | None) -> np.ndarray:
    if window_s is None:
        return np.ones(m.num_frames, dtype=bool)
    t = m.times
    mask = (t >= window_s[0]) & (t <= window_s[1])
    if not mask.any():
        raise SolveError(f"time window {window_s} s lies outside the {m.duration:.2f} s clip")
    return mask


def _neutral_frames_of_styled(cn: Character, cs: Character, mode: str) -> np.ndarray:
    """[Fs] fractional neutral frame matching each stylized frame."""
    ts = cs.motion.times
    if mode == "scale":
        tmap = timing.scale_offset(cn.motion.duration / max(cs.motion.duration, 1e-9), 0.0, cn.motion.duration)
    elif mode == "cycle":
        tmap = timing.align_cycles(cs.gait_curve(), cs.motion.fps, cn.gait_curve(), cn.motion.fps)
    else:
        cyclic = _is_cyclic(cn.gait_curve(), cn.motion.fps) and _is_cyclic(cs.gait_curve(), cs.motion.fps)
        tmap = timing.align_dtw(_pose_curves(cs), cs.motion.fps, _pose_curves(cn), cn.motion.fps, cyclic)
    return tmap(ts) * cn.motion.fps


def _pose_curves(c: Character) -> np.ndarray:
    """Root-relative joint positions in the heading frame, flattened: DTW features of one body."""
    rel = c.pos_world - c.pos_world[:, c.root : c.root + 1]
    local = quat.rotate(quat.inv(c.rot_heading)[:, None], rel)
    return local.reshape(len(local), -1)


# -- transfer ---------------------------------------------------------------------------------
@dataclass
class GroupLink:
    """One mapped (source group, target group) pair as built into the problem."""

    source: str
    target: str
    group: Group
    alignment: np.ndarray  # [3, 3] M
    position: RelativePosition | None = None
    angles: list[JointAngle] = field(default_factory=list)
    requested_ratio: float | None = None
    source_rv_styled: np.ndarray | None = None  # [F, 3] source RV dirs at target frames
    source_rv_neutral: np.ndarray | None = None
    source_posture_shift: tuple[np.ndarray, np.ndarray] | None = None  # clip means: styled, neutral


@dataclass
class Setup:
    """A built problem with what the report needs to judge it."""

    problem: Problem
    target: Character
    links: list[GroupLink]
    feet: list[int]
    contacts: np.ndarray  # [F, nf]
    time_map: timing.TimeMap
    groups: dict[str, Group]


def source_time_map(style: Style, target: Character, spec: Any) -> timing.TimeMap:
    """Target time -> stylized source time (the paper's sliders, DTW or cycle matching)."""
    cyclic = style.cyclic if spec.cyclic == "auto" else bool(spec.cyclic)
    if spec.mode == "scale":
        return timing.scale_offset(spec.scale, spec.offset, style.duration, cyclic)
    if spec.mode == "cycle":
        try:
            return timing.align_cycles(target.gait_curve(), target.motion.fps, style.timing_curve, style.fps)
        except Exception as exc:
            if not isinstance(exc, SolveError):
                raise
            return timing.scale_offset(1.0, spec.offset, style.duration, cyclic)
    return timing.align_dtw(target.gait_curve(), target.motion.fps, style.timing_curve, style.fps, cyclic)


def build_problem(style: Style, target_motion: Motion, target_spec: Any, mapping: list[Any],
                  timing_spec: Any, solve_spec: Any) -> Setup:
    """§5: constraints on the target's own motion from the style's features."""
    tgt = Character.of(target_motion)
    sk = target_motion.skeleton
    height = sk.height()
    groups = {n: _group(sk, n, s, where=f"target.groups.{n}") for n, s in target_spec.groups.items()}
    tmap = source_time_map(style, tgt, timing_spec)
    stiffness = np.full(sk.num_joints, float(solve_spec.stiffness_outside))
    for g in groups.values():
        stiffness[g.joints] = g.stiffness
    locked = np.zeros(sk.num_joints, dtype=bool)
    locked[sk.chain_to_root(tgt.root)] = True
    if solve_spec.root == "rotate":
        locked[tgt.root] = False
        stiffness[tgt.root] = solve_spec.root_stiffness
    for g in groups.values():
        if g.keep:
            locked[g.joints] = True
    links = []
    for k, mp in enumerate(mapping):
        gs = style.groups.get(mp.source)
        if gs is None:
            from .errors import ProjectError, unknown_name

            raise ProjectError(f"mapping[{k}].source: " + unknown_name("group", mp.source, style.groups, "the style"))
        for i, tname in enumerate(mp.target):
            links.append(_link(style, gs, groups[tname], tgt, tmap, mp, mp.phase_of(i), solve_spec, height))
    constraints: list[Constraint] = [c for lk in links for c in ([lk.position] if lk.position else []) + lk.angles]
    problem = Problem(target_motion, constraints, stiffness, locked)
    feet, contacts = _feet(tgt, target_spec.feet)
    problem.constraints += _foot_constraints(problem, tgt, feet, contacts, solve_spec, height)
    return Setup(problem, tgt, links, feet, contacts, tmap, groups)


# The RV's direction (the paper's alpha(t)) is held firmly, its stretch only loosely: a target
# chain often cannot lengthen or shorten the way a human arm or torso does (see RelativePosition).
LENGTH_WEIGHT = 0.1
REACH_FRACTION = 0.95  # of a chain's full extension, where it turns singular
LOOP_BRIDGE_S = 0.5  # half-width of the blend across the seam where a cyclic source loops


def sample_source(values: np.ndarray, tmap: timing.TimeMap, times_s: np.ndarray, fps: float) -> np.ndarray:
    """Source feature rows at target times through the time map, seams bridged.

    Where a cyclic source wraps from its end back to its start the two sides do not meet (no
    captured clip is a perfect loop); the rows within ``LOOP_BRIDGE_S`` of each seam are replaced
    by a cubic Hermite bridge between the rows just outside it, matching their slopes, so features
    stay smooth across the seam.
    """
    rows = sample_rows(values, tmap(times_s) * fps)
    if not tmap.cyclic:
        return rows
    loop = np.floor(tmap.unwrapped(times_s) / tmap.source_duration)
    seams = np.nonzero(np.diff(loop) != 0)[0] + 1
    return bridge_seams(rows, seams, max(1, int(round(LOOP_BRIDGE_S * fps))))


def hold_clip_posture(rows: np.ndarray, clip_mean: np.ndarray) -> np.ndarray:
    """Unit RV rows ``[F, 3]`` turned as one so their mean direction is the whole clip's.

    A target shorter than the source sees only part of it (the Fox's 0.75 s walk loop against
    an 11.6 s sad clip, whose first steps are still upright): the sampled rows then hold 2.9°
    of the clip's 8.2° head drop. One constant rotation restores the held posture and leaves
    the motion's shape (its angle-from-start curve) as it was.
    """
    return quat.rotate(quat.between(mean_direction(rows), clip_mean), rows)


def _link(style: Style, gs: GroupStyle, g: Group, tgt: Character, tmap: timing.TimeMap, mp: Any,
          phase_s: float, solve_spec: Any, height: float) -> GroupLink:
    sk = tgt.motion.skeleton
    nf = tgt.motion.num_frames
    times = tgt.motion.times + phase_s
    reflect = mirror_matrix(style.lateral_axis) if mp.mirror else None
    link = GroupLink(gs.name, g.name, g, np.eye(3))
    rv_t = tgt.rv(g.base, g.lead) if g.has_rv else None
    if gs.position is not None:
        if rv_t is None:
            raise SolveError(f"target group {g.name!r} needs two joints to take the positional feature of {gs.name!r}")
        src_mean = gs.position.rest_direction if mp.align == "rest" else gs.position.mean_neutral
        tgt_mean = rest_rv_direction(sk, g.base, g.lead) if mp.align == "rest" else mean_direction(rv_t)
        link.alignment = alignment(src_mean, tgt_mean, tuple(mp.rotate), reflect)
        link.source_posture_shift = (gs.position.mean_styled, gs.position.mean_neutral)
        styled = unit(sample_source(gs.position.direction, tmap, times, style.fps))
        neutral = unit(sample_source(gs.position.neutral_direction, tmap, times, style.fps))
        if mp.posture == "clip":
            styled = hold_clip_posture(styled, gs.position.mean_styled)
            neutral = hold_clip_posture(neutral, gs.position.mean_neutral)
        link.source_rv_styled, link.source_rv_neutral = styled, neutral
        ratio = sample_source(gs.position.length_ratio, tmap, times, style.fps)
        link.position = _position_constraint(link, rv_t, ratio, tgt, mp, solve_spec)
    elif reflect is not None:
        link.alignment = reflect
    if gs.amplitude is not None:
        link.requested_ratio = gs.amplitude.ratio
        link.angles = _angle_constraints(gs, g, tgt, link.alignment, nf)
    return link


def _position_constraint(link: GroupLink, rv_t: np.ndarray, length_ratio: np.ndarray, tgt: Character,
                         mp: Any, solve_spec: Any) -> RelativePosition:
    """§5.1: p(t) from the aligned source RV direction, the target RV length and the stretch."""
    g, m = link.group, link.alignment
    d_src = link.source_rv_styled
    if mp.mode == "delta":
        style_rot = quat.between(link.source_rv_neutral, d_src)
        d = (m @ quat.rotate(style_rot, (np.linalg.inv(m) @ unit(rv_t).T).T).T).T
    else:
        d = (m @ d_src.T).T
    own_length = np.linalg.norm(rv_t, axis=-1)
    length = np.minimum(own_length * length_ratio, _length_cap(tgt.motion.skeleton, g, own_length))
    target_world = quat.rotate(tgt.rot_heading, length[:, None] * unit(d))
    rv_len = float(np.linalg.norm(rv_t, axis=-1).mean())
    active = _window_mask(tgt.motion, g.window_s) if g.window_s else np.ones(len(rv_t), bool)
    return RelativePosition(
        name=f"{link.source}->{g.name} position", active=active, weight=mp.weight, rows=3,
        row_scale=1.0 / rv_len, tol_mean=solve_spec.tolerance * rv_len,
        tol_max=solve_spec.max_tolerance * rv_len, error_scale=rv_len,
        lead=g.lead, base=g.base, target_world=target_world,
        length_weight=LENGTH_WEIGHT,
        movers=_movers(tgt.motion.skeleton, g.base, g.lead, solve_spec.scope))


def _length_cap(sk: Skeleton, g: Group, own_length: np.ndarray) -> float:
    """The longest RV a stretch may ask for: 95% of the chain's reach, or the target's own
    longest. A chain near full extension is singular: asked for 99.5%, the CMU arm missed its
    direction by 3° and shook (jitter 1.63x); at 95% it does neither."""
    return max(REACH_FRACTION * _reach(sk, g.base, g.lead), float(own_length.max()))


def _movers(sk, base: int, lead: int, scope: str) -> np.ndarray:
    """Joints a positional constraint may rotate: the RV's own path from base to lead
    (``scope: group``), or every ancestor of the lead (``scope: body``, the paper's full body)."""
    if scope == "body":
        return np.array(sk.chain_to_root(lead)[1:])
    path = sk.path(base, lead)
    return np.array([j for j in path[:-1] if sk.is_ancestor(j, lead)])


def _reach(sk, base: int, lead: int) -> float:
    path = sk.path(base, lead)
    return float(sum(np.linalg.norm(sk.offsets[j]) for j in path[1:] if sk.parents[j] in path))


# Scaled swings are held within this of the joint's mean pose: the angle is measured on rotation
# vectors, which wrap at 180° (the CMU shoulder's 98° swing times the angry 1.95 asked for 192°,
# wrapped, and the arm spun; jitter 11x).
MAX_JOINT_ANGLE_RAD = np.radians(150.0)


def _angle_constraints(gs: GroupStyle, g: Group, tgt: Character, m: np.ndarray, nf: int) -> list[JointAngle]:
    amp = gs.amplitude
    sk = tgt.motion.skeleton
    rot = tgt.motion.rot_local
    # Axes are pseudo-vectors: a mirror flips their sense.
    ref_axis = np.linalg.det(m) * (m @ amp.axis_heading)
    out = []
    for j in g.joints:
        if j == 0 or j == tgt.root:
            continue
        ref = mean_rotation(rot[:, j])
        axis = dominant_axis(quat.to_rotvec(quat.mul(quat.inv(ref), rot[:, j])))
        frame = quat.mul(tgt.rot_world[:, sk.parents[j]], ref)
        if axis_in_heading(frame, tgt.rot_heading, axis) @ ref_axis < 0:
            axis = -axis
        angle = joint_angle(rot[:, j], ref, axis)
        span, mid = range_and_midpoint(angle, tgt.motion.fps, 0.05)
        if span < MIN_SWING_RAD:
            continue  # the ratio of a swing this small is mostly noise
        target = np.clip(mid + amp.ratio * (angle - mid) + amp.offset_relative * span,
                         -MAX_JOINT_ANGLE_RAD, MAX_JOINT_ANGLE_RAD)
        out.append(JointAngle(
            name=f"{gs.name}->{g.name} angle {sk.names[j]}", active=np.ones(nf, bool), rows=1,
            tol_mean=0.03 * span, tol_max=0.1 * span + np.radians(1.0), error_scale=span,
            joint=int(j), axis_local=axis, ref_rot=ref, target_rad=target, movers=np.array([j])))
    return out


def _feet(tgt: Character, feet_spec: Any) -> tuple[list[int], np.ndarray]:
    sk = tgt.motion.skeleton
    if feet_spec == "none":
        feet = []
    elif feet_spec == "auto":
        feet = find_feet_in_motion(tgt.motion, pos_world=tgt.pos_world)
    else:
        feet = [sk.index(n, where="target.feet") for n in feet_spec]
    if not feet:
        return [], np.zeros((tgt.motion.num_frames, 0), dtype=bool)
    return feet, detect_contacts(tgt.pos_world, feet, tgt.motion.fps)


FOOT_BLEND_S = 0.2  # seconds over which a planted foot's correction fades into its swing


def foot_paths(pos_world: np.ndarray, feet: list[int], contacts: np.ndarray, fps: float,
               in_place: bool) -> np.ndarray:
    """[F, nf, 3] where each foot must be: planted during contacts, its own path in between.

    The planting correction (planted minus original position) fades out linearly over
    ``FOOT_BLEND_S`` around each contact, so the constraint is continuous in time: constraining
    feet only at contact frames makes the legs snap at every lift-off.
    """
    original = pos_world[:, feet]
    held = contact_targets(pos_world, feet, contacts, hold_horizontal=not in_place)
    correction = np.nan_to_num(held - original)
    ramp = max(1.0, FOOT_BLEND_S * fps)
    for k in range(len(feet)):
        if not contacts[:, k].any():
            continue
        dist, (nearest,) = distance_transform_edt(~contacts[:, k], return_indices=True)
        weight = np.clip(1.0 - dist / ramp, 0.0, 1.0)[:, None]
        correction[:, k] = correction[nearest, k] * weight
    return original + correction


def _foot_constraints(problem: Problem, tgt: Character, feet: list[int], contacts: np.ndarray,
                      solve_spec: Any, height: float) -> list[Constraint]:
    """Feet kept on their planted paths wherever the other constraints could move them."""
    if not feet:
        return []
    moving = set(problem.var_joints.tolist())
    paths = foot_paths(tgt.pos_world, feet, contacts, tgt.motion.fps, is_in_place(tgt.pos_world, feet))
    out: list[Constraint] = []
    sk = tgt.motion.skeleton
    nf = tgt.motion.num_frames
    body = set(sk.chain_to_root(tgt.root))
    for k, f in enumerate(feet):
        if not moving.intersection(sk.chain_to_root(f)[1:]):
            continue
        leg = np.array([j for j in sk.chain_to_root(f)[1:] if j not in body])  # the body moves the leg
        reach = float(np.linalg.norm(tgt.pos_world[:, f] - tgt.pos_world[:, tgt.root], axis=-1).mean())
        out.append(WorldPosition(
            name=f"foot {sk.names[f]}", active=np.ones(nf, bool), rows=3, row_scale=1.0 / reach,
            tol_mean=0.001 * reach, tol_max=0.005 * reach, error_scale=reach,
            joint=int(f), target_world=paths[:, k], movers=leg, exact=True))
    return out


def solve_options(solve_spec: Any) -> SolveOptions:
    step = 1 if solve_spec.subsample == "auto" else int(solve_spec.subsample)
    return SolveOptions(levels=solve_spec.levels, iterations=solve_spec.iterations, min_spacing=2 * step,
                        priority=solve_spec.priority)


def retransfer(setup: Setup, solve_spec: Any, previous: SolveResult, changed_joints: np.ndarray,
               changed_constraints: frozenset[str] = frozenset(), progress=None) -> SolveResult:
    """Solve again after an edit (the edit loop): ``setup.problem.stiffness`` or its locks changed
    at ``changed_joints``, the ``changed_constraints`` (names) got other targets or weights. Only
    the affected blocks are solved; the result equals a full :func:`transfer`."""
    return resolve(setup.problem, previous, np.asarray(changed_joints), solve_options(solve_spec),
                   frozenset(changed_constraints), progress)


def problem_changes(old: Problem, new: Problem) -> tuple[np.ndarray, frozenset[str]] | None:
    """What an edit changed between two builds of a problem on one target motion: the joints
    whose stiffness or lock changed and the names of the constraints that differ (or whose
    movers a lock change touches); None when the edit changed more than :func:`retransfer`
    can take (another motion, constraints added or removed)."""
    if old.motion is not new.motion or [c.name for c in old.constraints] != [c.name for c in new.constraints]:
        return None
    relocked = old.locked != new.locked
    joints = np.nonzero((old.stiffness != new.stiffness) | relocked)[0]
    names = frozenset(b.name for a, b in zip(old.constraints, new.constraints)
                      if not _same_constraint(a, b) or relocked[b.movers].any())
    return joints, names


def _same_constraint(a: Constraint, b: Constraint) -> bool:
    if type(a) is not type(b):
        return False
    va, vb = vars(a), vars(b)
    return va.keys() == vb.keys() and all(np.array_equal(va[k], vb[k]) for k in va)


def transfer(setup: Setup, solve_spec: Any, progress=None) -> SolveResult:
    """§5.3: solve the built problem."""
    return solve(setup.problem, solve_options(solve_spec), progress=progress)

