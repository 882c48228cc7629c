"""The transfer report's quality numbers (stylegraft.metrics) on inputs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from stylegraft.metrics import (
    angle_between_deg,
    bone_length_error,
    correlation,
    deviation,
    foot_sliding,
    jitter_ratio,
    mean_jerk,
    rv_angle_from_start,
)

PARENTS = np.array([-1, 0, 1, 1, 3])


def _pose(frames: int = 40, seed: int = 0) -> np.ndarray:
    """A random moving 5-joint figure [F, 5, 3]."""
    rng = np.random.default_rng(seed)
    rest = np.array([[0, 90, 0], [0, 110, 0], [0, 140, 5], [20, 110, 0], [45, 110, 0]], dtype=float)
    wobble = np.cumsum(rng.normal(0, 0.5, (frames, 5, 3)), axis=0)
    return rest + wobble


def test_bone_length_error_of_a_motion_with_itself_is_zero():
    """Comparing a motion with itself gives exactly 0."""
    p = _pose()
    assert bone_length_error(p, p.copy(), PARENTS) == 0.0


def test_bone_length_error_of_a_uniform_stretch_is_the_stretch():
    """Scaling every position by 1.25 stretches every bone by 25%."""
    p = _pose()
    assert bone_length_error(p, 1.25 * p, PARENTS) == pytest.approx(0.25, rel=1e-12)


def test_bone_length_error_is_the_worst_bone_and_frame():
    """Stretching one bone by 30% on one frame (and 10% elsewhere) reports 0.3."""
    p = _pose()
    q = p.copy()
    bone = p[:, 4] - p[:, 3]
    q[:, 4] = p[:, 3] + 1.1 * bone
    q[7, 4] = p[7, 3] + 1.3 * bone[7]
    assert bone_length_error(p, q, PARENTS) == pytest.approx(0.3, rel=1e-9)


def test_bone_length_error_skips_zero_length_bones():
    """A joint coincident with its parent in the reference is not divided by zero."""
    p = _pose()
    p[:, 2] = p[:, 1]
    q = p.copy()
    q[:, 2] += 5.0
    assert bone_length_error(p, q, PARENTS) == 0.0


def test_mean_jerk_of_a_cubic_is_its_third_derivative():
    """x(t) = a t^3 relative to the root has constant jerk |6a| (units/s^3)."""
    fps = 30.0
    t = np.arange(60) / fps
    a = np.array([2.0, -1.0, 0.5])
    root = np.stack([5 * t, np.zeros_like(t), np.zeros_like(t)], -1)
    child = root + a * t[:, None] ** 3 + [0.0, 10.0, 0.0]
    pos = np.stack([root, child], axis=1)
    assert mean_jerk(pos, fps) == pytest.approx(6 * np.linalg.norm(a), rel=1e-6)
    assert mean_jerk(pos, fps, joints=[1]) == pytest.approx(6 * np.linalg.norm(a), rel=1e-6)


def test_mean_jerk_ignores_global_travel():
    """A rigid figure carried along a cubic path has zero jerk relative to its root."""
    fps = 30.0
    t = np.arange(50) / fps
    path = np.stack([t**3, 0.5 * t**3, -(t**3)], -1)
    pos = path[:, None, :] + np.array([[0, 0, 0], [0, 10, 0], [3, 4, 5]])
    assert mean_jerk(pos, fps) == pytest.approx(0.0, abs=1e-9)


def test_mean_jerk_of_a_short_clip_is_zero():
    """Fewer than four frames have no third difference: 0.0."""
    assert mean_jerk(np.ones((3, 4, 3)), 30.0) == 0.0


def test_jitter_ratio():
    """Equal motions give 1, added noise gives > 1, a jerk-free input is guarded."""
    p = _pose(60)
    noisy = p + np.random.default_rng(5).normal(0, 1.0, p.shape)
    assert jitter_ratio(p, p, 30.0) == pytest.approx(1.0)
    assert jitter_ratio(noisy, p, 30.0) > 1.5
    still = np.zeros((20, 3, 3))
    assert jitter_ratio(still, still, 30.0) == 1.0
    assert jitter_ratio(noisy[:20, :3], still, 30.0) == float("inf")


def test_foot_sliding_of_a_planted_foot_is_zero():
    """A foot that stays put during its contact frames slides 0 units/s."""
    pos = np.zeros((30, 2, 3))
    pos[:, 0] = [0, 90, 0]
    pos[:, 1] = [5, 0, 3]
    pos[20:, 1, 1] = np.linspace(0, 20, 10)  # lifting vertically does not count either
    contacts = np.ones((30, 1), bool)
    assert foot_sliding(pos, [1], contacts, 30.0) == pytest.approx(0.0, abs=1e-12)


def test_foot_sliding_of_a_gliding_foot_is_its_speed():
    """A foot gliding at 10 units/s in the ground plane during contact slides 10 units/s."""
    fps = 30.0
    t = np.arange(45) / fps
    pos = np.zeros((45, 2, 3))
    pos[:, 1, 0] = 6.0 * t
    pos[:, 1, 2] = 8.0 * t
    pos[:, 1, 1] = 0.3 * np.sin(t)  # vertical bobbing is not sliding
    contacts = np.zeros((45, 1), bool)
    contacts[10:30] = True
    assert foot_sliding(pos, [1], contacts, fps) == pytest.approx(10.0, rel=1e-9)


def test_foot_sliding_counts_only_pairs_of_contact_frames():
    """Motion across a span's edge is not sliding; no contacts at all give 0.0."""
    pos = np.zeros((10, 1, 3))
    pos[5:, 0, 0] = 100.0  # a jump between frames 4 and 5
    c = np.zeros((10, 1), bool)
    c[:5] = True
    c[5:] = False
    assert foot_sliding(pos, [0], c, 30.0) == 0.0
    assert foot_sliding(pos, [0], np.zeros((10, 1), bool), 30.0) == 0.0


def test_deviation():
    """A constant 3-4-0 offset on the chosen joints gives mean = max = 5; others are ignored."""
    a = _pose()
    b = a.copy()
    b[:, [1, 2]] += [3.0, 4.0, 0.0]
    b[:, 4] += 100.0
    d = deviation(a, b, [1, 2])
    assert d["mean"] == pytest.approx(5.0) and d["max"] == pytest.approx(5.0)
    assert deviation(a, b, [])["max"] == 0.0


def test_correlation():
    """Pearson: +1 for a positive affine copy, -1 for a negative one, NaNs skipped, 0 if flat."""
    x = np.sin(np.linspace(0, 6, 100))
    assert correlation(x, 3 * x + 2) == pytest.approx(1.0)
    assert correlation(x, -0.5 * x) == pytest.approx(-1.0)
    y = 2 * x
    y[[3, 50]] = np.nan
    assert correlation(x, y) == pytest.approx(1.0)
    assert correlation(x, np.full(100, 7.0)) == 0.0
    rng = np.random.default_rng(0)
    u, v = rng.normal(size=200), rng.normal(size=200)
    assert correlation(u, v) == pytest.approx(np.corrcoef(u, v)[0, 1])


def test_angle_between_deg():
    """Right angle 90, same direction 0, opposite 180, tiny angles exact, zero vector 0."""
    assert angle_between_deg([1, 0, 0], [0, 2, 0]) == pytest.approx(90.0)
    assert angle_between_deg([1, 1, 0], [3, 3, 0]) == pytest.approx(0.0, abs=1e-12)
    assert angle_between_deg([1, 0, 0], [-1, 0, 0]) == pytest.approx(180.0)
    assert angle_between_deg([1, 0, 0], [1, 1e-7, 0]) == pytest.approx(np.degrees(1e-7), rel=1e-6)
    assert angle_between_deg([0, 0, 0], [1, 0, 0]) == 0.0


def test_rv_angle_from_start():
    """A vector turning at a known rate about Y gives that angle from frame 0, in radians."""
    ang = np.linspace(0.0, 3.0, 31)
    rv = np.stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)], -1) * 2.5
    out = rv_angle_from_start(rv)
    assert out.shape == (31,)
    np.testing.assert_allclose(out, ang, atol=1e-12)
