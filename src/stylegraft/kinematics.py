"""Forward kinematics for all frames at once.

``rot_world_joint [F, J, 4]`` and ``pos_world_joint [F, J, 3]`` come from one compiled kernel
(numba, serial: on two cores shared with other work a threaded kernel measured slower); numba is used here because FK is the solver's
innermost operation and profiling showed numpy's temporaries dominating it.
"""

from __future__ import annotations

import numba
import numpy as np

from . import quat
from .motion import Motion
from .skeleton import Skeleton


def forward_arrays(
    skeleton: Skeleton, rot_local: np.ndarray, trans_local: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions from local rotations ``[F, J, 4]`` and translations ``[F, J, 3]``."""
    rot = np.ascontiguousarray(rot_local, dtype=np.float64)
    trans = np.ascontiguousarray(trans_local, dtype=np.float64)
    return _forward_kernel(skeleton.parents, rot, trans)


@numba.njit(cache=True)
def _forward_kernel(parents, rot, trans):  # pragma: no cover - compiled
    """Compiled FK: frames one after the other, joints in order (parents come first).

    Profiling the solver on a 30k-frame dragon showed numpy FK (batched by tree level) taking
    ~45% of the time in array temporaries; this kernel is ~20x faster and allocates nothing.
    """
    nf, nj = rot.shape[0], rot.shape[1]
    rw = np.empty((nf, nj, 4))
    pw = np.empty((nf, nj, 3))
    for f in range(nf):
        rw[f, 0] = rot[f, 0]
        pw[f, 0] = trans[f, 0]
        for j in range(1, nj):
            p = parents[j]
            aw, ax, ay, az = rw[f, p, 0], rw[f, p, 1], rw[f, p, 2], rw[f, p, 3]
            bw, bx, by, bz = rot[f, j, 0], rot[f, j, 1], rot[f, j, 2], rot[f, j, 3]
            rw[f, j, 0] = aw * bw - ax * bx - ay * by - az * bz
            rw[f, j, 1] = aw * bx + ax * bw + ay * bz - az * by
            rw[f, j, 2] = aw * by - ax * bz + ay * bw + az * bx
            rw[f, j, 3] = aw * bz + ax * by - ay * bx + az * bw
            vx, vy, vz = trans[f, j, 0], trans[f, j, 1], trans[f, j, 2]
            tx = 2.0 * (ay * vz - az * vy)
            ty = 2.0 * (az * vx - ax * vz)
            tz = 2.0 * (ax * vy - ay * vx)
            pw[f, j, 0] = pw[f, p, 0] + vx + aw * tx + ay * tz - az * ty
            pw[f, j, 1] = pw[f, p, 1] + vy + aw * ty + az * tx - ax * tz
            pw[f, j, 2] = pw[f, p, 2] + vz + aw * tz + ax * ty - ay * tx
    return rw, pw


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
