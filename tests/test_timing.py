"""Temporal alignment: time maps, DTW, cycle periods and the real Bandai walks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import shared_path
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import gaussian_filter1d

from stylegraft.errors import ProjectError, SolveError
from stylegraft.timing import (
    TimeMap,
    align_cycles,
    align_dtw,
    alignment_curves,
    cycle_period,
    dtw,
    scale_offset,
)


def walk(phase: np.ndarray) -> np.ndarray:
    """Gait-like curves of a cycle phase: two foot-height bumps half a cycle apart and a speed."""
    ph = np.asarray(phase, dtype=np.float64)
    left = np.maximum(0.0, np.sin(2 * np.pi * ph)) ** 1.5
    right = np.maximum(0.0, np.sin(2 * np.pi * ph + np.pi)) ** 1.5
    speed = np.sin(2 * np.pi * ph + 0.7) + 0.4 * np.sin(4 * np.pi * ph + 1.3)
    return np.stack([left, right, speed], axis=1)


def path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    """Symmetric-P1 weighted cost of a path (unit-step cells: diagonal moves weigh 2, others 1)."""
    total = cost[path[0, 0], path[0, 1]]
    for (i0, j0), (i1, j1) in itertools.pairwise(path):
        total += (2.0 if (i1 - i0) + (j1 - j0) == 2 else 1.0) * cost[i1, j1]
    return float(total)


def reference_p1(cost: np.ndarray) -> float:
    """Plain-Python symmetric P1 DTW optimum, cell by cell (slow, obviously correct)."""
    n, m = cost.shape
    inf = float("inf")
    g = [[inf] * m for _ in range(n)]
    g[0][0] = cost[0, 0]
    for i in range(1, n):
        for j in range(1, m):
            best = g[i - 1][j - 1] + 2 * cost[i, j]
            if j >= 2:
                best = min(best, g[i - 1][j - 2] + 2 * cost[i, j - 1] + cost[i, j])
            if i >= 2:
                best = min(best, g[i - 2][j - 1] + 2 * cost[i - 1, j] + cost[i, j])
            g[i][j] = best
    return g[n - 1][m - 1]


# -- TimeMap -----------------------------------------------------------------------------------
def test_scale_offset_known_values():
    """Slider map gives source = scale * target + offset."""
    m = scale_offset(1.5, 0.2, source_duration=10.0, cyclic=False)
    np.testing.assert_allclose(m(np.array([0.0, 1.0, 4.0])), [0.2, 1.7, 6.2])
    assert m.scale == pytest.approx(1.5)
    assert m.linear_fit() == pytest.approx((1.5, 0.2))


def test_non_cyclic_clamps():
    """Non-cyclic maps clamp source times into [0, source_duration]."""
    m = scale_offset(2.0, -1.0, source_duration=3.0, cyclic=False)
    np.testing.assert_allclose(m(np.array([0.0, 0.25, 1.0, 5.0])), [0.0, 0.0, 1.0, 3.0])


def test_cyclic_wraps():
    """Cyclic maps wrap source times modulo source_duration."""
    m = scale_offset(1.0, 0.5, source_duration=2.0, cyclic=True)
    np.testing.assert_allclose(
        m(np.array([0.0, 1.0, 1.5, 2.0, 5.75, -1.0])), [0.5, 1.5, 0.0, 0.5, 0.25, 1.5]
    )
    out = m(np.linspace(-10, 10, 1001))
    assert out.min() >= 0 and out.max() < 2.0


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.01, 2.0), min_size=2, max_size=8),
    st.lists(st.floats(0.05, 3.0), min_size=8, max_size=8),
    st.floats(-1.0, 1.0),
)
def test_inverse_roundtrip(dt, ds, start):
    """inverse(map(t)) == t wherever a non-cyclic map does not clamp."""
    t = np.concatenate([[0.0], np.cumsum(dt)])
    s = start + np.concatenate([[0.0], np.cumsum(ds[: len(dt)])])
    m = TimeMap(t, s, cyclic=False, source_duration=100.0)
    q = np.linspace(t[0] - 1, t[-1] + 1, 57)
    u = m.unwrapped(q)
    ok = (u >= 0) & (u <= 100.0)
    np.testing.assert_allclose(m.inverse(m(q))[ok], q[ok], atol=1e-9)
    np.testing.assert_allclose(m.inverse(u), q, atol=1e-9)


def test_compose_applies_inner_first():
    """compose(other) is t -> self(other(t)) and stays piecewise-linear exact."""
    outer = TimeMap([0.0, 1.0, 2.0], [0.0, 2.0, 2.5], cyclic=False, source_duration=10.0)
    inner = TimeMap([0.0, 3.0], [0.0, 1.5], cyclic=False, source_duration=10.0)
    both = outer.compose(inner)
    q = np.linspace(0, 3, 31)
    np.testing.assert_allclose(both(q), outer(inner(q)), atol=1e-12)
    with pytest.raises(SolveError, match="cyclic"):
        outer.compose(scale_offset(1.0, 0.0, 1.0, cyclic=True))


def test_at_frames_is_the_reverse_process():
    """at_frames samples the source at every target frame: the target keeps its own timing."""
    m = scale_offset(0.5, 0.0, source_duration=5.0)
    np.testing.assert_allclose(m.at_frames(4, 2.0), [0.0, 0.25, 0.5, 0.75])


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_slider_values_raise(scale):
    """Non-positive or non-finite scales are rejected with a ProjectError."""
    with pytest.raises(ProjectError, match="scale"):
        scale_offset(scale, 0.0, 1.0)


def test_bad_knots_raise():
    """Non-increasing or NaN knots raise SolveError."""
    with pytest.raises(SolveError, match="increasing"):
        TimeMap([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], False, 3.0)
    with pytest.raises(SolveError, match="finite"):
        TimeMap([0.0, np.nan], [0.0, 1.0], False, 3.0)


# -- DTW ---------------------------------------------------------------------------------------
def test_dtw_identical_is_diagonal():
    """DTW of a signal with itself is the diagonal."""
    a = walk(np.linspace(0, 3, 120))
    p = dtw(a, a)
    np.testing.assert_array_equal(p, np.stack([np.arange(120), np.arange(120)], 1))


def test_dtw_recovers_known_warp():
    """For b(t) = a(w(t)) the path follows the known warp w within a frame or two."""
    n, m = 300, 350
    w = lambda u: u + 0.06 * np.sin(2 * np.pi * u)  # monotone, slope 0.62..1.38
    sig = lambda u: walk(3 * u)
    a = sig(np.linspace(0, 1, n))
    b = sig(w(np.linspace(0, 1, m)))
    p = dtw(a, b)
    assert tuple(p[0]) == (0, 0) and tuple(p[-1]) == (n - 1, m - 1)
    expected_i = w(p[:, 1] / (m - 1)) * (n - 1)
    assert np.abs(p[:, 0] - expected_i).max() < 2.0


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 30), st.integers(0, 10_000), st.floats(0.5, 2.0))
def test_dtw_path_shape_and_optimality(n, seed, ratio):
    """Paths are monotone unit steps corner to corner and as cheap as a plain-Python P1 DP."""
    m = int(np.clip(round(n * ratio), n // 2 + 1, 2 * n - 1))  # slopes 1/2..2
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal((n, 2)), rng.standard_normal((m, 2))
    p = dtw(a, b)
    assert tuple(p[0]) == (0, 0) and tuple(p[-1]) == (n - 1, m - 1)
    d = np.diff(p, axis=0)
    assert np.all(d >= 0) and np.all(d.max(axis=1) == 1)
    # no two consecutive non-diagonal moves: slope stays within [1/2, 2]
    straight = d.sum(axis=1) == 1
    assert not np.any(straight[1:] & straight[:-1])
    cost = np.linalg.norm(a[:, None] - b[None], axis=2)
    assert path_cost(cost, p) == pytest.approx(reference_p1(cost), rel=1e-9)


def test_dtw_open_ends_find_a_subsequence():
    """Open-begin/open-end DTW locates a query inside a longer sequence."""
    rng = np.random.default_rng(5)
    b = gaussian_filter1d(rng.standard_normal((400, 2)), 2, axis=0)
    p = dtw(b[150:230], b, open_begin=True, open_end=True)
    assert tuple(p[0]) == (0, 150) and tuple(p[-1]) == (79, 229)
    np.testing.assert_array_equal(p[:, 1] - p[:, 0], 150)


def test_dtw_band_and_errors():
    """The band restricts the path; impossible lengths, bad inputs and bad bands raise."""
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((80, 2)), rng.standard_normal((90, 2))
    p = dtw(a, b, band=0.05)
    assert np.abs(p[:, 1] - p[:, 0] * (89 / 79)).max() <= 0.05 * 90
    with pytest.raises(SolveError, match="2x"):
        dtw(a[:20], b)
    with pytest.raises(SolveError, match="NaN"):
        dtw(np.array([[0.0], [np.nan]]), b[:, :1])
    with pytest.raises(SolveError, match="non-empty"):
        dtw(np.zeros((0, 2)), b)
    with pytest.raises(ProjectError, match="band"):
        dtw(a, b, band=1.5)


def test_dtw_2000_reaches_the_corner():
    """A 2000x2000 DTW of random walks runs corner to corner."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((2000, 3)).cumsum(0)
    b = rng.standard_normal((2000, 3)).cumsum(0)
    p = dtw(a, b)
    assert tuple(p[-1]) == (1999, 1999)


# -- align_dtw ---------------------------------------------------------------------------------
def test_align_dtw_recovers_scale_across_fps():
    """30 fps target vs the same walk at 120 fps, 1.3x slower: scale within 3%, map ~ 1.3 t."""
    period = 1.1
    tt = np.arange(int(6.0 * 30) + 1) / 30
    ts = np.arange(int(1.3 * 6.0 * 120) + 1) / 120
    m = align_dtw(walk(tt / period), 30, walk(ts / (1.3 * period)), 120, cyclic=False)
    assert m.scale == pytest.approx(1.3, rel=0.03)
    assert np.abs(m(tt) - 1.3 * tt).max() < 2 / 30
    assert np.all(np.diff(m(tt)) > 0)


def test_align_dtw_cyclic_tempo_and_open_end():
    """Cyclic DTW (open end) recovers a 1.3x tempo from content alone, not from clip lengths."""
    period = 1.0
    tt = np.arange(int(5.0 * 30)) / 30  # five target cycles
    src = walk(np.arange(int(1.3 * period * 120)) / (1.3 * period * 120))  # one slower cycle
    m = align_dtw(walk(tt / period), 30, src, 120, cyclic=True)
    assert m.linear_fit()[0] == pytest.approx(1.3, rel=0.03)


def test_align_dtw_cyclic_loops_in_phase():
    """A 1-cycle source under a 4-cycle target: times wrap into [0, D) and phase matches."""
    src_period, tgt_period, phase = 1.0, 0.8, 0.3
    src = walk(np.arange(30) / 30)  # one loop, 30 frames at 30 fps (frame 30 == frame 0)
    tt = np.arange(int(4 * tgt_period * 60)) / 60
    tgt = walk(tt / tgt_period + phase)
    m = align_dtw(tgt, 60, src, 30, cyclic=True)
    s = m(tt)
    assert s.min() >= 0.0 and s.max() < src_period
    mapped = walk(s / src_period)
    for d in range(tgt.shape[1]):
        assert np.corrcoef(mapped[:, d], tgt[:, d])[0, 1] > 0.95


def test_align_dtw_rejects_bad_curves():
    """Empty, NaN, constant or mismatched curves raise SolveError."""
    good = walk(np.linspace(0, 2, 60))
    with pytest.raises(SolveError):
        align_dtw(np.zeros((0, 3)), 30, good, 30)
    bad = good.copy()
    bad[5, 1] = np.nan
    with pytest.raises(SolveError, match="frame 5"):
        align_dtw(bad, 30, good, 30)
    with pytest.raises(SolveError, match="constant"):
        align_dtw(np.ones((60, 3)), 30, good, 30)
    with pytest.raises(SolveError, match="dimensions"):
        align_dtw(good[:, :2], 30, good, 30)
    with pytest.raises(ProjectError, match="fps"):
        align_dtw(good, 0, good, 30)


# -- cycles ------------------------------------------------------------------------------------
@settings(max_examples=20, deadline=None)
@given(st.floats(0.4, 2.0), st.sampled_from([24.0, 30.0, 60.0, 120.0]), st.floats(0, 1))
def test_cycle_period_of_sine(period, fps, phase):
    """The period of a sine (with a harmonic) is found within 2%."""
    t = np.arange(int(5 * period * fps)) / fps
    x = np.sin(2 * np.pi * (t / period + phase)) + 0.3 * np.sin(4 * np.pi * t / period)
    p = cycle_period(x, fps)
    assert p is not None and p == pytest.approx(period, rel=0.02)


@pytest.mark.parametrize("smooth", [0.0, 3.0])
def test_cycle_period_of_noise_is_none(smooth):
    """White or smoothed Gaussian noise has no period."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        x = rng.standard_normal((600, 2))
        if smooth:
            x = gaussian_filter1d(x, smooth, axis=0)
        assert cycle_period(x, 30.0) is None


def test_cycle_period_needs_two_cycles_and_ignores_constant():
    """Under two visible cycles or a constant signal there is no period."""
    t = np.arange(45) / 30
    assert cycle_period(np.sin(2 * np.pi * t / 1.0), 30) is None
    assert cycle_period(np.ones(300), 30) is None


def test_align_cycles_recovers_scale_and_offset():
    """A shifted, scaled periodic signal gives back scale and offset (mod the period)."""
    scale, offset, pt = 1.25, 0.3, 1.0
    ps = scale * pt
    tt = np.arange(int(5 * pt * 30)) / 30
    ts = np.arange(int(4 * ps * 60)) / 60
    target = walk(tt / pt)
    source = walk((ts - offset) / ps)  # source(scale * t + offset) == target(t)
    m = align_cycles(target, 30, source, 60)
    assert m.cyclic
    assert m.scale == pytest.approx(scale, rel=0.02)
    got = m(np.array([0.0]))[0]
    assert abs((got - offset + ps / 2) % ps - ps / 2) < 0.02
    assert m.source_duration == pytest.approx(4 * ps, rel=0.03)  # whole cycles: loops in phase


def test_align_cycles_not_periodic_raises():
    """A non-periodic target raises SolveError naming the way out."""
    rng = np.random.default_rng(0)
    with pytest.raises(SolveError, match="target_period"):
        align_cycles(rng.standard_normal((300, 3)), 30, walk(np.arange(300) / 30), 30)


# -- curves ------------------------------------------------------------------------------------
def test_alignment_curves_unit_and_placement_invariant():
    """Curves do not change with units (x100) or with where the character stands."""
    rng = np.random.default_rng(2)
    t = np.arange(90) / 30
    base = rng.uniform(-1, 1, (6, 3)) + [0, 1.0, 0]
    pos = np.repeat(base[None], len(t), 0)
    pos[:, 0, 1] = 0.1 * np.maximum(0, np.sin(2 * np.pi * t))  # two "feet" near the ground
    pos[:, 1, 1] = 0.1 * np.maximum(0, -np.sin(2 * np.pi * t))
    pos[:, :, 0] += 0.8 * t[:, None]  # walking forward
    c = alignment_curves(pos, fps=30)
    assert c.shape == (90, 4)  # the two feet, height and speed each
    np.testing.assert_allclose(alignment_curves(pos * 100 + [5, 7, -3], fps=30), c, atol=1e-9)
    np.testing.assert_allclose(alignment_curves(pos, [0, 1], fps=30), c)
    with pytest.raises(ProjectError, match="indices"):
        alignment_curves(pos, [9])
    with pytest.raises(SolveError, match=r"\[F>=2, J, 3\]"):
        alignment_curves(pos[:, :, :2])


# -- real data ---------------------------------------------------------------------------------
def _walk_curves(style: str):
    try:
        from stylegraft.io.bvh import read_bvh
    except ImportError as exc:  # written in parallel by someone else
        pytest.skip(f"stylegraft.io.bvh.read_bvh is not available yet: {exc}")
    from stylegraft.kinematics import positions

    motion = read_bvh(shared_path("bandai", f"dataset-1_walk_{style}_001.bvh"))
    pos = positions(motion)
    return motion, pos


def test_bandai_gait_period_is_human():
    """The normal walk's foot-height curve has a human gait period (0.9-1.3 s)."""
    motion, pos = _walk_curves("normal")
    foot = motion.skeleton.index("Foot_L")
    p = cycle_period(pos[:, foot, 1], motion.fps)
    assert p is not None and 0.9 <= p <= 1.3
    p_auto = cycle_period(alignment_curves(pos, fps=motion.fps), motion.fps)
    assert p_auto is not None and p_auto == pytest.approx(p, rel=0.05)


def test_bandai_sad_vs_normal_dtw_covers_both():
    """align_dtw of the sad walk onto the normal walk is monotone and spans both clips."""
    normal, pn = _walk_curves("normal")
    sad, ps = _walk_curves("sad")
    m = align_dtw(
        alignment_curves(pn, fps=normal.fps), normal.fps, alignment_curves(ps, fps=sad.fps), sad.fps
    )
    s = m.at_frames(normal.num_frames, normal.fps)
    assert np.all(np.diff(s) > 0)
    assert s[0] == pytest.approx(0.0, abs=1e-9)
    assert s[-1] == pytest.approx(sad.duration, abs=1e-6)
    # the cyclic aligners find the slower sad gait and match its phase well
    mc = align_dtw(alignment_curves(pn), normal.fps, alignment_curves(ps), sad.fps, cyclic=True)
    assert 1.3 < mc.linear_fit()[0] < 1.8
    cycles = align_cycles(alignment_curves(pn), normal.fps, alignment_curves(ps), sad.fps)
    assert 1.3 < cycles.scale < 1.8
