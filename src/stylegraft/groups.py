"""Groups of body parts, representative vectors, heading frames and alignment (paper §4.1–4.2).

A group (GBP) is any set of joints. Its *representative vector* (RV) runs from the *base* joint
to the *leading* joint: the pair of group joints furthest apart in the tree, the base being the
one nearer the root (the spine side) and the lead the one nearer a leaf. Positional features are
the RV's direction over time, expressed in the character's *heading frame*: the body root's
position and its rotation about the up axis only, so that walking direction and turning do not
leak into the style while gravity-relative tilt (a head held low) stays.

The *alignment* ``M`` (§4.2) is a 3x3 matrix taking source-heading-frame directions to
target-heading-frame directions: it matches the source RV's mean direction over the **neutral**
source clip to the target RV's mean direction over the target's own motion (so a held posture of
the stylized clip survives the transfer), optionally after a left/right mirror, followed by a
user correction. ``align="rest"`` uses rest-pose RVs instead, as the paper did.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from . import quat
from .errors import SolveError
from .kinematics import rest_positions
from .motion import Motion
from .skeleton import Skeleton

UP = np.array([0.0, 1.0, 0.0])  # Y up, as in BVH and glTF
FEATURES = ("position", "amplitude")


@dataclass(frozen=True, eq=False)
class Group:
    """A group of body parts resolved against one skeleton (joint indices, not names)."""

    name: str
    joints: np.ndarray  # (n,) joint indices
    features: tuple[str, ...] = ("position",)
    base: int | None = None
    lead: int | None = None
    window_s: tuple[float, float] | None = None
    stiffness: np.ndarray | None = None  # (n,) per group joint
    keep: bool = False

    @property
    def has_rv(self) -> bool:
        return self.base is not None and self.lead is not None


def representative_vector(skeleton: Skeleton, joints: np.ndarray | list[int]) -> tuple[int, int]:
    """``(base, lead)``: the group's two joints furthest apart in the tree (§4.1).

    Ties between equally distant pairs prefer the base nearest the root, then the deepest lead.
    """
    js = np.asarray(joints)
    if len(js) < 2:
        raise SolveError("a representative vector needs at least two joints")
    dist = skeleton.distance_matrix(js)
    depth = skeleton.depth[js]
    best = None
    for a in range(len(js)):
        for b in range(len(js)):
            if a == b or depth[a] > depth[b]:
                continue
            key = (dist[a, b], -depth[a], depth[b])
            if best is None or key > best[0]:
                best = (key, int(js[a]), int(js[b]))
    assert best is not None
    return best[1], best[2]


def make_group(
    skeleton: Skeleton,
    name: str,
    joint_names: list[str],
    features: tuple[str, ...] | list[str] = ("position",),
    base: str | None = None,
    lead: str | None = None,
    window_s: tuple[float, float] | None = None,
    stiffness: list[float] | None = None,
    keep: bool = False,
    where: str = "",
) -> Group:
    """Resolve a group given by joint names; errors name the group and suggest close joints."""
    label = f"group {name!r}" + (f" of {where}" if where else "")
    if not joint_names:
        raise SolveError(f"{label} is empty: list at least one joint")
    place = where or label  # unknown-joint messages name the group
    joints = skeleton.indices(list(joint_names), where=place)
    if len(set(joints.tolist())) != len(joints):
        raise SolveError(f"{label} lists a joint twice")
    features = tuple(features)
    for f in features:
        if f not in FEATURES:
            raise SolveError(f"{label}: unknown feature {f!r}; use position and/or amplitude")
    rv: tuple[int | None, int | None] = (None, None)
    if "position" in features or base or lead:
        if len(joints) < 2 and not (base and lead):
            raise SolveError(
                f"{label} has the position feature but only one joint: a representative vector "
                "needs two joints (add the joint it should rotate about, or use features: [amplitude])"
            )
        auto = representative_vector(skeleton, joints) if len(joints) >= 2 else (None, None)
        rv = (
            skeleton.index(base, place) if base else auto[0],
            skeleton.index(lead, place) if lead else auto[1],
        )
        if rv[0] == rv[1]:
            raise SolveError(f"{label}: base and lead are the same joint {skeleton.names[rv[0]]!r}")
        _check_rv_length(skeleton, label, rv[0], rv[1])
    stiff = np.ones(len(joints)) if stiffness is None else np.asarray(stiffness, dtype=float)
    return Group(name, joints, features, rv[0], rv[1], window_s, stiff, keep)


def _check_rv_length(skeleton: Skeleton, label: str, base: int, lead: int) -> None:
    rest = rest_positions(skeleton)
    if np.linalg.norm(rest[lead] - rest[base]) < 1e-6 * skeleton.height():
        raise SolveError(
            f"{label}: base {skeleton.names[base]!r} and lead {skeleton.names[lead]!r} are at the "
            "same place (a zero-length representative vector); choose another base or lead"
        )


def body_root(motion: Motion) -> int:
    """The first joint whose translation or rotation is animated (skips static dummy roots)."""
    sk = motion.skeleton
    trans = motion.translations_local()
    for j in range(sk.num_joints):
        moves = np.ptp(trans[:, j], axis=0).max() > 1e-6 * sk.height()
        turns = np.abs(np.abs(np.sum(motion.rot_local[:, j] * motion.rot_local[:1, j], -1)) - 1).max() > 1e-9
        if moves or turns:
            return j
    return 0


HEADING_SMOOTHING_S = 1.0  # low-pass of the heading yaw: a facing direction, not the gait's sway


def heading_rotation(rot_world_root: np.ndarray, fps: float | None = None) -> np.ndarray:
    """[F, 4] the body root's rotation about the up axis only (the twist of its world rotation).

    With ``fps`` the yaw is low-passed (Gaussian, ``HEADING_SMOOTHING_S``): a walker's hips or a
    snake's head swing about the up axis with every step, and a heading frame that swung with them
    would carry that swing into every feature and back into the target's constraints.
    """
    w, y = rot_world_root[..., 0], rot_world_root[..., 2]
    # A swing of exactly 180 degrees has no defined twist; its yaw is taken as zero there.
    yaw = np.where(np.hypot(w, y) > 1e-9, 2.0 * np.arctan2(y, w), 0.0)
    if fps is not None and yaw.ndim == 1 and len(yaw) > 1:
        yaw = gaussian_filter1d(np.unwrap(yaw), HEADING_SMOOTHING_S * fps, mode="nearest")
    return quat.from_axis_angle(UP, yaw)


def to_heading(rot_heading: np.ndarray, vec_world: np.ndarray) -> np.ndarray:
    """World vectors [F, 3] expressed in the heading frame."""
    return quat.rotate(quat.inv(rot_heading), vec_world)


def rv_heading(pos_world: np.ndarray, rot_heading: np.ndarray, base: int, lead: int) -> np.ndarray:
    """[F, 3] the representative vector (base -> lead) in the heading frame."""
    return to_heading(rot_heading, pos_world[:, lead] - pos_world[:, base])


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def mean_direction(dirs: np.ndarray) -> np.ndarray:
    """Unit mean of unit directions [F, 3]."""
    return unit(unit(dirs).mean(axis=0))


def rest_rv_direction(skeleton: Skeleton, base: int, lead: int) -> np.ndarray:
    rest = rest_positions(skeleton)
    return unit(rest[lead] - rest[base])


def mirror_matrix(lateral_axis: np.ndarray) -> np.ndarray:
    """Reflection across the sagittal plane whose normal is ``lateral_axis``."""
    n = unit(lateral_axis)
    return np.eye(3) - 2.0 * np.outer(n, n)


def alignment(
    source_dir: np.ndarray,
    target_dir: np.ndarray,
    rotate_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mirror: np.ndarray | None = None,
) -> np.ndarray:
    """The alignment matrix M (§4.2): source heading-frame directions -> target heading frame.

    ``M = R_user · R(mirror·source_dir -> target_dir) · mirror``; ``rotate_deg`` is an XYZ
    Euler correction applied about the target heading frame's axes.
    """
    reflect = np.eye(3) if mirror is None else mirror
    src = reflect @ source_dir
    r_align = quat.to_matrix(quat.between(src, target_dir))
    r_user = quat.to_matrix(quat.from_euler(np.radians(np.asarray(rotate_deg, float)), "XYZ"))
    return r_user @ r_align @ reflect


def forward_axis(pos_world: np.ndarray, rot_heading: np.ndarray, root: int) -> np.ndarray:
    """The character's travel direction in its heading frame (horizontal unit vector).

    Taken from the root's mean velocity; for a character that does not travel, +Z.
    """
    vel = np.diff(pos_world[:, root], axis=0)
    vel_h = to_heading(rot_heading[1:], vel).mean(axis=0)
    vel_h[1] = 0.0
    if np.linalg.norm(vel_h) < 1e-9:
        return np.array([0.0, 0.0, 1.0])
    return unit(vel_h)


def lateral_axis(pos_world: np.ndarray, rot_heading: np.ndarray, root: int) -> np.ndarray:
    """Unit axis pointing to the character's side in its heading frame (up x forward)."""
    return unit(np.cross(UP, forward_axis(pos_world, rot_heading, root)))
