"""Foot placement: which joints are feet, when they touch the ground, and where to hold them.

The paper (Sections 5-6) keeps the target character's feet from sliding by adding foot placement
constraints "as just one more GBP" with positional constraints at sparse frames. The frames and
positions come from the target's *own* neutral motion: a foot is planted where, in that motion,
it is near its lowest height and barely moving horizontally (or, for clips animated in place,
where it is near its lowest height: there the planted feet slide back under a still body).

Conventions: ``pos_world [F, J, 3]`` world joint positions, Y up (``up_axis=1``) unless told;
``feet`` a list of joint indices; contacts ``[F, len(feet)]`` bool; spans ``(start, stop)`` with
``stop`` exclusive. Tolerances are fractions of the character's *size*: the extent of its pose
along the largest axis (:func:`pose_size`), so the same defaults work in centimetres or metres,
for a human or a fox.

Which joint is "the foot" of a leg: the one that touches the ground most. In a motion that is the
chain joint that is within a small distance of the ground on the most frames; in a rest pose the
lowest foot-named joint (or chain end), with ties going to the more distal joint. When the rest
pose cannot tell (rigs whose identity-rotation rest pose lies flat, like the Bandai BVH files,
where every bone points along X), the most distal foot-named joint of each leg is taken: toes
before ankles, which in walking clips are planted at least as long and sit lower.
"""

from __future__ import annotations

import re

import numpy as np
from scipy import ndimage

from .kinematics import positions, rest_positions
from .motion import Motion
from .skeleton import Skeleton

# -- name vocabulary -----------------------------------------------------------------------------
# Substrings (lower case); the short, ambiguous words are matched as whole tokens only.
_FOOT_WORDS = ("foot", "feet", "toe", "ankle", "paw", "hoof", "claw", "heel")
_LEG_WORDS = ("leg", "thigh", "knee", "shin", "calf", "femur", "tibia")
_ARM_WORDS = (
    "arm",
    "hand",
    "wrist",
    "finger",
    "thumb",
    "elbow",
    "shoulder",
    "clavicle",
    "collar",
    "palm",
)
_NEVER_WORDS = ("tail", "head", "neck", "jaw", "wing", "tongue", "hair", "horn", "spine", "mouth")
_NEVER_TOKENS = ("ear", "eye", "lip", "brow")
_LEFT, _RIGHT = (
    ("l", "left", "lft", "fl", "bl", "hl", "rl"),
    ("r", "right", "rt", "rgt", "fr", "br", "hr", "rr"),
)
_FRONT, _BACK = ("front", "fore"), ("back", "hind", "rear")
_FRONT_TOKENS, _BACK_TOKENS = ("fl", "fr"), ("bl", "br", "hl", "hr", "rl", "rr")

# -- tolerances (fractions of the character size) ------------------------------------------------
REST_GROUND_TOL = 0.10  # rest pose: a foot is within this of the lowest chain joint
REST_UPRIGHT = 0.30  # rest pose is usable when its vertical extent is at least this
LEG_DROP = 0.10  # an unnamed chain end is a foot only if its leg hangs down at least this much
SAME_LEG_DIST = 0.15  # two candidates closer than this (and not on opposite sides) share a leg
MOTION_GROUND_TOL = 0.07  # motion: "on the ground" when within this of the clip's ground
MOTION_MIN_FRACTION = 0.15  # ... for at least this fraction of the frames
HEIGHT_TOL = 0.03  # contacts: within this of the foot's own low height
SPEED_TOL = 0.15  # contacts: horizontal speed below this many sizes per second
SPEED_OF_SWING = 0.10  # ... or below this fraction of the foot's 95th-percentile speed
FAR_FROM_GROUND = 0.15  # a foot whose low is this far above the other feet's never touches down


def _tokens(name: str) -> list[str]:
    """Lower-case words of a joint name: CamelCase, separators and digits split."""
    name = re.sub(r"armature", " ", name, flags=re.IGNORECASE)
    parts = re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+", name)
    return [p.lower() for p in parts]


def _has(name: str, words: tuple[str, ...], tokens: tuple[str, ...] = ()) -> bool:
    low = re.sub(r"armature", " ", name.lower())
    return any(w in low for w in words) or any(t in tokens for t in _tokens(name))


def _side(name: str) -> tuple[str, str]:
    """``(left/right label, front/back label)`` from the name's tokens; "" when absent."""
    toks = _tokens(name)
    lr = "L" if any(t in _LEFT for t in toks) else "R" if any(t in _RIGHT for t in toks) else ""
    low = name.lower()
    if not lr:  # compact prefixes like "lhand" / "rfoot" or suffixes like "foot_l"
        m = re.match(r"^([lr])(?=foot|toe|ankle|paw|hoof|leg|heel)", low) or re.search(
            r"[._\-]([lr])$", low
        )
        lr = m.group(1).upper() if m else ""
    front = any(w in low for w in _FRONT) or any(t in _FRONT_TOKENS for t in toks)
    back = any(t in _BACK or t in _BACK_TOKENS for t in toks)
    fb = "F" if front and not back else "B" if back and not front else ""
    return lr, fb


def _chain_kind(skeleton: Skeleton, chain: list[int]) -> str:
    """ "never" (tail, head, wing...), "foot", "arm", "leg" or "other" from the chain's names."""
    names = [skeleton.names[j] for j in chain]
    if any(_has(n, _NEVER_WORDS, _NEVER_TOKENS) for n in names):
        return "never"
    if any(_has(n, _FOOT_WORDS) for n in names):
        return "foot"
    if any(_has(n, _ARM_WORDS) for n in names):
        return "arm"
    if any(_has(n, _LEG_WORDS) for n in names):
        return "leg"
    return "other"


def _carriers(skeleton: Skeleton) -> np.ndarray:
    """The root and its single-child descendants down to the first branching joint.

    Such "root carrier" joints (Bandai's ``joint_Root``, glTF ``_rootJoint``) often stay at the
    origin while the body walks away, so they are left out of sizes and ground heights.
    """
    out = [0]
    while len(skeleton.children[out[-1]]) == 1 and len(skeleton) > 2:
        out.append(skeleton.children[out[-1]][0])
    return np.array(out[:-1] if len(out) > 1 else [], dtype=np.int64)


SIZE_SAMPLE_FRAMES = 1024


def pose_size(pos_world: np.ndarray, skeleton: Skeleton | None = None) -> float:
    """The character's size: median over frames of its pose extent along the largest axis.

    ``pos_world [F, J, 3]`` (or ``[J, 3]``). Root carriers are skipped (with a skeleton: the
    single-child joints above the first branch; without: joint 0 when there are 3+ joints).
    Returns 1.0 for a degenerate pose.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    if pos.ndim == 2:
        pos = pos[None]
    pos = pos[:: max(1, len(pos) // SIZE_SAMPLE_FRAMES)]  # a median needs no more frames than this
    j = pos.shape[1]
    skip = (
        _carriers(skeleton)
        if skeleton is not None
        else np.array([0] if j >= 3 else [], dtype=np.int64)
    )
    keep = np.setdiff1d(np.arange(j), skip)
    if keep.size < 2:
        keep = np.arange(j)
    ext = np.ptp(pos[:, keep], axis=1).max(axis=-1)
    size = float(np.nanmedian(ext)) if ext.size else 0.0
    return size if size > 0 and np.isfinite(size) else 1.0


# -- which joints are feet -----------------------------------------------------------------------
def _pick_in_chain(
    skeleton: Skeleton, chain: list[int], height: np.ndarray | None, tie: float
) -> int:
    """The chain's foot joint: lowest of its foot-named joints and its end (ties: more distal)."""
    named = [j for j in chain if _has(skeleton.names[j], _FOOT_WORDS)]
    cands = sorted(set(named) | {chain[-1]}, key=chain.index)
    if height is None:
        return named[-1] if named else chain[-1]
    low = min(height[j] for j in cands)
    return [j for j in cands if height[j] <= low + tie][-1]


def _same_leg(
    skeleton: Skeleton,
    a: int,
    b: int,
    ref: np.ndarray | None,
    height: np.ndarray | None,
    size: float,
) -> bool:
    """Whether two candidate feet are on one leg (a split into toes, or an IK foot beside it).

    Never when their names say opposite sides (left/right or front/back). With a pose ``ref``
    they must lie within 15% of the size; then one side label in common suffices, otherwise
    they must split from a non-root joint at most 3 bones up that is itself near the ground.
    """
    (lra, fba), (lrb, fbb) = _side(skeleton.names[a]), _side(skeleton.names[b])
    if (lra and lrb and lra != lrb) or (fba and fbb and fba != fbb):
        return False
    if skeleton.common_ancestor(a, b) == 0:
        return False  # limbs that only meet at the root are different legs (a spider's eight)
    if ref is None:
        # No usable pose: only a split close below a common ancestor.
        ca = skeleton.common_ancestor(a, b)
        return ca != 0 and skeleton.distance(a, ca) <= 2 and skeleton.distance(b, ca) <= 2
    if np.linalg.norm(ref[a] - ref[b]) >= SAME_LEG_DIST * size:
        return False
    if lra and lra == lrb:
        return True
    ca = skeleton.common_ancestor(a, b)
    near = ca != 0 and skeleton.distance(a, ca) <= 3 and skeleton.distance(b, ca) <= 3
    if height is not None:
        near = near and height[ca] - min(height[a], height[b]) < SAME_LEG_DIST * size
    return bool(near)


def _one_per_leg(
    skeleton: Skeleton,
    cands: list[tuple[int, str]],
    ref: np.ndarray | None,
    height: np.ndarray | None,
    size: float,
    score: dict[int, float] | None = None,
) -> list[int]:
    """Merge candidates on one leg; keep a foot-named one, then the best scored / lowest."""
    groups: list[list[tuple[int, str]]] = []
    for c in cands:
        home = [
            g for g in groups if any(_same_leg(skeleton, c[0], o[0], ref, height, size) for o in g)
        ]
        merged = [c] + [x for g in home for x in g]
        groups = [g for g in groups if g not in home] + [merged]
    out = []
    for g in groups:
        joints = [j for j, _ in g]
        ca = joints[0]
        for j in joints[1:]:
            ca = skeleton.common_ancestor(ca, j)
        if (
            len(g) > 1
            and ca != 0
            and _has(skeleton.names[ca], _FOOT_WORDS)
            and all(skeleton.distance(j, ca) <= 3 for j in joints)
        ):
            out.append(ca)  # toes split below a named foot: hold the foot itself
            continue

        def rank(item: tuple[int, str]) -> tuple[float, float, float]:
            j, kind = item
            s = -score[j] if score is not None else 0.0
            h = height[j] if height is not None else -skeleton.depth[j]
            return (0.0 if kind == "foot" else 1.0, s, h)

        out.append(min(g, key=rank)[0])
    return sorted(set(out))


def _rest_is_upright(
    skeleton: Skeleton, chains: list[tuple[list[int], str]], h: np.ndarray, size: float
) -> bool:
    """Whether the rest pose stands: tall enough, and named legs (if any) hang down.

    Rigs whose bones all point along one axis at rest (identity rotations, like the Bandai
    files, or glTF nodes without their rest rotations) lie flat and say nothing about the ground.
    """
    body = np.setdiff1d(np.arange(len(skeleton)), _carriers(skeleton))
    if np.ptp(h[body]) < REST_UPRIGHT * size:
        return False
    legs = [c for c, k in chains if k == "foot"]
    if not legs:
        return True
    drops = [h[skeleton.parents[c[0]]] - h[_pick_in_chain(skeleton, c, None, 0.0)] for c in legs]
    return max(drops) >= LEG_DROP * size


def find_feet(skeleton: Skeleton, up_axis: int = 1) -> list[int]:
    """Candidate foot joints of any creature, one per leg, from names and the rest pose.

    Legs are :meth:`Skeleton.limb_chains` not named like tails, heads, necks or wings. When the
    rest pose stands upright (vertical extent >= 30% of its size, and some foot-named chain ends
    10% of the size below its attachment), a leg's foot is its lowest foot-named joint or chain
    end, accepted when within 10% of the size above the lowest chain joint; unnamed chains must
    also hang at least 10% below their highest ancestor. Arm-named chains count only when they
    reach the ground this way (a fox's front paws are rigged as hands). Otherwise (a flat rest
    pose) the most distal foot-named joint of every chain not named like an arm is taken.
    Returns sorted indices, [] if none.
    """
    if len(skeleton) < 2:
        return []
    rest = rest_positions(skeleton)
    size = pose_size(rest, skeleton)
    chains = [(c, _chain_kind(skeleton, c)) for c in skeleton.limb_chains()]
    chains = [(c, k) for c, k in chains if k != "never"]
    if not chains:
        return []
    h = rest[:, up_axis]
    in_chains = np.unique(np.concatenate([c for c, _ in chains]))
    if _rest_is_upright(skeleton, chains, h, size):
        ground = h[in_chains].min()
        found = []
        for chain, kind in chains:
            j = _pick_in_chain(skeleton, chain, h, 0.01 * size)
            if h[j] - ground > REST_GROUND_TOL * size:
                continue
            if kind in ("leg", "other"):
                drop = h[skeleton.chain_to_root(j)].max() - h[j]
                if drop < LEG_DROP * size:
                    continue
            found.append((j, kind))
        if found:
            return _one_per_leg(skeleton, found, rest, h, size)
    named = [(_pick_in_chain(skeleton, c, None, 0.0), k) for c, k in chains if k == "foot"]
    named = [(j, k) for j, k in named if not _has(skeleton.names[j], _ARM_WORDS)]
    return _one_per_leg(skeleton, named, None, None, size) if named else []


def find_feet_in_motion(motion: Motion, up_axis: int = 1, pos_world: np.ndarray | None = None) -> list[int]:
    """Foot joints found from how the motion touches the ground, one per leg.

    The clip's ground is the 1st percentile over frames of the lowest limb-chain joint. For each
    limb chain (tails, heads, necks, wings excluded by name), the joint within 7% of the size of
    the ground on the most frames is that leg's foot, kept if that is at least 15% of the frames
    (unnamed chains must also hang 10% of the size below their highest ancestor, on median).
    Falls back to :func:`find_feet` when nothing in the clip touches the ground.
    """
    sk = motion.skeleton
    chains = [(c, _chain_kind(sk, c)) for c in sk.limb_chains()]
    chains = [(c, k) for c, k in chains if k != "never"]
    if not chains or len(sk) < 2:
        return find_feet(sk, up_axis)
    pos = positions(motion) if pos_world is None else pos_world
    size = pose_size(pos, sk)
    h = pos[:, :, up_axis]
    in_chains = np.unique(np.concatenate([c for c, _ in chains]))
    ground = float(np.percentile(h[:, in_chains].min(axis=1), 1.0))
    near = (h - ground) <= MOTION_GROUND_TOL * size
    frac = near.mean(axis=0)
    h_med = np.median(h, axis=0)
    found: list[tuple[int, str]] = []
    for chain, kind in chains:
        # Most frames on the ground; ties to the lower (median) joint.
        j = min(chain, key=lambda k: (-round(float(frac[k]), 3), h_med[k]))
        if frac[j] < MOTION_MIN_FRACTION:
            continue
        if kind in ("leg", "other"):
            drop = np.median(h[:, sk.chain_to_root(j)].max(axis=1) - h[:, j])
            if drop < LEG_DROP * size:
                continue
        found.append((j, kind))
    if not found:
        return find_feet(sk, up_axis)
    ref = np.median(pos, axis=0)
    return _one_per_leg(sk, found, ref, h_med, size, score={j: float(frac[j]) for j, _ in found})


# -- when feet are planted -----------------------------------------------------------------------
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) stops of the True runs of a 1-D bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]


def _fill(n: int, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Bool [n], True on every ``[start, stop)`` interval (no loop)."""
    acc = np.zeros(n + 1, dtype=np.int64)
    np.add.at(acc, starts, 1)
    np.add.at(acc, stops, -1)
    return np.cumsum(acc[:n]) > 0


def clean_spans(mask: np.ndarray, max_gap: int, min_span: int) -> np.ndarray:
    """Close gaps of at most ``max_gap`` frames between contacts, then drop spans shorter than
    ``min_span`` frames (a morphological close then open on a 1-D bool array)."""
    mask = np.asarray(mask, dtype=bool)
    n = mask.size
    starts, stops = _runs(mask)
    if starts.size > 1 and max_gap > 0:
        gap = starts[1:] - stops[:-1]
        small = gap <= max_gap
        mask = mask | _fill(n, stops[:-1][small], starts[1:][small])
        starts, stops = _runs(mask)
    long = (stops - starts) >= min_span
    return _fill(n, starts[long], stops[long])


def is_in_place(
    pos_world: np.ndarray, feet: list[int], up_axis: int = 1, *, size: float | None = None
) -> bool:
    """Whether a clip walks in place: its feet sweep the ground but the body does not travel.

    True when the feet's horizontal range (median over feet) is over 5% of the size and the
    body's centroid (joint 0 left out, as it may be a carrier left at the origin) travels less
    than half of it.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    feet = [int(f) for f in feet]
    if not feet or pos.shape[0] < 2:
        return False
    size = pose_size(pos) if size is None else float(size)
    horiz = [a for a in range(3) if a != up_axis]
    body = pos[:, 1:] if pos.shape[1] >= 3 else pos
    travel = np.linalg.norm(np.ptp(body.mean(axis=1)[:, horiz], axis=0))
    sweep = np.median(np.linalg.norm(np.ptp(pos[:, feet][..., horiz], axis=0), axis=-1))
    return bool(sweep > 0.05 * size and travel < 0.5 * sweep)


def detect_contacts(
    pos_world: np.ndarray,
    feet: list[int],
    fps: float,
    up_axis: int = 1,
    height_tol: float | None = None,
    speed_tol: float | None = None,
    *,
    size: float | None = None,
    min_span: int | None = None,
    max_gap: int | None = None,
    adaptive_speed: bool | None = None,
    in_place: bool | None = None,
) -> np.ndarray:
    """``[F, len(feet)]`` bool: each foot planted on the ground.

    A foot is in contact when it is within ``height_tol`` of its own low height (the 2nd
    percentile of its height over the clip, robust to a stray low sample) and its horizontal
    speed is below ``speed_tol``. Defaults: ``height_tol`` = 3% of ``size``, ``speed_tol`` = 15%
    of ``size`` per second, ``size`` = :func:`pose_size` of ``pos_world``. With the default
    ``speed_tol`` (or ``adaptive_speed=True``) each foot may also move at up to 10% of its own
    95th-percentile speed: running feet plant for a few frames and still creep 20-40 cm/s in
    mocap, which a fixed threshold misses. Heights and speeds are measured on positions smoothed
    by a Gaussian of 1/30 s, so mocap noise does not flicker.
    Then gaps of up to ``max_gap`` frames (default 2 at 30 fps, 0.067 s) are closed and spans
    shorter than ``min_span`` (default 3 at 30 fps, 0.1 s) dropped. A foot whose low height is
    15% of the size above the lowest foot's never touches down (it is lifted all clip long).

    Clips animated in place (game loops: the body stays put while the planted feet slide back
    under it, see :func:`is_in_place`; ``in_place=None`` decides automatically) are judged on
    height alone, since their planted feet move.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    n_frames = pos.shape[0]
    feet = [int(f) for f in feet]
    out = np.zeros((n_frames, len(feet)), dtype=bool)
    if not feet or n_frames == 0:
        return out
    size = pose_size(pos) if size is None else float(size)
    height_tol = HEIGHT_TOL * size if height_tol is None else float(height_tol)
    if adaptive_speed is None:
        adaptive_speed = speed_tol is None
    speed_tol = SPEED_TOL * size if speed_tol is None else float(speed_tol)
    min_span = max(3, round(0.1 * fps)) if min_span is None else int(min_span)
    max_gap = max(2, round(0.067 * fps)) if max_gap is None else int(max_gap)
    p = pos[:, feet]  # [F, nf, 3]
    sigma = fps / 30.0
    if n_frames > 3 and sigma > 0:
        p = ndimage.gaussian_filter1d(p, sigma=sigma, axis=0, mode="nearest")
    horiz = [a for a in range(3) if a != up_axis]
    h = p[..., up_axis]
    low = np.percentile(h, 2.0, axis=0)  # [nf]
    if n_frames > 1:
        speed = np.linalg.norm(np.gradient(p[..., horiz], axis=0), axis=-1) * fps
    else:
        speed = np.zeros_like(h)
    if adaptive_speed:
        # Fast motions (runs) plant feet less cleanly: allow 10% of the foot's fast speed.
        limit = np.maximum(speed_tol, SPEED_OF_SWING * np.percentile(speed, 95.0, axis=0))
    else:
        limit = np.full(len(feet), speed_tol)
    if in_place is None:
        in_place = is_in_place(pos, feet, up_axis, size=size)
    raw = h - low <= height_tol
    if not in_place:
        raw &= speed <= limit[None, :]
    raw &= (low - low.min() <= FAR_FROM_GROUND * size)[None, :]
    for k in range(len(feet)):
        out[:, k] = clean_spans(raw[:, k], max_gap, min_span)
    return out


def contact_spans(contacts: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` frame spans (stop exclusive) of a ``[F]`` bool contact track."""
    c = np.asarray(contacts, dtype=bool)
    if c.ndim != 1:
        raise ValueError(f"contact_spans takes one foot's [F] track, got shape {c.shape}")
    starts, stops = _runs(c)
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def contact_targets(
    pos_world: np.ndarray,
    feet: list[int],
    contacts: np.ndarray,
    up_axis: int = 1,
    *,
    hold_horizontal: bool = True,
) -> np.ndarray:
    """``[F, len(feet), 3]``: where the solver holds each foot; NaN outside contact.

    Within each contact span the foot is held at one planted position: the per-coordinate median
    of its positions over the span (robust to the span's first and last frames, where the foot
    is still settling or already lifting). With ``hold_horizontal=False`` only the height is
    held (at the span's median) and the horizontal coordinates follow the original motion, for
    clips animated in place whose planted feet slide back under the body.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    c = np.asarray(contacts, dtype=bool)
    feet = [int(f) for f in feet]
    if c.shape != (pos.shape[0], len(feet)):
        raise ValueError(f"contacts must be [{pos.shape[0]}, {len(feet)}], got {c.shape}")
    out = np.full((pos.shape[0], len(feet), 3), np.nan)
    for k, f in enumerate(feet):
        labels, n = ndimage.label(c[:, k])
        if n == 0:
            continue
        idx = np.arange(1, n + 1)
        med = np.stack(
            [np.atleast_1d(ndimage.median(pos[:, f, a], labels, idx)) for a in range(3)], axis=-1
        )
        inside = labels > 0
        held = med[labels[inside] - 1]
        if not hold_horizontal:
            horiz = [a for a in range(3) if a != up_axis]
            held[:, horiz] = pos[inside, f][:, horiz]
        out[inside, k] = held
    return out
