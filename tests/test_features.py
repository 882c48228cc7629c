"""Positional and angle-amplitude features (stylegraft.features), on known answers and Bandai walks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stylegraft import quat
from stylegraft.demo import HUMAN_HEAD, HUMAN_SWING_L, HUMAN_SWING_R, bandai_clip
from stylegraft.errors import SolveError
from stylegraft.features import amplitude_feature, positional_feature, range_and_midpoint
from stylegraft.io import load_motion
from stylegraft.metrics import angle_between_deg
from stylegraft.motion import Motion
from stylegraft.project import GroupSpec, TimingSpec
from stylegraft.skeleton import Skeleton
from stylegraft.transfer import Character, extract_style

PROPS = settings(max_examples=40, deadline=None)
Z = np.array([0.0, 0.0, 1.0])
Y = np.array([0.0, 1.0, 0.0])
LEAD_OFFSET = np.array([0.0, 10.0, 0.0])


# -- a two-joint chain with a known alpha(t) --------------------------------------------------------
def chain_motion(alpha_rad: np.ndarray, fps: float = 30.0, yaw_rad: np.ndarray | None = None,
                 travel: float = 0.0) -> Motion:
    """Root > base > lead; the base turns by ``alpha(t)`` about Z; the root may walk and yaw."""
    sk = Skeleton(("root", "base", "lead"), np.array([-1, 0, 1]),
                  np.array([[0, 0, 0], [0, 50, 0], LEAD_OFFSET], dtype=float))
    f = len(alpha_rad)
    rot = quat.identity((f, 3))
    rot[:, 1] = quat.from_axis_angle(Z, alpha_rad)
    if yaw_rad is not None:
        rot[:, 0] = quat.from_axis_angle(Y, yaw_rad)
    root = np.zeros((f, 3))
    root[:, 2] = travel * np.arange(f) / fps
    return Motion(sk, fps, root, rot)


def expected_direction(alpha_rad: np.ndarray) -> np.ndarray:
    """Unit RV direction of the chain: R_z(alpha) (0, 1, 0)."""
    return np.stack([-np.sin(alpha_rad), np.cos(alpha_rad), np.zeros_like(alpha_rad)], axis=-1)


def test_rv_direction_follows_a_known_alpha():
    """The positional feature's direction is R_z(alpha(t))·RV_0 at every frame, length ratio 1."""
    t = np.arange(120) / 30.0
    alpha = 0.6 * np.sin(2 * np.pi * t) + 0.2 * t
    c = Character.of(chain_motion(alpha))
    rv = c.rv(1, 2)
    feat = positional_feature(rv, rv, np.arange(120.0), LEAD_OFFSET, 30.0, 0.0)
    assert np.allclose(feat.direction, expected_direction(alpha), atol=1e-12)
    assert np.allclose(feat.length_ratio, 1.0, atol=1e-12)
    angle_from_start = np.arccos(np.clip(feat.direction @ feat.direction[0], -1, 1))
    assert np.allclose(angle_from_start, np.abs(alpha - alpha[0]), atol=1e-6)


def test_walking_direction_does_not_leak_into_the_rv_direction():
    """A root that travels and faces any yaw leaves the heading-frame RV equal to R_z(alpha)·RV_0."""
    t = np.arange(150) / 30.0
    alpha = 0.5 * np.sin(2 * np.pi * 0.8 * t)
    for yaw in (-2.5, 0.7, 3.0):
        moving = Character.of(chain_motion(alpha, yaw_rad=np.full_like(t, yaw), travel=120.0))
        assert np.allclose(moving.rv(1, 2) / 10.0, expected_direction(alpha), atol=1e-9)


def test_a_steady_turn_does_not_leak_into_the_rv_direction():
    """While the root turns at a steady rate, the heading frame turns with it (away from the clip ends)."""
    t = np.arange(300) / 30.0
    alpha = 0.5 * np.sin(2 * np.pi * 0.8 * t)
    turning = Character.of(chain_motion(alpha, yaw_rad=0.4 * t, travel=120.0))
    inner = slice(120, 180)  # the heading is low-passed (1 s Gaussian): its ends see the clip's edge
    assert np.allclose(turning.rv(1, 2)[inner] / 10.0, expected_direction(alpha)[inner], atol=1e-6)


@pytest.mark.xfail(strict=True, reason=(
    "groups.heading_rotation low-passes the unwrapped yaw with gaussian_filter1d(mode='nearest'): "
    "on a steady 0.4 rad/s turn the heading lags the body by 9.1 deg at frame 0 (1.9 deg at 1 s), "
    "so the walking direction leaks into the RV near both ends of a turning clip"))
def test_a_steady_turn_does_not_leak_at_the_clip_ends():
    """Even at the first and last frames of a steady turn the heading frame follows the body within 1°."""
    t = np.arange(300) / 30.0
    alpha = 0.5 * np.sin(2 * np.pi * 0.8 * t)
    turning = Character.of(chain_motion(alpha, yaw_rad=0.4 * t, travel=120.0))
    cos = np.sum(unit_rows(turning.rv(1, 2)) * expected_direction(alpha), axis=-1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0


def unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_positional_feature_samples_the_neutral_direction_at_the_matching_time():
    """neutral_direction[k] is the neutral RV at the given fractional neutral frame (linear in between)."""
    alpha_n = np.linspace(0.0, 0.3, 31)
    rv_n = Character.of(chain_motion(alpha_n)).rv(1, 2)
    rv_s = Character.of(chain_motion(np.zeros(11))).rv(1, 2)
    frames = np.linspace(0.0, 30.0, 11)
    feat = positional_feature(rv_s, rv_n, frames, LEAD_OFFSET, 30.0, 0.0)
    assert np.allclose(feat.neutral_direction, expected_direction(np.linspace(0.0, 0.3, 11)), atol=1e-3)
    assert angle_between_deg(feat.mean_neutral, expected_direction(np.array([0.15]))[0]) < 0.1


def test_extract_style_recovers_alpha_ratio_and_offset_of_a_known_chain():
    """extract_style on a chain whose stylized alpha is r·alpha_N + o gives direction R_z(alpha_S), ratio r and offset o."""
    fps, r, o = 30.0, 0.4, 0.15
    t = np.arange(240) / fps
    alpha_n = 0.5 * np.sin(2 * np.pi * t)
    alpha_s = r * alpha_n + o
    neutral, styled = chain_motion(alpha_n, fps), chain_motion(alpha_s, fps)
    groups = {"rv": GroupSpec(joints=["base", "lead"]),
              "swing": GroupSpec(joints=["base"], features=["amplitude"])}
    style = extract_style(neutral, styled, groups, TimingSpec(neutral="scale"), 0.0)
    pos = style.groups["rv"].position
    assert style.groups["rv"].base == "base" and style.groups["rv"].lead == "lead"
    assert np.allclose(pos.direction, expected_direction(alpha_s), atol=1e-12)
    amp = style.groups["swing"].amplitude
    assert amp.ratio == pytest.approx(r, rel=0.01)
    assert amp.offset_rad == pytest.approx(o, abs=0.005)
    assert amp.offset_relative == pytest.approx(o / amp.joints[0].range_neutral_rad, rel=0.01)


# -- range and midpoint ---------------------------------------------------------------------------
def sine(amplitude: float, offset: float, freq_hz: float, fps: float, seconds: float, phase: float = 0.0):
    t = np.arange(int(seconds * fps)) / fps
    return amplitude * np.sin(2 * np.pi * freq_hz * t + phase) + offset


@PROPS
@given(st.floats(0.02, 2.0), st.floats(-1.0, 1.0), st.floats(0.5, 2.0),
       st.sampled_from([24.0, 30.0, 60.0, 120.0]), st.floats(0.0, 2 * np.pi))
def test_range_and_midpoint_of_a_sine_are_twice_its_amplitude_and_its_offset(a, c, f, fps, phase):
    """Unsmoothed, a sine A·sin(2πft)+c gives range 2A and midpoint c (within the sampling error of its peaks)."""
    swing, mid = range_and_midpoint(sine(a, c, f, fps, 4.0, phase), fps, 0.0)
    sampling = 1.0 - np.cos(np.pi * f / fps)  # how far below a peak the nearest sample can be
    assert swing == pytest.approx(2 * a, rel=sampling + 1e-9)
    assert mid == pytest.approx(c, abs=a * sampling + 1e-9)


@PROPS
@given(st.floats(0.1, 1.0), st.floats(-0.5, 0.5), st.integers(0, 10_000))
def test_range_is_robust_to_mocap_noise(a, c, seed):
    """3% white noise on a 1 Hz swing changes the smoothed range by < 3% and the midpoint by < 2% of A."""
    fps, sigma_s, f = 120.0, 0.05, 1.0
    clean = sine(a, c, f, fps, 5.0)
    noisy = clean + np.random.default_rng(seed).normal(0.0, 0.03 * a, clean.shape)
    gain = np.exp(-0.5 * (2 * np.pi * f * sigma_s) ** 2)  # a Gaussian low-pass on a sine
    swing, mid = range_and_midpoint(noisy, fps, sigma_s)
    assert swing == pytest.approx(2 * a * gain, rel=0.03)
    assert mid == pytest.approx(c, abs=0.02 * a)


def test_small_wiggles_do_not_count_as_swings():
    """A 5%-amplitude 7 Hz wiggle on a 1 Hz swing is not taken for extra extrema (prominence threshold)."""
    fps = 120.0
    a = 0.8
    x = sine(a, 0.1, 1.0, fps, 4.0) + sine(0.05 * a, 0.0, 7.0, fps, 4.0)
    swing, mid = range_and_midpoint(x, fps, 0.0)
    assert swing == pytest.approx(2 * a, rel=0.1)
    assert mid == pytest.approx(0.1, abs=0.05 * a)


def test_a_still_curve_has_no_range():
    """A constant angle gives range 0 and its value as the midpoint."""
    assert range_and_midpoint(np.full(90, 0.3), 30.0, 0.05) == (0.0, pytest.approx(0.3))


# -- amplitude ratio ------------------------------------------------------------------------------
def one_joint_rotations(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """[F, 1, 4] local rotations of one joint turning by ``angle`` about ``axis``."""
    return quat.from_axis_angle(axis, angle_rad)[:, None]


unit_axes = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.3).map(lambda v: v / np.linalg.norm(v))


@PROPS
@given(st.floats(0.1, 4.0), st.floats(0.05, 0.6), st.floats(0.7, 1.5), unit_axes)
def test_amplitude_ratio_of_a_scaled_copy_is_the_scale(scale, a, f, axis):
    """A stylized clip swinging ``s`` times as wide as the neutral one about any axis has ratio s and offset 0."""
    fps = 30.0
    base = sine(a, 0.0, f, fps, 4.0)
    ident = quat.identity((len(base), 1))
    feat = amplitude_feature(["j"], one_joint_rotations(axis, base), one_joint_rotations(axis, scale * base),
                             ident, ident[:, 0], fps, fps, 0.05, group="g")
    # 0.2%: a swing under a degree meets the prominence floor, which may drop a partial end swing
    assert feat.ratio == pytest.approx(scale, rel=2e-3)
    sampling = 1.0 - np.cos(np.pi * f / fps)  # sampled peaks miss the true extrema by up to this
    assert abs(feat.offset_rad) <= (1 + scale) * a * sampling + 1e-9
    assert abs(abs(feat.joints[0].axis_local @ axis) - 1.0) < 1e-9


def test_group_ratio_is_the_ratio_of_mean_ranges():
    """Two joints swinging A1, A2 scaled by r1, r2 give the group ratio (r1·A1 + r2·A2) / (A1 + A2) (§4.4 steps 3–5)."""
    fps = 30.0
    a1, a2, r1, r2 = 0.6, 0.2, 0.5, 2.0
    x = sine(1.0, 0.0, 1.0, fps, 4.0)
    neutral = np.concatenate([one_joint_rotations(Z, a1 * x), one_joint_rotations(Z, a2 * x)], axis=1)
    styled = np.concatenate([one_joint_rotations(Z, r1 * a1 * x), one_joint_rotations(Z, r2 * a2 * x)], axis=1)
    ident = quat.identity((len(x), 2))
    feat = amplitude_feature(["a", "b"], neutral, styled, ident, ident[:, 0], fps, fps, 0.0, group="g")
    assert feat.ratio == pytest.approx((r1 * a1 + r2 * a2) / (a1 + a2), rel=0.01)


def test_a_joint_still_in_the_neutral_clip_takes_no_part_in_the_ratio():
    """A joint swinging 1° in the neutral clip (under MIN_SWING_RAD) but 40° in the styled one does
    not count: the group ratio and offset are those of the joints that swing (0.5 here, not ~1.8)."""
    fps = 30.0
    x = sine(1.0, 0.0, 1.0, fps, 4.0)
    still, wide = np.radians(1.0) / 2, np.radians(40.0) / 2
    neutral = np.concatenate([one_joint_rotations(Z, 0.6 * x), one_joint_rotations(Z, still * x)], axis=1)
    styled = np.concatenate([one_joint_rotations(Z, 0.3 * x), one_joint_rotations(Z, wide * x)], axis=1)
    ident = quat.identity((len(x), 2))
    feat = amplitude_feature(["swings", "still"], neutral, styled, ident, ident[:, 0], fps, fps, 0.0, group="g")
    assert feat.ratio == pytest.approx(0.5, rel=0.01)
    assert [j.joint for j in feat.joints] == ["swings", "still"]  # still listed, for the report


def test_near_zero_neutral_range_is_a_clear_error_naming_the_group():
    """A neutral clip that barely moves (0.2°) makes the ratio undefined: SolveError naming the group and joint."""
    fps = 30.0
    x = sine(1.0, 0.0, 1.0, fps, 3.0)
    ident = quat.identity((len(x), 1))
    with pytest.raises(SolveError, match=r"group 'arms'.*barely moves.*Elbow"):
        amplitude_feature(["Elbow"], one_joint_rotations(Z, np.radians(0.1) * x),
                          one_joint_rotations(Z, 0.5 * x), ident, ident[:, 0], fps, fps, 0.05, group="arms")


# -- real Bandai walks ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bandai_styles():
    """Callable style -> Style of the bundled Bandai walk with the demo's head and arm-swing groups."""
    neutral = load_motion(bandai_clip("normal"))
    groups = {"head": GroupSpec(**HUMAN_HEAD), "swing_L": GroupSpec(**HUMAN_SWING_L),
              "swing_R": GroupSpec(**HUMAN_SWING_R)}
    cache = {}

    def get(style: str):
        if style not in cache:
            cache[style] = extract_style(neutral, load_motion(bandai_clip(style)), groups, TimingSpec(), 0.05)
        return cache[style]

    return get


def test_sad_arms_swing_about_a_quarter_as_wide(bandai_styles):
    """On the Bandai walks the sad arms swing 0.2–0.35× as wide as the neutral ones (about 0.27 on average)."""
    style = bandai_styles("sad")
    ratios = [style.groups[g].amplitude.ratio for g in ("swing_L", "swing_R")]
    assert all(0.2 <= r <= 0.35 for r in ratios), ratios
    assert np.mean(ratios) == pytest.approx(0.29, abs=0.04)


def test_angry_arms_swing_wider(bandai_styles):
    """The angry arms swing wider than the neutral ones (ratio > 1.2 on both sides)."""
    style = bandai_styles("angry")
    assert all(style.groups[g].amplitude.ratio > 1.2 for g in ("swing_L", "swing_R"))


@pytest.mark.parametrize(("style", "degrees"), [("sad", 8.0), ("tired", 35.0)])
def test_head_posture_shift_of_the_bandai_walks(bandai_styles, style, degrees):
    """The stylized head RV's mean direction leaves the neutral one by about 8° (sad) and 35° (tired), ±3°."""
    pos = bandai_styles(style).groups["head"].position
    assert angle_between_deg(pos.mean_styled, pos.mean_neutral) == pytest.approx(degrees, abs=3.0)


def test_bundled_clips_are_the_shared_bandai_clips(bandai):
    """The clips bundled for the demo are byte-identical to ../shared/data/bandai (when it is present)."""
    for style in ("normal", "sad", "angry", "proud", "tired"):
        assert bandai("walk", style).read_bytes() == bandai_clip(style).read_bytes()


def test_sad_head_on_the_shared_bandai_clips(bandai):
    """The sad head posture shift measured directly on ../shared/data/bandai is 8° ± 3°."""
    neutral, sad = load_motion(bandai("walk", "normal")), load_motion(bandai("walk", "sad"))
    style = extract_style(neutral, sad, {"head": GroupSpec(**HUMAN_HEAD)}, TimingSpec(), 0.05)
    pos = style.groups["head"].position
    assert angle_between_deg(pos.mean_styled, pos.mean_neutral) == pytest.approx(8.0, abs=3.0)
