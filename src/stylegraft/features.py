"""Motion features of a source group (paper §4.3–4.4).

*Positional features* are the representative vector's direction over the stylized clip, in the
heading frame (see :mod:`stylegraft.groups`), with its length relative to the neutral clip's mean
length (the paper's stretch ratio) and, for ``mode: delta``, the neutral clip's direction at the
matching neutral time.

*Angle-amplitude features* compare, joint by joint, the range and midpoint of the signed angle
about the joint's dominant axis of motion (the principal axis of its local rotation vectors about
their mean over the neutral clip). Ranges are mean extremum-to-extremum differences (§4.4 steps
1–2) found on a lightly smoothed curve with a prominence threshold, so mocap noise does not count
as swings. The group's ratio ``r = d̄_S / d̄_N`` and offset ``o = o_S − o_N`` follow §4.4; the
offset is also kept relative to the neutral range (``offset_relative``), which is what the
transfer applies so that a tail of fifteen joints is not curled fifteen times the arm's offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks

from . import quat
from .errors import SolveError
from .groups import mean_direction, to_heading, unit

MIN_RANGE_RAD = np.radians(0.5)  # below this a neutral joint is considered not to move
# A joint swinging less than this in the neutral clip has no amplitude to compare: the ratio of
# two such small, noisy ranges means nothing, so it is left out of its group's ratio and offset
# (on the source when extracting, on the target when constraining and when measuring).
MIN_SWING_RAD = np.radians(3.0)


@dataclass(frozen=True, eq=False)
class PositionalFeature:
    """The RV path of one source group (§4.3), sampled on the stylized clip's frames."""

    direction: np.ndarray  # [Fs, 3] unit RV direction, heading frame, stylized clip
    length_ratio: np.ndarray  # [Fs] |RV(t)| / mean |RV| over the neutral clip
    neutral_direction: np.ndarray  # [Fs, 3] neutral RV direction at the matching neutral time
    mean_neutral: np.ndarray  # [3] mean neutral direction (what alignment matches)
    mean_styled: np.ndarray  # [3]
    rest_direction: np.ndarray  # [3] rest-pose RV direction (paper's alignment option)


@dataclass(frozen=True, eq=False)
class JointAmplitude:
    """Range and midpoint of one joint's angle about its dominant axis, neutral vs stylized."""

    joint: str
    axis_local: np.ndarray  # [3] unit, in the joint's parent-relative (local) frame
    ref_rot: np.ndarray  # [4] the neutral clip's mean local rotation
    range_neutral_rad: float
    range_styled_rad: float
    mid_neutral_rad: float
    mid_styled_rad: float


@dataclass(frozen=True, eq=False)
class AmplitudeFeature:
    """The group's angle-amplitude ratio and offset (§4.4)."""

    ratio: float
    offset_rad: float
    offset_relative: float  # offset / mean neutral range
    axis_heading: np.ndarray  # [3] mean world axis of the joints (heading frame): the sign reference
    joints: tuple[JointAmplitude, ...]


def smooth(x: np.ndarray, fps: float, sigma_s: float) -> np.ndarray:
    """Gaussian low-pass along time (axis 0); ``sigma_s`` in seconds, 0 disables."""
    sigma = sigma_s * fps
    return gaussian_filter1d(x, sigma, axis=0, mode="nearest") if sigma > 0.3 else x


def positional_feature(
    rv_styled: np.ndarray,
    rv_neutral: np.ndarray,
    neutral_frame_of_styled: np.ndarray,
    rest_direction: np.ndarray,
    fps: float,
    smoothing_s: float,
) -> PositionalFeature:
    """Positional feature from heading-frame RVs of the stylized [Fs, 3] and neutral [Fn, 3] clips.

    ``neutral_frame_of_styled [Fs]`` (float frame indices) is the neutral time matching each
    stylized frame (temporal alignment of the two source clips).
    """
    rv_s = smooth(rv_styled, fps, smoothing_s)
    rv_n = smooth(rv_neutral, fps, smoothing_s)
    mean_len = np.linalg.norm(rv_n, axis=-1).mean()
    if mean_len <= 0:
        raise SolveError("the representative vector has zero length in the neutral clip")
    # The neutral clip loops under the stylized one: bridge where its frame index wraps back.
    seams = np.nonzero(np.diff(neutral_frame_of_styled) < 0)[0] + 1
    neutral_at = bridge_seams(sample_rows(unit(rv_n), neutral_frame_of_styled), seams,
                              max(1, int(round(0.5 * fps))))
    return PositionalFeature(
        direction=unit(rv_s),
        length_ratio=np.linalg.norm(rv_s, axis=-1) / mean_len,
        neutral_direction=unit(neutral_at),
        mean_neutral=mean_direction(rv_n),
        mean_styled=mean_direction(rv_s),
        rest_direction=unit(rest_direction),
    )


def mean_rotation(q: np.ndarray) -> np.ndarray:
    """Chordal mean of unit quaternions [F, 4] (principal eigenvector of sum q q^T)."""
    _, vecs = np.linalg.eigh(q.T @ q)
    m = vecs[:, -1]
    return m if m[0] >= 0 else -m


def dominant_axis(rotvec: np.ndarray) -> np.ndarray:
    """Principal axis of rotation vectors [F, 3] (unit; sign: largest component positive)."""
    centered = rotvec - rotvec.mean(axis=0)
    _, _, vt = np.linalg.svd(centered, full_matrices=False)
    axis = vt[0]
    return axis if axis[np.argmax(np.abs(axis))] >= 0 else -axis


def joint_angle(rot_local: np.ndarray, ref_rot: np.ndarray, axis_local: np.ndarray) -> np.ndarray:
    """[F] signed angle (rad) of a joint's local rotation about ``axis_local``, relative to ``ref_rot``."""
    rel = quat.mul(quat.inv(ref_rot), rot_local)
    return quat.to_rotvec(rel) @ axis_local


def range_and_midpoint(angle_rad: np.ndarray, fps: float, smoothing_s: float) -> tuple[float, float]:
    """Mean extremum-to-extremum range and the midpoint of the swing (§4.4 steps 1–2)."""
    a = smooth(angle_rad, fps, smoothing_s)
    span = float(np.ptp(a))
    if span < 1e-9:
        return 0.0, float(a.mean())
    prominence = max(0.2 * span, MIN_RANGE_RAD / 2)
    maxima, _ = find_peaks(a, prominence=prominence)
    minima, _ = find_peaks(-a, prominence=prominence)
    if len(maxima) == 0 or len(minima) == 0:
        return span, float(a.min() + span / 2)
    order = np.argsort(np.concatenate([maxima, minima]))
    idx = np.concatenate([maxima, minima])[order]
    is_max = np.concatenate([np.ones(len(maxima), bool), np.zeros(len(minima), bool)])[order]
    keep = np.concatenate([[True], is_max[1:] != is_max[:-1]])  # alternate max/min
    values = a[idx[keep]]
    swing = float(np.abs(np.diff(values)).mean()) if len(values) > 1 else span
    return swing, float(a[minima].mean() + swing / 2)


def amplitude_feature(
    joint_names: list[str],
    rot_local_neutral: np.ndarray,
    rot_local_styled: np.ndarray,
    rot_world_parent_neutral: np.ndarray,
    rot_heading_neutral: np.ndarray,
    fps_neutral: float,
    fps_styled: float,
    smoothing_s: float,
    group: str = "",
) -> AmplitudeFeature:
    """Angle-amplitude feature of a group from local rotations [F, n, 4] of its joints.

    ``rot_world_parent_neutral [F, n, 4]`` (the joints' parents' world rotations) and the heading
    rotation [F, 4] orient every joint's axis so that positive angles turn the same way in the
    heading frame: the group average of signed offsets is then meaningful.
    """
    joints, axes_h = [], []
    for k, name in enumerate(joint_names):
        ref = mean_rotation(rot_local_neutral[:, k])
        axis = dominant_axis(quat.to_rotvec(quat.mul(quat.inv(ref), rot_local_neutral[:, k])))
        axis_h = axis_in_heading(quat.mul(rot_world_parent_neutral[:, k], ref), rot_heading_neutral, axis)
        if axes_h and axis_h @ axes_h[0] < 0:
            axis, axis_h = -axis, -axis_h  # one rotational sense for the whole group
        axes_h.append(axis_h)
        d_n, m_n = range_and_midpoint(joint_angle(rot_local_neutral[:, k], ref, axis), fps_neutral, smoothing_s)
        d_s, m_s = range_and_midpoint(joint_angle(rot_local_styled[:, k], ref, axis), fps_styled, smoothing_s)
        joints.append(JointAmplitude(name, axis, ref, d_n, d_s, m_n, m_s))
    swinging = [j for j in joints if j.range_neutral_rad >= MIN_SWING_RAD]
    if not swinging:
        widest = max(np.degrees(j.range_neutral_rad) for j in joints)
        still = ", ".join(j.joint for j in joints)
        raise SolveError(
            f"group {group!r}: the neutral clip barely moves (widest swing {widest:.2f}° over "
            f"{still}; at least {np.degrees(MIN_SWING_RAD):.0f}° is needed), so an amplitude ratio "
            "is undefined; drop the amplitude feature or pick joints that swing in the neutral clip"
        )
    mean_n = float(np.mean([j.range_neutral_rad for j in swinging]))
    mean_s = float(np.mean([j.range_styled_rad for j in swinging]))
    offset = float(np.mean([j.mid_styled_rad - j.mid_neutral_rad for j in swinging]))
    return AmplitudeFeature(
        ratio=mean_s / mean_n,
        offset_rad=offset,
        offset_relative=offset / mean_n,
        axis_heading=unit(np.sum(axes_h, axis=0)),
        joints=tuple(joints),
    )


def axis_in_heading(rot_world_frame: np.ndarray, rot_heading: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Mean heading-frame direction [3] of ``axis`` given in a frame with world rotation [F, 4].

    For ``q_local = q_ref · exp(theta · axis)`` that frame is ``parent_world · q_ref``.
    """
    return unit(to_heading(rot_heading, quat.rotate(rot_world_frame, axis)).mean(0))


def sample_rows(x: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Per-frame rows ``x [F, ...]`` at fractional ``frames``, by cubic-spline interpolation.

    Linear interpolation would put a kink at every source frame: a source slowed five times to
    a target's rhythm then shows a jerk spike every five target frames.
    """
    f = np.clip(np.asarray(frames, dtype=np.float64), 0, len(x) - 1)
    if len(x) < 4:
        i0 = np.floor(f).astype(int)
        i1 = np.minimum(i0 + 1, len(x) - 1)
        a = (f - i0).reshape((-1,) + (1,) * (x.ndim - 1))
        return (1 - a) * x[i0] + a * x[i1]
    return CubicSpline(np.arange(len(x)), x, axis=0)(f)


def bridge_seams(rows: np.ndarray, seams: np.ndarray, half: int) -> np.ndarray:
    """Replace the rows within ``half`` frames of each seam by a C1 cubic Hermite bridge.

    A seam is where a looping clip wraps from its end back to its start; no captured clip is a
    perfect loop, so the rows on the two sides do not meet.
    """
    rows = rows.copy()
    for seam in seams:
        a, b = max(1, seam - half), min(len(rows) - 2, seam + half)
        if b > a:
            rows[a : b + 1] = _hermite(rows[a], rows[a] - rows[a - 1], rows[b], rows[b + 1] - rows[b], b - a)
    return rows


def _hermite(p0: np.ndarray, m0: np.ndarray, p1: np.ndarray, m1: np.ndarray, n: int) -> np.ndarray:
    """Cubic Hermite from p0 to p1 over n frames, matching per-frame slopes m0, m1 (C1 seam)."""
    t = np.linspace(0.0, 1.0, n + 1).reshape((-1,) + (1,) * p0.ndim)
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * p0 + h10 * n * m0 + h01 * p1 + h11 * n * m1



@dataclass(frozen=True, eq=False)
class GroupStyle:
    """Everything extracted from one source group: what a style file stores per group."""

    name: str
    joints: tuple[str, ...]
    features: tuple[str, ...]
    base: str | None
    lead: str | None
    window_s: tuple[float, float] | None
    position: PositionalFeature | None
    amplitude: AmplitudeFeature | None


@dataclass(frozen=True, eq=False)
class Style:
    """The paper's reusable style (its third contribution): features extracted once."""

    groups: dict[str, GroupStyle]
    fps: float  # of the stylized clip, on whose frames the positional features live
    num_frames: int
    cyclic: bool
    lateral_axis: np.ndarray  # [3] the source's side axis in its heading frame (for mirror)
    timing_curve: np.ndarray  # [Fs, 2] stylized clip's gait curve, for aligning to targets
    provenance: dict

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps
