"""``stylegraft suggest``: propose groups of body parts (GBPs) and a mapping for two skeletons.

The paper needed 5-10 minutes of manual setup per character (§6): selecting joints, grouping
them and matching groups. This module makes a working first project in one step, as pure
functions on skeletons (plus a rest pose or a motion for geometry); no file I/O.

Roles (:func:`body_roles`)
    Joint names are split into lower-case tokens (camelCase, ``_``, ``.``, ``:``, digits) and each
    token is looked up in a small vocabulary (head/skull, neck, jaw/tongue/eye/horn..., arm/
    shoulder/clavicle/forearm/elbow, hand/wrist, finger/thumb, wing, leg/thigh/knee/shin/calf/hip,
    foot/ankle/paw/hoof, toe/ball, tail, spine/chest/pelvis/hips/torso/body); the most specific
    word wins (``Wing_L_Finger1_1`` is a finger, ``Leg_FL_Toe1_1`` a toe). Sides come from tokens
    (``L``/``Left``/``lhand``/``FL``...) or, failing that, from the pose (+X is the character's
    left when it faces +Z, Y up).

    The body is then read from the tree: starting at the *body root* (the first animated joint,
    past carrier joints like Bandai's ``joint_Root``), leaf chains that are *tiny* — named only
    with finger/toe/face words, or unnamed and one joint long or shorter than 10% of the body's
    size — are pruned repeatedly, so a foot with toes becomes the end of its leg and a hand with
    fingers the end of its arm (never everything: what is left last stays). Each remaining leaf
    chain is a limb. Named limbs take their name's kind; in an upright pose an arm-named chain
    that reaches the ground is a leg. Unnamed chains (``joint_12``) are read from the pose:
    chains ending at the ground that hang from higher up are legs; the midline chain ending
    highest/most forward is the head (other upward chains on the same joint are more heads); the
    midline chain pointing backward is the tail; lateral chains attached near the midline and
    above the ground are arms. A limbless body whose longest chain has 8+ joints and a third of
    the skeleton is a snake-like ``body``. The torso runs from the body root to the joint the
    head(s) hang from (or, without a head, the arms); a spider whose head sits on the root has
    none (the paper's Fig. 5). A head role is its neck and head joints only (trailing jaw
    joints and leading spine joints are left out); its group adds the joint it hangs from as the
    base of the representative vector, like the paper's Bandai head ``[Chest, Neck, Head]``. A
    lone head joint on the root (the spider) also takes one child as the lead: the solver holds
    the root, so only a vector into the head's children can show the head turning.

Groups (:func:`suggest_groups`)
    Source: ``head`` [position], ``arm_L``/``arm_R`` [position, amplitude], ``torso`` [position]
    (plus wings, tail, body when a non-human source has them). Target: heads, arms and wings
    (the main chain, shoulder to hand/wrist, no wing fingers), ``tail`` (all tail joints),
    ``body`` for a snake, and ``torso`` only on an upright biped (its spine is vertical, like the
    source's), where the paper maps "the sway of the shoulders". Legs are reported but not
    grouped: foot contacts keep them (``target.feet: auto``). ``base``/``lead`` are written only
    where the automatic representative vector (the furthest pair, base nearer the root) would
    differ from the chain's first and last joint. Every group is a tree path (each joint the
    child of the one before) whose vector has length, so :func:`stylegraft.groups.make_group`
    accepts it; a zero-length vector (a chain ending where it starts) moves its lead up the chain.

Mapping (:func:`suggest_mapping`) and why these modes
    * head -> every target head, ``replace``: the head's posture (held low when sad) *is* the
      style; extra heads get phases 0, 0.2, 0.4 s... so they do not move as one (identical heads
      looked unnatural in the paper's study).
    * arm_L -> arm_L, arm_R -> arm_R, ``replace``, no mirror (same side); a target side the
      source lacks is driven by the other arm mirrored.
    * arm -> wing on the same side, ``delta``: a wing's own content is a large flap that a human
      arm swing does not have; ``replace`` would swap the flap for an arm swing, while ``delta``
      adds only the stylized-minus-neutral rotation (the sad arms' droop) to the flap, and the
      arms' amplitude feature shrinks the flap's range (the paper's sad dragon: smaller range,
      offset further down). A target with arms and wings gets both mappings.
    * torso -> tail, ``delta``: the tail keeps its own counter-sway and gets the torso's style
      rotation (a drunk's side lean becomes a tail swing) on top; without a source torso the
      left arm drives the tail the same way.
    * torso -> snake ``body`` and torso -> an upright target's ``torso``, ``replace``: these are
      the target's main axis, like the source's, and the paper's drunk snake shows the source's
      sway "strongly". Little of the snake's own slither is lost: it is a wave along the chain,
      and the one representative vector (first to last joint) swings only about ±7° with it.
    A snake gets only the body mapping (the paper used one group on each).

A limbless target gets ``timing: {mode: scale}`` and ``feet: none``: it has no steps for DTW to
match and no feet to hold.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from pathlib import Path
from typing import Literal

import numpy as np

from . import quat
from .errors import SkeletonError, SolveError
from .groups import body_root, forward_axis, heading_rotation, to_heading
from .kinematics import forward_arrays, rest_positions
from .motion import Motion
from .project import GroupSpec, MappingSpec, Project, SourceSpec, TargetSpec, TimingSpec
from .skeleton import Skeleton

__all__ = [
    "HEAD_PHASE_STEP_S",
    "Suggestion",
    "body_roles",
    "suggest",
    "suggest_groups",
    "suggest_mapping",
    "suggest_project",
]

HEAD_PHASE_STEP_S = 0.2  # time shift between the extra heads driven by one source head
TINY_FRACTION = 0.10  # an unnamed leaf chain shorter than this fraction of the size is a finger/toe
GROUND_FRACTION = 0.10  # a leg ends within this fraction of the size above the ground ...
DROP_FRACTION = 0.10  # ... and hangs this much below its highest ancestor
MIDLINE_FRACTION = 0.15  # heads, tails and arm attachments lie within this of the midline
SIDE_FRACTION = 0.03  # a chain this far off the midline has a side
UPRIGHT_FRACTION = 0.30  # a pose is upright when its vertical extent is this much of its size
BODY_MIN_JOINTS = 8  # a snake-like body chain has at least this many joints ...
BODY_MIN_SHARE = 1.0 / 3.0  # ... and this share of the skeleton

Side = Literal["source", "target"]

# -- name vocabulary ------------------------------------------------------------------------------
_WORDS = {
    "head": "head skull cranium",
    "neck": "neck cervical",
    "headpart": "jaw tongue eye eyes eyelid eyeball ear ears horn nose lip lips brow eyebrow teeth "
    "tooth fang mouth beak hair chin cheek mandible antenna crest mane",
    "arm": "arm arms shoulder clavicle collar collarbone scapula upperarm forearm lowerarm elbow "
    "humerus bicep",
    "hand": "hand wrist palm",
    "finger": "finger thumb index middle ring pinky pinkie digit claw nail knuckle",
    "wing": "wing wings",
    "leg": "leg legs thigh knee shin calf femur tibia fibula hip upleg coxa hock haunch",
    "foot": "foot feet ankle paw hoof heel tarsus metatarsus",
    "toe": "toe toes ball phalanx",
    "tail": "tail",
    "torso": "spine chest torso pelvis hips body abdomen belly waist thorax back cog lumbar "
    "thoracic ribs sternum",
}
_VOCAB: dict[str, str] = {w: cat for cat, words in _WORDS.items() for w in words.split()}
# Matched as whole tokens only (elsewhere a word inside a token counts: "upperarm", "lhand").
_EXACT_ONLY = {w for w in _WORDS["headpart"].split() if len(w) <= 4} - {"jaw", "horn", "fang"}
_EXACT_ONLY |= {"ring", "back", "ball", "hip", "cog", "nail", "index", "middle", "digit", "body"}
_MINOR = {"finger", "toe", "headpart"}
_CARRIER = "root armature reference world scene master origin trajectory ground"
_CARRIER_WORDS = set(_CARRIER.split())
_LEFT = {"l", "left", "lft", "lt"}
_RIGHT = {"r", "right", "rgt", "rt"}
_FRONT_TOKENS = {"front", "fore", "fl", "fr"}
_BACK_TOKENS = {"hind", "rear", "bl", "br", "hl", "hr", "rl", "rr"}

_ROLE_ORDER = ("torso", "head", "arm", "wing", "tail", "body", "leg")


def _tokens(name: str) -> list[str]:
    """Lower-case words of a joint name: separators, digits and camelCase split."""
    name = re.sub(r"armature|mixamorig", " ", name, flags=re.IGNORECASE)
    out: list[str] = []
    for part in re.split(r"[^A-Za-z]+", name):
        out += [t.lower() for t in re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+", part)]
    return out


def _token_category(tok: str) -> str | None:
    if tok in _VOCAB:
        return _VOCAB[tok]
    best: tuple[str, str] | None = None
    for word, cat in _VOCAB.items():
        if word in _EXACT_ONLY or len(word) < 3 or word not in tok:
            continue
        if best is None or len(word) > len(best[0]):
            best = (word, cat)
    return best[1] if best else None


def _token_side(tok: str) -> str:
    if tok in _LEFT or tok in ("fl", "bl", "hl", "rl") or tok.startswith("left"):
        return "L"
    if tok in _RIGHT or tok in ("fr", "br", "hr", "rr") or tok.startswith("right"):
        return "R"
    if len(tok) > 2 and tok[0] in "lr" and tok[1:] in _VOCAB and tok not in _VOCAB:
        return tok[0].upper()  # compact "lhand", "rfoot"
    return ""


@dataclass(frozen=True)
class _Name:
    """What a joint's name says: its categories, side and front/back."""

    cats: frozenset[str]
    side: str  # "L", "R" or ""
    fb: str  # "F", "B" or ""

    @property
    def minor(self) -> bool:
        return bool(self.cats & _MINOR)

    @property
    def major(self) -> frozenset[str]:
        return frozenset() if self.minor else self.cats


def _read_name(name: str) -> _Name:
    toks = _tokens(name)
    cats = frozenset(c for c in (_token_category(t) for t in toks) if c)
    sides = {s for s in (_token_side(t) for t in toks) if s}
    front = any(t in _FRONT_TOKENS for t in toks)
    back = any(t in _BACK_TOKENS for t in toks)
    return _Name(
        cats,
        sides.pop() if len(sides) == 1 else "",
        "F" if front and not back else "B" if back and not front else "",
    )


def _is_carrier_name(name: str) -> bool:
    return any(t in _CARRIER_WORDS for t in _tokens(name))


# -- the analysis -------------------------------------------------------------------------------
@dataclass
class _Limb:
    joints: list[int]  # the role's joints, root side first
    kind: str  # head, arm, wing, leg, tail, body, torso
    side: str = ""
    fb: str = ""
    base: int | None = None  # the joint the limb hangs from (heads: the RV base)


@dataclass
class _Analysis:
    skeleton: Skeleton
    root: int
    pose: np.ndarray  # [J, 3] body frame: Y up, +Z forward, +X left, root at the origin
    size: float
    upright: bool
    geometric: bool  # the pose can tell front/back and sides
    roles: dict[str, _Limb] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @cached_property
    def rest(self) -> np.ndarray:
        return rest_positions(self.skeleton)

    @cached_property
    def rest_height(self) -> float:
        ext = float(np.ptp(self.rest, axis=0).max()) if len(self.rest) > 1 else 0.0
        return ext if ext > 0 else 1.0  # as Skeleton.height(), which make_group measures with


def _find_root(sk: Skeleton, motion: Motion | None) -> int:
    r = body_root(motion) if motion is not None else 0
    while len(sk.children[r]) == 1 and _is_carrier_name(sk.names[r]):
        r = sk.children[r][0]
    return int(r)


def _reference_pose(sk: Skeleton, motion: Motion | None, root: int) -> tuple[np.ndarray, bool]:
    """The pose to read geometry from: a motion's median pose (root-relative, facing +Z) or rest."""
    if motion is None:
        rest = rest_positions(sk)
        return rest - rest[root], False
    n = motion.num_frames
    idx = np.unique(np.linspace(0, n - 1, min(n, 120)).round().astype(int))
    rot_w, pos_w = forward_arrays(sk, motion.rot_local[idx], motion.translations_local()[idx])
    heading = heading_rotation(rot_w[:, root])
    fwd = forward_axis(pos_w, heading, root) if len(idx) > 1 else np.array([0.0, 0.0, 1.0])
    rel = to_heading(heading[:, None], pos_w - pos_w[:, root : root + 1])
    yaw = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), -np.arctan2(fwd[0], fwd[2]))
    return np.median(quat.rotate(yaw, rel), axis=0), True


def _pose_size(pose: np.ndarray, joints: np.ndarray) -> float:
    ext = float(np.ptp(pose[joints], axis=0).max()) if len(joints) > 1 else 0.0
    return ext if ext > 0 and np.isfinite(ext) else 1.0


def _chains(sk: Skeleton, alive: np.ndarray, root: int) -> list[list[int]]:
    """Leaf chains of the alive tree below ``root``: from after a branch point down to a leaf."""
    n_alive = np.zeros(len(sk), dtype=int)
    for j in np.nonzero(alive)[0]:
        if j != root:
            n_alive[sk.parents[j]] += 1
    out = []
    for j in np.nonzero(alive)[0]:
        if j == root or n_alive[j]:
            continue
        chain = [int(j)]
        p = int(sk.parents[j])
        while p != root and n_alive[p] == 1:
            chain.append(p)
            p = int(sk.parents[p])
        out.append(chain[::-1])
    return out


def _chain_length(sk: Skeleton, chain: list[int], is_leaf: bool) -> float:
    length = float(sum(np.linalg.norm(sk.offsets[j]) for j in chain))
    if is_leaf:
        ends = sk.end_site_offsets[sk.end_site_parents == chain[-1]]
        if len(ends):
            length += float(np.linalg.norm(ends, axis=1).max())
    return length


def _chain_kind(names: list[_Name]) -> str | None:
    """``tiny`` (only finger/toe/face words), a kind from the names, or None if they say nothing."""
    if all(n.minor for n in names):
        return "tiny"
    u: set[str] = set().union(*(n.major for n in names))
    if "wing" in u:
        return "wing"
    if "tail" in u and not u & {"head", "neck"}:
        return "tail"
    if u & {"head", "neck"}:
        return "head"
    if u & {"leg", "foot"}:
        return "leg"
    if u & {"arm", "hand"}:
        return "arm"
    if "torso" in u:
        return "torso"
    return None


def _analyze(sk: Skeleton, motion: Motion | None = None) -> _Analysis:
    if motion is not None and tuple(motion.skeleton.names) != tuple(sk.names):
        raise SkeletonError(
            "the motion's skeleton does not match the skeleton given for suggestions"
        )
    root = _find_root(sk, motion)
    pose, from_motion = _reference_pose(sk, motion, root)
    inside = sk.subtree(root)
    size = _pose_size(pose, inside)
    upright = bool(np.ptp(pose[inside, 1]) >= UPRIGHT_FRACTION * size) if len(inside) > 1 else False
    an = _Analysis(sk, root, pose, size, upright, upright or from_motion)
    if len(inside) < 2:
        return an
    names = [_read_name(n) for n in sk.names]

    # Prune tiny leaf chains (fingers, toes, jaws, eyes) until the limbs end where they should.
    alive = np.zeros(len(sk), dtype=bool)
    alive[inside] = True
    merged: set[int] = set()  # joints that lost pruned branches: a hand, a foot, a head
    for _ in range(len(sk)):
        chains = _chains(sk, alive, root)
        tiny = []
        for c in chains:
            kind = _chain_kind([names[j] for j in c])
            short = (
                len(c) <= 1 or _chain_length(sk, c, not sk.children[c[-1]]) < TINY_FRACTION * size
            )
            if kind == "tiny" or (kind is None and short):
                tiny.append(c)
        if not tiny or len(tiny) == len(chains):
            break
        for c in tiny:
            alive[c] = False
            merged.add(int(sk.parents[c[0]]))
    chains = _chains(sk, alive, root)
    kinds: list[str | None] = [_chain_kind([names[j] for j in c]) for c in chains]

    ground = float(pose[inside, 1].min())

    def reaches_ground(c: list[int]) -> bool:
        end = c[-1]
        low = pose[end, 1] - ground <= GROUND_FRACTION * size
        drop = pose[sk.chain_to_root(end), 1].max() - pose[end, 1] >= DROP_FRACTION * size
        return bool(low and drop)

    # Legs: named ones, arm-named or unnamed chains that stand on the ground (upright poses only).
    named_kinds = list(kinds)
    for i, c in enumerate(chains):
        if kinds[i] in (None, "arm") and an.upright and reaches_ground(c):
            kinds[i] = "leg"

    limbs: list[_Limb] = []
    used: set[int] = set()

    def side_of(c: list[int]) -> str:
        votes = [names[j].side for j in c if names[j].side]
        if votes:
            return max(set(votes), key=votes.count)
        if an.geometric:
            x = float(pose[c, 0].mean())
            if abs(x) >= SIDE_FRACTION * size:
                return "L" if x > 0 else "R"
        return ""

    def fb_of(c: list[int]) -> str:
        votes = [names[j].fb for j in c if names[j].fb]
        return max(set(votes), key=votes.count) if votes else ""

    def add(i: int, kind: str, joints: list[int] | None = None) -> None:
        c = chains[i]
        if joints is None:  # read from the pose: the limb ends where its fingers or toes were
            cut = next((k for k, j in enumerate(c) if j in merged), len(c) - 1)
            joints = c[: cut + 1]
        js = joints
        limbs.append(_Limb(js, kind, side_of(c), fb_of(c), int(sk.parents[js[0]])))
        used.add(i)

    def trim_tail_minor(c: list[int]) -> list[int]:
        k = len(c)
        while k > 1 and names[c[k - 1]].minor:
            k -= 1
        return c[:k]

    for i, c in enumerate(chains):
        if kinds[i] == "leg":
            add(i, "leg", c if named_kinds[i] is not None else None)
    has_limbs = any(k in ("leg", "arm", "wing") for k in kinds)

    # A snake: no limbs and one long chain carrying most of the body.
    if not has_limbs:
        cands = [i for i, k in enumerate(kinds) if k != "head"]
        if cands:
            i = max(cands, key=lambda k: len(chains[k]))
            if len(chains[i]) >= BODY_MIN_JOINTS and len(chains[i]) + 1 >= BODY_MIN_SHARE * len(
                inside
            ):
                limbs.append(_Limb([root] + chains[i], "body", "", "", None))
                used.add(i)

    # Heads: named neck/head chains (neck and head joints only), else the pose's best candidate.
    for i, c in enumerate(chains):
        if kinds[i] != "head":
            continue
        nh = [k for k, j in enumerate(c) if names[j].major & {"head", "neck"}]
        heads = [k for k in nh if "head" in names[c[k]].major]
        last = heads[-1] if heads else nh[-1]
        add(i, "head", c[nh[0] : last + 1])
    if not any(lb.kind == "head" for lb in limbs) and an.geometric:
        free = [i for i, k in enumerate(kinds) if k is None and i not in used]

        def direction(c: list[int]) -> np.ndarray:
            return pose[c[-1]] - pose[sk.parents[c[0]]]

        mid = [
            i
            for i in free
            if abs(pose[chains[i][-1], 0]) <= MIDLINE_FRACTION * size
            and direction(chains[i])[2] >= -0.3 * np.linalg.norm(direction(chains[i]))
            and (pose[chains[i][-1], 1] > 0 or pose[chains[i][-1], 2] > 0)
        ]
        if mid:
            best = max(mid, key=lambda i: pose[chains[i][-1], 1] + pose[chains[i][-1], 2])
            add(best, "head")
            attach = sk.parents[chains[best][0]]
            length = _chain_length(sk, chains[best], False)
            for i in free:
                d = direction(chains[i])
                if (
                    i != best
                    and sk.parents[chains[i][0]] == attach
                    and d[1] >= 0.6 * np.linalg.norm(d)
                    and _chain_length(sk, chains[i], False) >= 0.5 * length
                ):
                    add(i, "head")
            an.notes.append("the head was found from the pose (no head or neck in the joint names)")

    # Tails: named, else the midline chain pointing backward.
    for i, c in enumerate(chains):
        if kinds[i] == "tail" and i not in used:
            add(i, "tail", trim_tail_minor(c))
    if not any(lb.kind in ("tail", "body") for lb in limbs) and an.geometric:
        back = []
        for i, c in enumerate(chains):
            if kinds[i] is not None or i in used:
                continue
            d = pose[c[-1]] - pose[sk.parents[c[0]]]
            if abs(pose[c[-1], 0]) <= MIDLINE_FRACTION * size and d[2] < -0.5 * np.linalg.norm(d):
                back.append(i)
        if back:
            add(max(back, key=lambda i: _chain_length(sk, chains[i], False)), "tail")
            an.notes.append("the tail was found from the pose (no tail in the joint names)")

    # Arms and wings: named, else lateral chains attached near the midline above the ground.
    for i, c in enumerate(chains):
        if kinds[i] in ("arm", "wing") and i not in used:
            add(i, kinds[i], trim_tail_minor(c))
    if an.geometric:
        for i, c in enumerate(chains):
            if kinds[i] is not None or i in used:
                continue
            attach = pose[sk.parents[c[0]]]
            side = side_of(c)
            if (
                side
                and abs(attach[0]) <= MIDLINE_FRACTION * size
                and pose[c[-1], 1] - ground > GROUND_FRACTION * size
            ):
                add(i, "arm")
                an.notes.append(
                    f"the arm ending at {sk.names[limbs[-1].joints[-1]]!r} was found from the pose"
                )

    # The torso: body root to the joint the heads (or else the arms) hang from.
    anchors = [lb.base for lb in limbs if lb.kind == "head" and lb.base is not None]
    if not anchors:
        anchors = [lb.base for lb in limbs if lb.kind in ("arm", "wing") and lb.base is not None]
    if anchors and not any(lb.kind == "body" for lb in limbs):
        chest = anchors[0]
        for a in anchors[1:]:
            chest = sk.common_ancestor(chest, a)
        if chest != root and sk.is_ancestor(root, chest):
            limbs.append(_Limb(sk.path(root, chest), "torso"))
    an.roles = _name_roles(limbs, pose, size)
    return an


def _name_roles(limbs: list[_Limb], pose: np.ndarray, size: float) -> dict[str, _Limb]:
    """Role names: head, head_2; arm_L, arm_L_2; leg_L / leg_FL / leg_L1; tail, torso, body."""
    out: dict[str, _Limb] = {}

    def mean(lb: _Limb, axis: int) -> float:
        return float(pose[lb.joints, axis].mean())

    for kind in _ROLE_ORDER:
        group = [lb for lb in limbs if lb.kind == kind]
        if not group:
            continue
        if kind in ("torso", "body", "tail"):
            for k, lb in enumerate(group):
                out[kind if k == 0 else f"{kind}_{k + 1}"] = lb
        elif kind == "head":
            # Middle head first, then left before right, then the higher one.
            group.sort(
                key=lambda lb: (
                    round(abs(mean(lb, 0)) / (0.05 * size)),
                    {"L": 0, "R": 1}.get(lb.side, 2),
                    -pose[lb.joints[-1], 1],
                )
            )
            for k, lb in enumerate(group):
                out["head" if k == 0 else f"head_{k + 1}"] = lb
        else:
            for side in ("L", "R", ""):
                same = [lb for lb in group if lb.side == side]
                stem = f"{kind}_{side}" if side else kind
                if kind == "leg":
                    same.sort(key=lambda lb: ({"F": 0, "": 1, "B": 2}[lb.fb], -mean(lb, 2)))
                    if len(same) == 2 and side:
                        out[f"leg_F{side}"], out[f"leg_B{side}"] = same
                        continue
                    if len(same) > 2:
                        for k, lb in enumerate(same):
                            out[f"{stem}{k + 1}"] = lb
                        continue
                else:
                    same.sort(key=lambda lb: -mean(lb, 1))
                for k, lb in enumerate(same):
                    out[stem if k == 0 else f"{stem}_{k + 1}"] = lb
    return out


# -- public API ---------------------------------------------------------------------------------
def body_roles(skeleton: Skeleton, motion: Motion | None = None) -> dict[str, list[int]]:
    """The body parts by role: ``head``/``head_2``..., ``arm_L``/``arm_R``, ``wing_*``, ``leg_*``,
    ``tail``, ``torso``, ``body``; each a list of joint indices, root side first.

    ``motion`` (of this skeleton) gives the geometry from its median pose; without it the rest
    pose is used. A head role is its neck and head joints (the joint it hangs from is not in it).
    """
    return {name: list(lb.joints) for name, lb in _analyze(skeleton, motion).roles.items()}


_SOURCE_FEATURES = {
    "head": ["position"],
    "arm": ["position", "amplitude"],
    "wing": ["position", "amplitude"],
    "torso": ["position"],
    "tail": ["position"],
    "body": ["position"],
}
_TARGET_FEATURES = _SOURCE_FEATURES


def _group_spec(
    an: _Analysis, name: str, joints: list[int], features: list[str]
) -> GroupSpec | None:
    """A group on a tree path ``joints`` (each joint the child of the one before).

    On a path the automatic representative vector is the first and last joint, so ``base`` and
    ``lead`` are written only when the last joint sits where the first does (a zero-length
    vector) and the lead has to move up the chain. None if every joint sits at the base.
    """
    sk = an.skeleton
    assert all(sk.parents[b] == a for a, b in pairwise(joints)), "suggested groups are tree paths"
    rest = an.rest
    tol = 1e-6 * an.rest_height
    base = joints[0]
    leads = [j for j in reversed(joints[1:]) if np.linalg.norm(rest[j] - rest[base]) >= tol]
    if not leads:
        an.notes.append(f"no group {name!r}: its joints all sit at one place")
        return None
    lead = leads[0]
    explicit = lead != joints[-1]
    if explicit:
        an.notes.append(
            f"group {name!r}: lead {sk.names[lead]!r} (the chain's end sits at its base)"
        )
    return GroupSpec(
        joints=[sk.names[j] for j in joints],
        features=features,
        base=sk.names[base] if explicit else None,
        lead=sk.names[lead] if explicit else None,
    )


def _groups_of(an: _Analysis, side: Side) -> dict[str, GroupSpec]:
    out: dict[str, GroupSpec] = {}
    roles = an.roles
    n_legs = sum(1 for lb in roles.values() if lb.kind == "leg")
    snake = any(lb.kind == "body" for lb in roles.values())
    for name, lb in roles.items():
        kind = lb.kind
        if kind == "leg":
            continue
        if side == "target":
            if snake and kind != "body":
                continue  # the paper's drunk snake: one group on the body
            if kind == "torso" and not _upright_torso(an, lb, n_legs):
                continue
        joints = list(lb.joints)
        if kind == "head":
            if lb.base is None or lb.base < 0:
                continue
            joints = [lb.base] + joints
            if lb.base == an.root and len(lb.joints) == 1:
                joints += _head_tip(an, lb.joints[0])
        if len(joints) < 2:
            continue
        feats = (_SOURCE_FEATURES if side == "source" else _TARGET_FEATURES)[kind]
        spec = _group_spec(an, name, joints, list(feats))
        if spec is not None:
            out[name] = spec
    return out


def _head_tip(an: _Analysis, head: int) -> list[int]:
    """A child of a head that hangs straight from the body root (the spider of Fig. 5).

    The solver holds the root, so the vector root -> head could never move: the head's own
    rotation shows only in its children. The child nearest the midline (then the longest) becomes
    the lead; [] when the head has no child.
    """
    sk = an.skeleton
    kids = list(sk.children[head])
    if not kids:
        an.notes.append(
            f"head {sk.names[head]!r} sits on the root and has no child: it cannot move"
        )
        return []
    tip = min(
        kids,
        key=lambda j: (
            round(abs(an.pose[j, 0]) / (0.05 * an.size)),
            -float(np.linalg.norm(sk.offsets[j])),
        ),
    )
    an.notes.append(
        f"head {sk.names[head]!r} sits on the root: its group leads to {sk.names[tip]!r} so that "
        "the head's own rotation can show"
    )
    return [int(tip)]


def _upright_torso(an: _Analysis, lb: _Limb, n_legs: int) -> bool:
    """A target torso is grouped on bipeds whose spine stands up like the source's."""
    if n_legs != 2 or len(lb.joints) < 2:
        return False
    if not an.upright:
        return (
            True  # a flat rest pose cannot tell; a two-legged body with a torso is taken as upright
        )
    d = an.pose[lb.joints[-1]] - an.pose[lb.joints[0]]
    return bool(d[1] >= 0.7 * np.linalg.norm(d))


def suggest_groups(
    skeleton: Skeleton, motion: Motion | None = None, side: Side = "target"
) -> dict[str, GroupSpec]:
    """Groups of body parts for ``skeleton`` as the ``source`` or the ``target`` character.

    Source: head (with the joint it hangs from), arms [position, amplitude], torso (and wings,
    tail, body if present). Target: heads, arms, wings, tail, a snake's body, an upright biped's
    torso. Every group passes :func:`stylegraft.groups.make_group`.
    """
    if side not in ("source", "target"):
        raise ValueError(f"side must be 'source' or 'target', got {side!r}")
    return _groups_of(_analyze(skeleton, motion), side)


_NAME = re.compile(r"^(head|arm|wing|leg|tail|torso|body)(?:_([FB]?[LR])?(\d*))?(?:_(\d+))?$")


def _parse(name: str) -> tuple[str, str, int] | None:
    """``(kind, side, index)`` of a suggested group name, e.g. ``arm_L_2`` -> (arm, L, 2)."""
    m = _NAME.match(name)
    if not m:
        return None
    kind, side, num, extra = m.groups()
    side = (side or "")[-1:] if side else ""
    index = int(extra or num or 1) if (extra or num) else 1
    return kind, side, index


def _opposite(side: str) -> str:
    return {"L": "R", "R": "L"}.get(side, "")


def suggest_mapping(
    source_groups: dict[str, GroupSpec] | list[str], target_groups: dict[str, GroupSpec] | list[str]
) -> list[MappingSpec]:
    """Source groups onto target groups by role (see the module docstring for the rules)."""
    src: dict[tuple[str, str], list[str]] = {}
    for name in source_groups:
        p = _parse(name)
        if p:
            src.setdefault((p[0], p[1]), []).append(name)

    def first(kind: str, side: str = "") -> str | None:
        names = src.get((kind, side))
        return names[0] if names else None

    def arm_for(side: str) -> tuple[str, bool] | None:
        """The source arm for a target side: same side, else the other side mirrored."""
        if side:
            same = first("arm", side)
            if same:
                return same, False
            other = first("arm", _opposite(side))
            if other:
                return other, True
        for s in ("L", "R", ""):
            a = first("arm", s)
            if a:
                return a, False
        return None

    # (source, mode, mirror) -> [(target, phase)]
    plan: dict[tuple[str, str, bool], list[tuple[str, float]]] = {}

    def put(source: str, target: str, mode: str, mirror: bool, phase: float = 0.0) -> None:
        plan.setdefault((source, mode, mirror), []).append((target, phase))

    targets = [(n, _parse(n)) for n in target_groups]
    targets = [(n, p) for n, p in targets if p]
    heads = sorted([(p[2], n) for n, p in targets if p[0] == "head"])
    head_src = first("head") or next((v[0] for k, v in src.items() if k[0] == "head"), None)
    if head_src:
        for k, (_, n) in enumerate(heads):
            put(head_src, n, "replace", False, round(k * HEAD_PHASE_STEP_S, 6))
    for n, (kind, side, _) in targets:
        if kind == "arm":
            a = arm_for(side)
            if a:
                put(a[0], n, "replace", a[1])
        elif kind == "wing":
            w = first("wing", side) or first("wing", "")
            if w:
                put(w, n, "replace", False)
                continue
            a = arm_for(side)
            if a:
                put(a[0], n, "delta", a[1])
        elif kind == "torso":
            if first("torso"):
                put(first("torso"), n, "replace", False)
        elif kind == "tail":
            if first("tail"):
                put(first("tail"), n, "replace", False)
            else:
                s = first("torso") or first("body")
                if s:
                    put(s, n, "delta", False)
                else:
                    a = arm_for("L")
                    if a:
                        put(a[0], n, "delta", False)
        elif kind == "body":
            s = first("body") or first("torso")
            if s:
                put(s, n, "replace", False)

    order = {"head": 0, "arm": 1, "wing": 2, "torso": 3, "tail": 4, "body": 5}
    out = []
    for (source, mode, mirror), items in plan.items():
        phases = [p for _, p in items]
        phase: float | list[float] = phases if any(p != phases[0] for p in phases) else phases[0]
        out.append(
            MappingSpec(
                source=source, target=[t for t, _ in items], mode=mode, mirror=mirror, phase=phase
            )
        )
    out.sort(key=lambda m: min(order.get((_parse(t) or ("",))[0], 9) for t in m.target))
    return out


@dataclass
class Suggestion:
    """Roles, groups and mapping proposed for a source and a target skeleton, with notes."""

    source_roles: dict[str, list[str]]
    target_roles: dict[str, list[str]]
    source_groups: dict[str, GroupSpec]  # only the groups the mapping uses
    target_groups: dict[str, GroupSpec]
    mapping: list[MappingSpec]
    limbless_target: bool
    notes: list[str] = field(default_factory=list)


def suggest(
    source_skeleton: Skeleton,
    target_skeleton: Skeleton,
    source_motion: Motion | None = None,
    target_motion: Motion | None = None,
) -> Suggestion:
    """Everything ``stylegraft suggest`` proposes; raises :class:`SolveError` when nothing maps."""
    san = _analyze(source_skeleton, source_motion)
    tan = _analyze(target_skeleton, target_motion)
    sg, tg = _groups_of(san, "source"), _groups_of(tan, "target")
    mapping = suggest_mapping(sg, tg)
    if not mapping:
        found_s = ", ".join(san.roles) or "none"
        found_t = ", ".join(tan.roles) or "none"
        raise SolveError(
            f"no suggested mapping: the source has {found_s} and the target has {found_t}; "
            "define the groups and mapping by hand in the project file"
        )
    used_s = {m.source for m in mapping}
    used_t = {t for m in mapping for t in m.target}
    notes = [f"source: {n}" for n in san.notes] + [f"target: {n}" for n in tan.notes]
    for role in tan.roles:
        if not role.startswith("leg") and role not in used_t:
            notes.append(f"target {role} is not mapped")

    def names(an: _Analysis) -> dict[str, list[str]]:
        return {r: [an.skeleton.names[j] for j in lb.joints] for r, lb in an.roles.items()}

    limbless = not any(lb.kind in ("leg",) for lb in tan.roles.values())
    return Suggestion(
        names(san),
        names(tan),
        {k: v for k, v in sg.items() if k in used_s},
        {k: v for k, v in tg.items() if k in used_t},
        mapping,
        limbless,
        notes,
    )


def suggest_project(
    source_neutral_path: str | os.PathLike,
    source_styled_path: str | os.PathLike,
    target_path: str | os.PathLike,
    source_skeleton: Skeleton,
    target_skeleton: Skeleton,
    target_motion: Motion | None = None,
    output_path: str | os.PathLike | None = None,
    *,
    source_motion: Motion | None = None,
    base_dir: str | os.PathLike | None = None,
) -> Project:
    """A complete project (paths as given, relative to ``base_dir``, default the working folder).

    ``output_path`` defaults to ``<target stem>_styled<target suffix>`` beside the target. Save it
    with :func:`stylegraft.project.save_project`.
    """
    s = suggest(source_skeleton, target_skeleton, source_motion, target_motion)
    target_path = Path(target_path)
    if output_path is None:
        suffix = (
            target_path.suffix
            if target_path.suffix.lower() in (".bvh", ".gltf", ".glb")
            else ".bvh"
        )
        output_path = target_path.with_name(f"{target_path.stem}_styled{suffix}")
    timing = TimingSpec(mode="scale") if s.limbless_target else TimingSpec()
    return Project(
        source=SourceSpec(
            neutral=Path(source_neutral_path),
            styled=Path(source_styled_path),
            groups=s.source_groups,
        ),
        target=TargetSpec(
            motion=target_path, groups=s.target_groups, feet="none" if s.limbless_target else "auto"
        ),
        mapping=s.mapping,
        timing=timing,
        output=Path(output_path),
        base_dir=Path(base_dir) if base_dir is not None else Path.cwd(),
    )
