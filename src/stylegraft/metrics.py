"""The quality numbers of the transfer report, as pure functions of position arrays.

Conventions: ``pos_world [F, J, 3]`` world joint positions in the file's units, Y up
(``up_axis=1``) unless told, ``fps`` frames per second; speeds are units/s, jerk units/s^3,
angles in degrees where the name says ``deg`` and radians otherwise. Every function returns plain
floats (or a dict of floats / an array) so that the report can serialise them directly.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def bone_length_error(
    pos_world_a: np.ndarray, pos_world_b: np.ndarray, parents: np.ndarray
) -> float:
    """Max over frames and bones of ``|len_b - len_a| / len_a``.

    Bones (joint to parent) are measured in both ``[F, J, 3]`` arrays frame by frame; bones of
    zero length in ``a`` (coincident joints) are skipped. 0.0 when no bone has a length.
    """
    a = np.asarray(pos_world_a, dtype=np.float64)
    b = np.asarray(pos_world_b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"bone_length_error needs equal shapes, got {a.shape} and {b.shape}")
    parents = np.asarray(parents, dtype=np.int64)
    child = np.nonzero(parents >= 0)[0]
    if child.size == 0:
        return 0.0
    len_a = np.linalg.norm(a[:, child] - a[:, parents[child]], axis=-1)
    len_b = np.linalg.norm(b[:, child] - b[:, parents[child]], axis=-1)
    scale = max(float(np.abs(a).max()), 1.0)
    ok = len_a > 1e-9 * scale
    if not np.any(ok):
        return 0.0
    return float((np.abs(len_b - len_a)[ok] / len_a[ok]).max())


def mean_jerk(
    pos_world: np.ndarray, fps: float, joints: list[int] | np.ndarray | None = None
) -> float:
    """Mean magnitude of the third time derivative of joint positions relative to joint 0.

    Positions are taken relative to joint 0's (the root's) position so that global travel does
    not dominate the jitter; third differences times ``fps**3`` give units/s^3. ``joints=None``
    means every joint but joint 0 (whose relative position is constant); a one-joint array is
    measured in world space. 0.0 for fewer than 4 frames.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    if pos.shape[0] < 4:
        return 0.0
    j = pos.shape[1]
    rel = pos - pos[:, :1] if j > 1 else pos
    if joints is None:
        sel = np.arange(1, j) if j > 1 else np.arange(j)
    else:
        sel = np.asarray(joints, dtype=np.int64).reshape(-1)
    if sel.size == 0:
        return 0.0
    jerk = np.diff(rel[:, sel], n=3, axis=0) * float(fps) ** 3
    return float(np.linalg.norm(jerk, axis=-1).mean())


def jitter_ratio(
    pos_out: np.ndarray,
    pos_in: np.ndarray,
    fps: float,
    joints: list[int] | np.ndarray | None = None,
) -> float:
    """``mean_jerk(out) / mean_jerk(in)``: above 1 the output shakes more than the input.

    When the input has no jerk at all: 1.0 if the output has none either, else ``inf``.
    """
    j_out = mean_jerk(pos_out, fps, joints)
    j_in = mean_jerk(pos_in, fps, joints)
    if j_in <= _EPS:
        return 1.0 if j_out <= _EPS else float("inf")
    return j_out / j_in


def foot_sliding(
    pos_world: np.ndarray, feet: list[int], contacts: np.ndarray, fps: float, up_axis: int = 1
) -> float:
    """Mean horizontal speed (units/s) of the feet while they are in contact.

    Speeds are forward differences between consecutive frames that are *both* in contact, so a
    foot landing or lifting at a span's edge is not counted. ``contacts [F, len(feet)]`` bool;
    0.0 when there is no such pair of frames.
    """
    pos = np.asarray(pos_world, dtype=np.float64)
    c = np.asarray(contacts, dtype=bool)
    feet = [int(f) for f in feet]
    if c.ndim == 1:
        c = c[:, None]
    if not feet or pos.shape[0] < 2:
        return 0.0
    if c.shape != (pos.shape[0], len(feet)):
        raise ValueError(f"contacts must be [{pos.shape[0]}, {len(feet)}], got {c.shape}")
    horiz = [a for a in range(3) if a != up_axis]
    step = np.diff(pos[:, feet][..., horiz], axis=0)  # [F-1, nf, 2]
    both = c[1:] & c[:-1]
    if not np.any(both):
        return 0.0
    return float(np.linalg.norm(step, axis=-1)[both].mean() * fps)


def deviation(
    pos_a: np.ndarray, pos_b: np.ndarray, joints: list[int] | np.ndarray | None = None
) -> dict[str, float]:
    """``{"mean": ..., "max": ...}`` world-position distance between ``a`` and ``b`` at ``joints``.

    ``joints=None`` means all joints; an empty selection gives zeros.
    """
    a = np.asarray(pos_a, dtype=np.float64)
    b = np.asarray(pos_b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"deviation needs equal shapes, got {a.shape} and {b.shape}")
    sel = (
        np.arange(a.shape[1]) if joints is None else np.asarray(joints, dtype=np.int64).reshape(-1)
    )
    if sel.size == 0 or a.shape[0] == 0:
        return {"mean": 0.0, "max": 0.0}
    d = np.linalg.norm(a[:, sel] - b[:, sel], axis=-1)
    return {"mean": float(d.mean()), "max": float(d.max())}


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two ``[F]`` series, ignoring frames where either is NaN.

    0.0 when fewer than two frames remain or either series is constant.
    """
    x = np.asarray(a, dtype=np.float64).reshape(-1)
    y = np.asarray(b, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"correlation needs equal lengths, got {x.size} and {y.size}")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2:
        return 0.0
    x = x - x.mean()
    y = y - y.mean()
    sx, sy = np.sqrt(np.sum(x * x)), np.sqrt(np.sum(y * y))
    scale = max(np.abs(x).max(initial=0.0), np.abs(y).max(initial=0.0), 1.0)
    if sx <= 1e-12 * scale or sy <= 1e-12 * scale:
        return 0.0
    return float(np.clip(np.sum(x * y) / (sx * sy), -1.0, 1.0))


def _angle_rad(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between ``[..., 3]`` vectors, exact near 0 and pi (atan2 of |u x v| and u.v)."""
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.sum(u * v, axis=-1)
    degenerate = (np.linalg.norm(u, axis=-1) <= _EPS) | (np.linalg.norm(v, axis=-1) <= _EPS)
    return np.where(degenerate, 0.0, np.arctan2(cross, dot))


def angle_between_deg(u: np.ndarray, v: np.ndarray) -> float:
    """Angle in degrees between two 3-vectors; 0.0 if either is (near) zero."""
    return float(
        np.degrees(_angle_rad(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)))
    )


def rv_angle_from_start(rv: np.ndarray) -> np.ndarray:
    """``[F]`` radians: angle between a representative vector at each frame and at frame 0.

    ``rv [F, 3]`` (extra middle axes broadcast: ``[F, G, 3]`` gives ``[F, G]``); frames where
    either vector is zero give 0.
    """
    r = np.asarray(rv, dtype=np.float64)
    return _angle_rad(r, np.broadcast_to(r[:1], r.shape))
