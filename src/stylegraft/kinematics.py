"""Forward kinematics for all frames at once.

``rot_world_joint [F, J, 4]`` and ``pos_world_joint [F, J, 3]`` are computed level by level of
the joint tree (all joints at one depth in one batched product), so the Python loop runs over tree
depth only, never over frames or joints. A 177-joint dragon has ~25 levels.
"""

from __future__ import annotations

import numpy as np

from . import quat
from .motion import Motion
from .skeleton import Skeleton


def forward_arrays(
    skeleton: Skeleton, rot_local: np.ndarray, trans_local: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions from local rotations ``[F, J, 4]`` and translations ``[F, J, 3]``.

    Internally the arrays are laid out joint-major ``[J, C, F]`` so that gathering a level's
    parents copies contiguous blocks and each quaternion component is a contiguous row: this is
    ~3x faster than working on ``[F, J, C]`` directly.
    """
    r = np.ascontiguousarray(np.transpose(rot_local, (1, 2, 0)))
    t = np.ascontiguousarray(np.transpose(trans_local, (1, 2, 0)))
    rot_world = np.empty_like(r)
    pos_world = np.empty_like(t)
    rot_world[0] = r[0]
    pos_world[0] = t[0]
    for level in skeleton.levels[1:]:
        p = skeleton.parents[level]
        rot_parent = rot_world[p]
        pos_world[level] = pos_world[p] + _rotate_jcf(rot_parent, t[level])
        rot_world[level] = _mul_jcf(rot_parent, r[level])
    return np.transpose(rot_world, (2, 0, 1)), np.transpose(pos_world, (2, 0, 1))


def _mul_jcf(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def _rotate_jcf(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return np.stack(
        [vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx],
        axis=1,
    )


def forward(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """``(rot_world_joint [F, J, 4], pos_world_joint [F, J, 3])`` of a motion."""
    return forward_arrays(motion.skeleton, motion.rot_local, motion.translations_local())


def positions(motion: Motion) -> np.ndarray:
    """World joint positions ``[F, J, 3]``."""
    return forward(motion)[1]


def end_site_positions(
    skeleton: Skeleton, rot_world: np.ndarray, pos_world: np.ndarray
) -> np.ndarray:
    """World positions of the skeleton's end sites ``[F, E, 3]``."""
    p = skeleton.end_site_parents
    return pos_world[:, p] + quat.rotate(rot_world[:, p], skeleton.end_site_offsets)


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """World joint positions ``[J, 3]`` of the rest pose (identity rotations, rest offsets)."""
    rot = quat.identity((1, skeleton.num_joints))
    return forward_arrays(skeleton, rot, skeleton.offsets[None].copy())[1][0]


def local_from_world(skeleton: Skeleton, rot_world: np.ndarray) -> np.ndarray:
    """Local rotations ``[F, J, 4]`` from world rotations: one indexing expression, no loop."""
    rot_local = rot_world.copy()
    rot_local[:, 1:] = quat.mul(quat.inv(rot_world[:, skeleton.parents[1:]]), rot_world[:, 1:])
    return rot_local
