"""Temporal alignment: a time map from the target clip's time to the source clip's time.

The paper aligns the stylized source, the neutral source and the neutral target by hand with
sliders that scale timing (Section 6) and suggests Dynamic Time Warping or matching gait cycles as
the automatic alternative (Section 8). This module provides all three as one object, a
:class:`TimeMap`: a monotone piecewise-linear function ``source_t = map(target_t)`` in seconds.

* :func:`scale_offset` -- the paper's sliders: ``source_t = scale * target_t + offset``.
* :func:`align_dtw` -- DTW on per-clip z-normalized feature curves, turned into a smooth,
  strictly increasing map; for cyclic clips the source is tiled and matched open-begin/open-end.
* :func:`align_cycles` -- gait-cycle matching: ``scale = source_period / target_period`` from
  :func:`cycle_period` (autocorrelation) and the offset that maximizes the cross-correlation.
* :func:`alignment_curves` -- skeleton- and unit-independent curves (near-ground joint heights and
  speeds divided by the character's size) to feed the two automatic aligners.

**The reverse process.** The paper notes that after the style transfer "the reverse process can be
performed", i.e. the target is put back on its own timing. We never retime the target at all:
the map goes *from* target time *to* source time, so for every target frame ``k`` the source
features (and the neutral source) are simply sampled at ``map(k / target_fps)`` (see
:meth:`TimeMap.at_frames`). The result therefore keeps every frame and the exact timing of the
original target; this sampling IS the paper's reverse process.

**Cyclic clips.** When ``cyclic`` is set, the source is a loop of length ``source_duration``
seconds: source times wrap into ``[0, source_duration)`` so a short source cycle repeats under a
long target. For a loop of ``Fs`` frames whose frame ``Fs`` would equal frame 0 this length is
``Fs / fps`` (the default of :func:`align_dtw`); times in the last frame interval then sample the
clip's last frame (``Motion.sample`` clamps). Non-cyclic maps clamp into ``[0, source_duration]``.

Everything here is pure numpy/scipy, with no file or UI code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks
from scipy.spatial.distance import cdist

from .errors import ProjectError, SolveError

__all__ = [
    "TimeMap",
    "align_cycles",
    "align_dtw",
    "alignment_curves",
    "cycle_period",
    "dtw",
    "scale_offset",
]

# Frame rate the automatic aligners resample both clips to (gait content is far below 15 Hz),
# and the largest DTW cost matrix they build before lowering that rate.
ALIGN_RATE = 30.0
MAX_DTW_CELLS = 4_000_000
# Smallest local slope d(source)/d(target) an automatic map may have: keeps it invertible.
MIN_SLOPE = 0.05


# -- the map ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TimeMap:
    """Monotone piecewise-linear map from target time (s) to source time (s).

    ``target_s`` and ``source_s`` are the knots (both strictly increasing, at least two); between
    knots the map is linear and beyond them it continues with the first/last segment's slope.
    ``source_s`` is *unwrapped*: for cyclic maps it may run past ``source_duration`` and
    :meth:`__call__` wraps it, for non-cyclic maps :meth:`__call__` clamps it.
    """

    target_s: np.ndarray
    source_s: np.ndarray
    cyclic: bool
    source_duration: float

    def __post_init__(self) -> None:
        t = np.array(self.target_s, dtype=np.float64).reshape(-1)
        s = np.array(self.source_s, dtype=np.float64).reshape(-1)
        if t.shape != s.shape or t.size < 2:
            raise SolveError(
                f"a time map needs two or more matching knots, got {t.size} target and "
                f"{s.size} source times"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(s))):
            raise SolveError("time map knots must be finite numbers (got NaN or infinity)")
        if np.any(np.diff(t) <= 0) or np.any(np.diff(s) <= 0):
            raise SolveError("time map knots must be strictly increasing in both target and source")
        d = float(self.source_duration)
        if not (math.isfinite(d) and d > 0):
            raise SolveError(f"source_duration must be a positive number of seconds, got {d}")
        t.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "target_s", t)
        object.__setattr__(self, "source_s", s)
        object.__setattr__(self, "cyclic", bool(self.cyclic))
        object.__setattr__(self, "source_duration", d)

    # evaluation
    def unwrapped(self, target_times_s: np.ndarray) -> np.ndarray:
        """Source times before wrapping/clamping (linear extrapolation beyond the knots)."""
        return _pwl(np.asarray(target_times_s, dtype=np.float64), self.target_s, self.source_s)

    def __call__(self, target_times_s: np.ndarray) -> np.ndarray:
        """Source times for target times: wrapped into ``[0, source_duration)`` when cyclic,
        clamped into ``[0, source_duration]`` otherwise."""
        u = self.unwrapped(target_times_s)
        if not self.cyclic:
            return np.clip(u, 0.0, self.source_duration)
        w = np.mod(u, self.source_duration)
        return np.where(w >= self.source_duration, 0.0, w)  # mod of a tiny negative rounds up

    def at_frames(self, num_frames: int, fps: float) -> np.ndarray:
        """Source times for target frames ``0 .. num_frames-1`` at ``fps`` (the reverse process)."""
        return self(np.arange(int(num_frames)) / float(fps))

    def inverse(self, source_times_s: np.ndarray) -> np.ndarray:
        """Target times of (unwrapped) source times: ``inverse(unwrapped(t)) == t`` exactly.

        For non-cyclic maps this undoes :meth:`__call__` wherever it does not clamp. For cyclic
        maps pass unwrapped source times (``s + n * source_duration`` picks the ``n``-th loop).
        """
        return _pwl(np.asarray(source_times_s, dtype=np.float64), self.source_s, self.target_s)

    def compose(self, other: TimeMap) -> TimeMap:
        """The map ``t -> self(other(t))``: ``other`` is applied first.

        Use it to chain a retiming of the target (``other``: new target time -> old target time)
        with this alignment. The composition is exact on the unwrapped piecewise-linear maps;
        ``other`` must be non-cyclic (a wrapped inner map is not monotone) and its clamping is not
        applied. The result wraps/clamps like ``self``.
        """
        if other.cyclic:
            raise SolveError("cannot compose with a cyclic inner map: use it as the outer map")
        knots = np.concatenate([other.target_s, other.inverse(self.target_s)])
        knots = np.unique(knots)
        keep = np.concatenate([[True], np.diff(knots) > 1e-12 * max(1.0, np.abs(knots).max())])
        knots = knots[keep]
        return TimeMap(
            knots, self.unwrapped(other.unwrapped(knots)), self.cyclic, self.source_duration
        )

    # summaries
    @property
    def scale(self) -> float:
        """Mean slope d(source)/d(target) over the knots (the slider's scale)."""
        return float(
            (self.source_s[-1] - self.source_s[0]) / (self.target_s[-1] - self.target_s[0])
        )

    def linear_fit(self) -> tuple[float, float]:
        """Least-squares ``(scale, offset)`` of the unwrapped map on a uniform target grid:
        the slider values closest to this map."""
        t = np.linspace(self.target_s[0], self.target_s[-1], 512)
        a, b = np.polyfit(t, self.unwrapped(t), 1)
        return float(a), float(b)

    def __repr__(self) -> str:
        return (
            f"TimeMap({self.target_s.size} knots, target {self.target_s[0]:.3f}..{self.target_s[-1]:.3f} s"
            f" -> source {self.source_s[0]:.3f}..{self.source_s[-1]:.3f} s, scale {self.scale:.4f},"
            f" cyclic={self.cyclic}, source_duration={self.source_duration:.4f})"
        )


def _pwl(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation with linear extrapolation by the end segments."""
    y = np.interp(x, xp, fp)
    lo, hi = x < xp[0], x > xp[-1]
    if np.any(lo):
        y = np.where(lo, fp[0] + (x - xp[0]) * (fp[1] - fp[0]) / (xp[1] - xp[0]), y)
    if np.any(hi):
        y = np.where(hi, fp[-1] + (x - xp[-1]) * (fp[-1] - fp[-2]) / (xp[-1] - xp[-2]), y)
    return y


def scale_offset(
    scale: float, offset_s: float, source_duration: float, cyclic: bool = False
) -> TimeMap:
    """The paper's timing sliders: ``source_t = scale * target_t + offset_s`` (seconds).

    ``scale > 1`` plays the source faster under the target. Bad slider values raise
    :class:`ProjectError`.
    """
    for name, v in (("scale", scale), ("offset", offset_s), ("source_duration", source_duration)):
        if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            raise ProjectError(f"time alignment {name} must be a finite number, got {v!r}")
    if scale <= 0:
        raise ProjectError(f"time alignment scale must be > 0 (1 keeps the timing), got {scale}")
    if source_duration <= 0:
        raise ProjectError(f"source_duration must be > 0 seconds, got {source_duration}")
    return TimeMap(
        np.array([0.0, 1.0]), np.array([offset_s, offset_s + scale]), cyclic, float(source_duration)
    )


# -- dynamic time warping ---------------------------------------------------------------------
# Sakoe-Chiba slope-constrained patterns P=1: steps (1,1), (1,2), (2,1), the latter two through one
# intermediate cell. No step moves along one sequence only, so there are no degenerate long
# horizontal/vertical runs, the local slope stays within [1/2, 2], and every step advances the row:
# row i depends on rows i-1 and i-2 only, so each row is a handful of vectorized numpy operations.
# Weights: (diag, (1,2) intermediate, (1,2) end, (2,1) intermediate, (2,1) end).
_SYMMETRIC_P1 = (2.0, 2.0, 1.0, 2.0, 1.0)  # total weight ~ N + M for every corner-to-corner path
_ASYMMETRIC_P1 = (1.0, 0.5, 0.5, 1.0, 1.0)  # total weight ~ N: open begin/end ends are comparable


def dtw(
    a: np.ndarray,
    b: np.ndarray,
    band: float | None = None,
    *,
    open_begin: bool = False,
    open_end: bool = False,
) -> np.ndarray:
    """Dynamic time warping path between ``a [N, D]`` and ``b [M, D]`` (Euclidean frame cost).

    Returns ``(K, 2)`` int pairs ``(i, j)``, monotone with unit steps, from ``(0, 0)`` to
    ``(N-1, M-1)``. Step pattern: Sakoe-Chiba symmetric P=1 (slope between 1/2 and 2; lengths
    must not differ by more than 2x). ``band`` is a Sakoe-Chiba window: cells further than
    ``band * max(N, M)`` frames from the straight corner-to-corner line are excluded.

    ``open_begin``/``open_end`` (subsequence DTW: the path may start anywhere on ``b``'s row 0 /
    end anywhere on row ``N-1``) switch to the asymmetric P=1 pattern, whose total weight depends
    on ``N`` only so different start and end points compare fairly; ``band`` needs closed ends.
    """
    a, b = _as_curves(a, "dtw input a"), _as_curves(b, "dtw input b")
    if a.shape[1] != b.shape[1]:
        raise SolveError(f"dtw inputs need the same dimension, got {a.shape[1]} and {b.shape[1]}")
    n, m = len(a), len(b)
    if band is not None and (open_begin or open_end):
        raise ProjectError("a Sakoe-Chiba band needs closed ends (open_begin/open_end off)")
    band_mask = _band_mask(n, m, band)
    cost = cdist(a, b)
    if not (open_begin or open_end):
        _check_lengths(n, m)
    start = np.arange(m) if open_begin else np.array([0])
    return _dtw_path(cost, start, open_end, open_begin or open_end, band_mask)


def _band_mask(n: int, m: int, band: float | None) -> np.ndarray | None:
    """Cells within ``band * max(n, m)`` frames of the corner-to-corner line (None: all)."""
    if band is None:
        return None
    if not (isinstance(band, (int, float, np.floating)) and math.isfinite(band) and 0 < band <= 1):
        raise ProjectError(f"dtw band is a fraction of the longer length in (0, 1], got {band!r}")
    if n < 2 or m < 2:
        return None
    line = np.arange(n)[:, None] * ((m - 1) / (n - 1))
    return np.abs(np.arange(m)[None, :] - line) <= max(band * max(n, m), 1.0)


def _check_lengths(n: int, m: int) -> None:
    if n > 1 and m > 1 and (m - 1 > 2 * (n - 1) or n - 1 > 2 * (m - 1)):
        raise SolveError(
            f"sequences of {n} and {m} frames differ by more than 2x: slope-constrained DTW cannot "
            "align them; set an approximate scale first (scale_offset) or treat the clips as cyclic"
        )


def _dtw_path(
    cost: np.ndarray,
    start_cols: np.ndarray,
    open_end: bool,
    asymmetric: bool,
    band_mask: np.ndarray | None = None,
) -> np.ndarray:
    n, m = cost.shape
    if band_mask is not None:
        cost = np.where(band_mask, cost, np.inf)
    if n == 1 or m == 1:  # only one feasible shape of path
        if n == 1 and (open_end or len(start_cols) > 1):
            j = int(start_cols[np.argmin(cost[0, start_cols])])
            return np.array([[0, j]], dtype=np.int64)
        return np.stack(
            np.broadcast_arrays(np.arange(n)[:, None], np.arange(m)[None, :]), -1
        ).reshape(-1, 2)
    w1, w2a, w2b, w3a, w3b = _ASYMMETRIC_P1 if asymmetric else _SYMMETRIC_P1
    # Forward pass, one row at a time (every step advances the row): only the accumulated costs
    # are stored; the backward pass recomputes the three candidates of the cells it visits.
    acc = np.empty((n, m))
    acc[0] = np.inf
    acc[0, start_cols] = cost[0, start_cols]
    t1, t2 = np.empty(m), np.empty(m)
    for i in range(1, n):
        row, ci, p = acc[i], cost[i], acc[i - 1]
        row[0] = np.inf
        np.multiply(ci, w1, out=t1)  # (1,1) from (i-1, j-1)
        np.add(p[:-1], t1[1:], out=row[1:])
        np.multiply(ci, w2b, out=t1)  # (1,2) from (i-1, j-2) through (i, j-1)
        np.multiply(ci, w2a, out=t2)
        t1[2:] += t2[1:-1]
        t1[2:] += p[:-2]
        np.minimum(row[2:], t1[2:], out=row[2:])
        if i >= 2:  # (2,1) from (i-2, j-1) through (i-1, j)
            np.multiply(cost[i - 1], w3a, out=t2)
            t2 += ci * w3b
            t2[1:] += acc[i - 2, :-1]
            np.minimum(row[1:], t2[1:], out=row[1:])
    j = int(np.argmin(acc[n - 1])) if open_end else m - 1
    if not np.isfinite(acc[n - 1, j]):
        raise SolveError(
            f"no DTW path joins the corners of a {n}x{m} cost matrix: the band is too narrow or "
            "the lengths are incompatible with slope-constrained steps"
        )
    i = n - 1
    path = [(i, j)]
    inf = math.inf
    while i > 0:
        c = cost[i, j]
        diag = acc[i - 1, j - 1] + w1 * c if j >= 1 else inf
        right = (w2b * c + w2a * cost[i, j - 1]) + acc[i - 1, j - 2] if j >= 2 else inf
        up = (w3a * cost[i - 1, j] + w3b * c) + acc[i - 2, j - 1] if i >= 2 and j >= 1 else inf
        if diag <= right and diag <= up:
            i, j = i - 1, j - 1
            path.append((i, j))
        elif right <= up:
            path.append((i, j - 1))
            i, j = i - 1, j - 2
            path.append((i, j))
        else:
            path.append((i - 1, j))
            i, j = i - 2, j - 1
            path.append((i, j))
    return np.array(path[::-1], dtype=np.int64)


# -- automatic alignment ----------------------------------------------------------------------
def align_dtw(
    target_curves: np.ndarray,
    target_fps: float,
    source_curves: np.ndarray,
    source_fps: float,
    cyclic: bool = False,
    *,
    source_period: float | None = None,
    band: float | None = None,
    smooth_s: float = 0.1,
) -> TimeMap:
    """Time map from DTW of feature curves (``[F, D]`` each, e.g. :func:`alignment_curves`).

    Both clips are low-passed and resampled to a common rate (at most 30 Hz, lower for very long
    clips), each curve dimension is z-normalized per clip (so units and body sizes do not matter),
    and DTW (slope 1/2..2) gives a frame path. The map takes the mean source time of each target
    frame, smooths it with a Gaussian of ``smooth_s`` seconds and makes it strictly increasing
    (local slope >= 0.05).

    Non-cyclic: closed-end DTW, so the map runs from (0, 0) to (target duration, source
    duration); the durations must not differ by more than 2x. ``band`` (a Sakoe-Chiba window as a
    fraction of the longer clip) applies here only.

    Cyclic: the source is a loop of ``source_period`` seconds (default ``Fs / source_fps``). It is
    tiled to cover twice the target plus one loop and matched with open-begin (start within the
    first loop) and open-end DTW, so the target consumes as many loops as its content needs; the
    map wraps modulo ``source_period``.
    """
    tc = _as_curves(target_curves, "target curves")
    sc = _as_curves(source_curves, "source curves")
    if tc.shape[1] != sc.shape[1]:
        raise SolveError(
            f"target curves have {tc.shape[1]} dimensions but source curves {sc.shape[1]}"
        )
    tfps, sfps = _fps(target_fps, "target"), _fps(source_fps, "source")
    if len(tc) < 2 or len(sc) < 2:
        raise SolveError("alignment needs at least two frames in each clip")
    if not (math.isfinite(smooth_s) and smooth_s >= 0):
        raise ProjectError(f"smooth_s must be >= 0 seconds, got {smooth_s}")
    t_dur = (len(tc) - 1) / tfps
    rate = min(ALIGN_RATE, tfps, sfps)

    if not cyclic:
        s_dur = (len(sc) - 1) / sfps
        rate = min(rate, math.sqrt(MAX_DTW_CELLS / max(t_dur * s_dur, 1e-12)))
        n, m = max(2, round(t_dur * rate) + 1), max(2, round(s_dur * rate) + 1)
        _check_lengths(n, m)
        tz = _zscore(_resample(tc, tfps, np.linspace(0, t_dur, n)), "target")
        sz = _zscore(_resample(sc, sfps, np.linspace(0, s_dur, m)), "source")
        mask = _band_mask(n, m, band)
        path = _dtw_path(cdist(tz, sz), np.array([0]), False, False, mask)
        t_knots = np.linspace(0, t_dur, n)
        s_idx = _mean_per_row(path, n)
        s_knots = _smooth_monotone(
            s_idx * (s_dur / (m - 1)), smooth_s * rate, MIN_SLOPE * t_dur / (n - 1)
        )
        s_knots = (s_knots - s_knots[0]) * (s_dur / (s_knots[-1] - s_knots[0]))
        return TimeMap(t_knots, s_knots, False, s_dur)

    period = len(sc) / sfps if source_period is None else float(source_period)
    if not (math.isfinite(period) and 0 < period <= len(sc) / sfps + 1e-9):
        raise ProjectError(
            f"source_period must be in (0, {len(sc) / sfps:.4f}] s (the clip's length), got {source_period}"
        )
    copies = math.ceil(2 * t_dur / period) + 2
    rate = min(rate, math.sqrt(MAX_DTW_CELLS / max(t_dur * copies * period, 1e-12)))
    n = max(2, round(t_dur * rate) + 1)
    per = max(round(period * rate), 2)  # source samples per loop
    tz = _zscore(_resample(tc, tfps, np.linspace(0, t_dur, n)), "target")
    ds = period / per
    sz = _zscore(_resample_loop(sc, sfps, period, np.arange(copies * per) * ds), "source")
    path = _dtw_path(cdist(tz, sz), np.arange(per), True, True)
    s_knots = _smooth_monotone(
        _mean_per_row(path, n) * ds, smooth_s * rate, MIN_SLOPE * t_dur / (n - 1)
    )
    return TimeMap(np.linspace(0, t_dur, n), s_knots, True, period)


def _mean_per_row(path: np.ndarray, n: int) -> np.ndarray:
    """Mean column index of the path cells in each row ``0 .. n-1``."""
    total = np.bincount(path[:, 0], weights=path[:, 1].astype(np.float64), minlength=n)
    count = np.bincount(path[:, 0], minlength=n)
    return total / count


def _smooth_monotone(s: np.ndarray, sigma: float, min_step: float) -> np.ndarray:
    """Gaussian smoothing (odd reflection keeps the ends) then ``s[k] >= s[k-1] + min_step``."""
    if sigma > 0.3 and len(s) > 2:
        pad = min(len(s) - 1, math.ceil(4 * sigma))
        padded = np.pad(s, pad, mode="reflect", reflect_type="odd")
        s = gaussian_filter1d(padded, sigma, mode="nearest")[pad : pad + len(s)]
    ramp = np.arange(len(s)) * min_step
    return np.maximum.accumulate(s - ramp) + ramp


def cycle_period(
    curves: np.ndarray,
    fps: float,
    *,
    min_period_s: float = 0.25,
    max_period_s: float | None = None,
    min_correlation: float = 0.5,
    min_prominence: float = 0.3,
) -> float | None:
    """Dominant period (s) of a periodic signal ``[F, D]`` by autocorrelation; ``None`` if none.

    Each dimension is linearly detrended and z-normalized; the unbiased autocorrelations are
    averaged over dimensions (1 at lag 0). The period is the first local maximum at a lag of at
    least ``min_period_s`` whose correlation is at least ``min_correlation``, whose prominence is at
    least ``min_prominence`` and which reaches 85% of the highest such peak (so a weak half-period
    echo is skipped), refined to sub-frame precision by a parabola. Lags are searched up to
    ``max_period_s`` (default: half the clip, i.e. at least two cycles must be visible).
    """
    x = _as_curves(curves, "cycle curves")
    fps = _fps(fps, "curve")
    f = len(x)
    max_lag = f // 2 if max_period_s is None else min(f - 2, math.floor(max_period_s * fps))
    min_lag = max(2, math.ceil(min_period_s * fps))
    if f < 8 or max_lag <= min_lag:
        return None
    t = np.arange(f, dtype=np.float64)
    x = x - np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyfit(t, x, 1)).T
    std = x.std(axis=0)
    live = std > 1e-9 * max(1.0, float(np.abs(x).max()))
    if not np.any(live):
        return None
    x = x[:, live] / std[live]
    size = 1 << math.ceil(math.log2(2 * f))
    spec = np.fft.rfft(x, size, axis=0)
    ac = np.fft.irfft((spec * spec.conj()).real, size, axis=0)[:f].sum(axis=1)
    ac = ac / (np.arange(f, 0, -1) * x.shape[1])
    r = ac[: max_lag + 2]
    peaks, _ = find_peaks(r, height=min_correlation, prominence=min_prominence)
    peaks = peaks[(peaks >= min_lag) & (peaks <= max_lag)]
    if peaks.size == 0:
        return None
    lag = int(peaks[np.argmax(r[peaks] >= 0.85 * r[peaks].max())])
    y0, y1, y2 = r[lag - 1], r[lag], r[lag + 1]
    den = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float((lag + np.clip(frac, -0.5, 0.5)) / fps)


def align_cycles(
    target_curves: np.ndarray,
    target_fps: float,
    source_curves: np.ndarray,
    source_fps: float,
    *,
    target_period: float | None = None,
    source_period: float | None = None,
) -> TimeMap:
    """Gait-cycle matching: a cyclic linear map ``source_t = scale * target_t + offset``.

    ``scale = source_period / target_period`` (periods from :func:`cycle_period` unless given);
    ``offset`` in ``[0, source_period)`` maximizes the cross-correlation between the z-normalized
    target curves and the source curves sampled through the map. The map wraps modulo the whole
    number of source cycles in the source clip, so looping stays in phase.
    """
    tc = _as_curves(target_curves, "target curves")
    sc = _as_curves(source_curves, "source curves")
    if tc.shape[1] != sc.shape[1]:
        raise SolveError(
            f"target curves have {tc.shape[1]} dimensions but source curves {sc.shape[1]}"
        )
    tfps, sfps = _fps(target_fps, "target"), _fps(source_fps, "source")
    periods = []
    for name, c, fps, given in (
        ("target", tc, tfps, target_period),
        ("source", sc, sfps, source_period),
    ):
        p = cycle_period(c, fps) if given is None else float(given)
        if p is None:
            raise SolveError(
                f"the {name} curves show no periodic cycle: pass {name}_period, or use align_dtw "
                "or scale_offset"
            )
        if not (math.isfinite(p) and p > 0):
            raise ProjectError(f"{name}_period must be a positive number of seconds, got {given}")
        periods.append(p)
    pt, ps = periods
    scale = ps / pt
    loop = len(sc) / sfps
    wrap = ps * max(1, math.floor(loop / ps + 1e-6))

    tz = _zscore(tc, "target")
    sz = _zscore(sc, "source")
    if len(tz) > 2000:  # subsample long targets: the correlation needs no more
        keep = np.linspace(0, len(tz) - 1, 2000).round().astype(int)
    else:
        keep = np.arange(len(tz))
    tt = keep / tfps
    n_off = int(min(512, max(64, math.ceil(ps * sfps * 4))))
    offsets = np.arange(n_off) * (ps / n_off)
    times = np.mod(scale * tt[None, :] + offsets[:, None], wrap)  # [C, K]
    src_t = np.arange(len(sz)) / sfps
    corr = np.zeros(n_off)
    for d in range(tz.shape[1]):
        corr += (np.interp(times, src_t, sz[:, d]) * tz[keep, d][None, :]).mean(axis=1)
    c = int(np.argmax(corr))
    y0, y1, y2 = corr[c - 1], corr[c], corr[(c + 1) % n_off]
    den = y0 - 2 * y1 + y2
    frac = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0
    offset = float(np.mod((c + frac) * ps / n_off, ps))
    return scale_offset(scale, offset, wrap, cyclic=True)


# -- curves -----------------------------------------------------------------------------------
def alignment_curves(
    pos_world: np.ndarray,
    joints: list[int] | np.ndarray | None = None,
    *,
    fps: float | None = None,
    up_axis: int = 1,
) -> np.ndarray:
    """Curves ``[F, 2K]`` for timing alignment from world positions ``[F, J, 3]``.

    For each of the ``K`` chosen joints (feet or other limb ends): its height above the clip's
    lowest point of those joints, then (columns ``K..2K-1``) its speed relative to the body's
    centroid (the mean of all joints, so walking forward or in place look alike). Both are divided
    by the character's size (median over frames of the pose's largest extent), so skeletons and
    units compare; speeds are per second when ``fps`` is given, else per frame (the aligners
    z-normalize anyway).

    ``joints=None`` picks the near-ground joints: those whose mean height is within 10% of the size
    of the lowest one, skipping joints whose height barely moves (a floor-projected root), i.e.
    the feet of a biped or quadruped.
    """
    p = np.asarray(pos_world, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 2 or p.shape[1] < 1:
        raise SolveError(f"alignment curves need world positions [F>=2, J, 3], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise SolveError("world positions contain NaN or infinity")
    if up_axis not in (0, 1, 2):
        raise ProjectError(f"up_axis must be 0, 1 or 2, got {up_axis}")
    ext = np.ptp(p, axis=1).max(axis=1)
    size = float(np.median(ext))
    size = size if size > 0 else 1.0
    h = p[:, :, up_axis]
    if joints is None:
        mean_h = h.mean(axis=0)
        near = np.nonzero(mean_h <= mean_h.min() + 0.1 * size)[0]
        moving = near[h[:, near].std(axis=0) > 0.005 * size]
        sel = moving if moving.size else near
    else:
        sel = np.asarray(list(joints), dtype=np.int64).reshape(-1)
        if sel.size == 0 or np.any((sel < 0) | (sel >= p.shape[1])):
            raise ProjectError(
                f"alignment joints must be indices in 0..{p.shape[1] - 1}, got {list(joints)}"
            )
    height = (h[:, sel] - h[:, sel].min()) / size
    rel = p[:, sel] - p.mean(axis=1, keepdims=True)
    speed = np.linalg.norm(np.gradient(rel, axis=0), axis=2) / size
    if fps is not None:
        speed = speed * _fps(fps, "curve")
    return np.concatenate([height, speed], axis=1)


# -- helpers ----------------------------------------------------------------------------------
def _as_curves(x: np.ndarray, what: str) -> np.ndarray:
    c = np.asarray(x, dtype=np.float64)
    if c.ndim == 1:
        c = c[:, None]
    if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] == 0:
        raise SolveError(
            f"{what} must be a non-empty [frames, dims] array, got shape {np.shape(x)}"
        )
    if not np.all(np.isfinite(c)):
        bad = int(np.nonzero(~np.all(np.isfinite(c), axis=1))[0][0])
        raise SolveError(f"{what} contain NaN or infinity (first at frame {bad})")
    return c


def _fps(fps: float, what: str) -> float:
    try:
        v = float(fps)
    except (TypeError, ValueError):
        raise ProjectError(f"{what} fps must be a number, got {fps!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ProjectError(f"{what} fps must be > 0, got {fps!r}")
    return v


def _zscore(x: np.ndarray, what: str) -> np.ndarray:
    """Per-dimension z-score; constant dimensions become 0, all-constant curves are an error."""
    std = x.std(axis=0)
    live = std > 1e-9 * max(1.0, float(np.abs(x).max()))
    if not np.any(live):
        raise SolveError(
            f"the {what} curves are constant: there is no timing to align; use scale_offset"
        )
    z = np.zeros_like(x)
    z[:, live] = (x[:, live] - x[:, live].mean(axis=0)) / std[live]
    return z


def _lowpass(x: np.ndarray, fps: float, rate: float, mode: str) -> np.ndarray:
    ratio = fps / rate
    return gaussian_filter1d(x, 0.5 * ratio, axis=0, mode=mode) if ratio > 1.25 else x


def _resample(x: np.ndarray, fps: float, times: np.ndarray) -> np.ndarray:
    """Curves at ``times`` (linear, after an anti-alias blur when downsampling)."""
    rate = 1.0 / (times[1] - times[0]) if len(times) > 1 else fps
    y = _lowpass(x, fps, rate, "nearest")
    src = np.arange(len(x)) / fps
    return np.stack([np.interp(times, src, y[:, d]) for d in range(x.shape[1])], axis=1)


def _resample_loop(x: np.ndarray, fps: float, period: float, times: np.ndarray) -> np.ndarray:
    """A loop of ``period`` seconds (frame times < period, then back to frame 0) at ``times``."""
    rate = 1.0 / (times[1] - times[0])
    src = np.arange(len(x)) / fps
    use = src < period - 1e-9
    exact = abs(period - len(x) / fps) < 1e-9
    y = _lowpass(x[use], fps, rate, "wrap" if exact else "nearest")
    xp = np.concatenate([src[use], [period]])
    tm = np.mod(times, period)
    return np.stack(
        [np.interp(tm, xp, np.append(y[:, d], y[0, d])) for d in range(x.shape[1])], axis=1
    )
