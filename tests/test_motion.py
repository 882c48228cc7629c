"""Motion validation, slicing, sampling, resampling, concatenation and local translations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from stylegraft import quat
from stylegraft.errors import StylegraftError
from stylegraft.motion import Motion, concatenate
from stylegraft.skeleton import Skeleton

PROPS = settings(max_examples=30, deadline=None)
SK = Skeleton(
    names=("root", "a", "b"),
    parents=np.array([-1, 0, 1]),
    offsets=np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [3.0, 0.0, 0.0]]),
)


def make_motion(
    frames: int, fps: float = 30.0, seed: int = 0, with_pos: bool = False, name: str = "clip"
):
    rng = np.random.default_rng(seed)
    rot = quat.make_continuous(quat.normalize(rng.normal(size=(frames, 3, 4))))
    pos = rng.normal(size=(frames, 3, 3)) if with_pos else None
    return Motion(SK, fps, rng.normal(size=(frames, 3)), rot, pos, name=name)


def assert_same_rotation(a, b, atol=1e-12):
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a, sign * b, rtol=0, atol=atol)


# -- validation ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "rot_shape, root_shape, pos_shape, fps, match",
    [
        ((5, 3, 3), (5, 3), None, 30, r"rot_local must be \[F, 3, 4\], got \(5, 3, 3\)"),
        ((5, 4, 4), (5, 3), None, 30, r"rot_local must be \[F, 3, 4\]"),
        ((3, 4), (5, 3), None, 30, r"rot_local must be \[F, 3, 4\]"),
        ((5, 3, 4), (6, 3), None, 30, r"root_pos must be \[5, 3\], got \(6, 3\)"),
        ((5, 3, 4), (5, 2), None, 30, r"root_pos must be \[5, 3\]"),
        ((5, 3, 4), (5,), None, 30, r"root_pos must be \[5, 3\]"),
        ((5, 3, 4), (5, 3), (5, 3, 2), 30, r"pos_local must be \[5, 3, 3\], got \(5, 3, 2\)"),
        ((5, 3, 4), (5, 3), (4, 3, 3), 30, r"pos_local must be \[5, 3, 3\]"),
        ((0, 3, 4), (0, 3), None, 30, r"motion 'clip' has no frames"),
        ((5, 3, 4), (5, 3), None, 0, "fps must be positive"),
        ((5, 3, 4), (5, 3), None, -30, "fps must be positive"),
        ((5, 3, 4), (5, 3), None, float("nan"), "fps must be positive"),
    ],
)
def test_constructor_rejects_bad_shapes(rot_shape, root_shape, pos_shape, fps, match):
    """Wrong array shapes, no frames and non-positive fps raise StylegraftError naming the shape."""
    rot = np.ones(rot_shape)
    pos = None if pos_shape is None else np.zeros(pos_shape)
    with pytest.raises(StylegraftError, match=match):
        Motion(SK, fps, np.zeros(root_shape), rot, pos, name="clip")


def test_basic_properties_and_frozen():
    """Arrays become float64, fps a float; frames, duration and times follow from fps."""
    m = Motion(SK, 24, np.zeros((49, 3), dtype=np.float32), quat.identity((49, 3)).tolist())
    assert m.num_frames == 49 and m.fps == 24.0 and isinstance(m.fps, float)
    assert m.rot_local.dtype == np.float64 and m.root_pos.dtype == np.float64
    assert m.duration == pytest.approx(2.0)
    np.testing.assert_allclose(m.times, np.arange(49) / 24.0)
    assert Motion(SK, 30, np.zeros((1, 3)), quat.identity((1, 3))).duration == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.fps = 30.0


# -- slicing and sampling ------------------------------------------------------------------------
def test_slice():
    """slice(start, stop) takes those frames of every array and keeps the rest."""
    m = make_motion(10, with_pos=True)
    s = m.slice(2, 5)
    assert s.num_frames == 3 and s.fps == m.fps and s.skeleton is m.skeleton and s.name == m.name
    np.testing.assert_array_equal(s.rot_local, m.rot_local[2:5])
    np.testing.assert_array_equal(s.root_pos, m.root_pos[2:5])
    np.testing.assert_array_equal(s.pos_local, m.pos_local[2:5])
    np.testing.assert_array_equal(m.slice(7).root_pos, m.root_pos[7:])
    assert make_motion(4).slice(1, 3).pos_local is None
    with pytest.raises(StylegraftError, match="no frames"):
        m.slice(5, 5)


@PROPS
@given(
    frames=st.integers(1, 40),
    fps=st.sampled_from([24.0, 25.0, 29.97, 30.0, 60.0, 120.0, 7.0]),
    seed=st.integers(0, 1000),
)
def test_sample_at_keyframe_times_gives_the_keyframes(frames, fps, seed):
    """Sampling at k / fps returns frame k (rotations, root and pos_local)."""
    m = make_motion(frames, fps=fps, seed=seed, with_pos=True)
    s = m.sample(m.times)
    assert s.num_frames == frames
    assert_same_rotation(s.rot_local, m.rot_local)
    np.testing.assert_allclose(s.root_pos, m.root_pos, atol=1e-12)
    np.testing.assert_allclose(s.pos_local, m.pos_local, atol=1e-12)


@PROPS
@given(frames=st.integers(2, 20), seed=st.integers(0, 1000), data=st.data())
def test_sample_between_keyframes_matches_scipy_slerp_and_lerp(frames, seed, data):
    """Between keyframes rotations follow scipy's Slerp and positions np.interp."""
    m = make_motion(frames, fps=30.0, seed=seed, with_pos=True)
    times = np.array(data.draw(st.lists(st.floats(0.0, m.duration), min_size=1, max_size=8)))
    s = m.sample(times)
    for j in range(3):
        ref = Slerp(m.times, Rotation.from_quat(quat.to_xyzw(m.rot_local[:, j])))(times)
        assert_same_rotation(s.rot_local[:, j], quat.from_xyzw(ref.as_quat()), atol=1e-9)
    for c in range(3):
        np.testing.assert_allclose(
            s.root_pos[:, c], np.interp(times, m.times, m.root_pos[:, c]), atol=1e-12
        )
        np.testing.assert_allclose(
            s.pos_local[:, 2, c], np.interp(times, m.times, m.pos_local[:, 2, c]), atol=1e-12
        )


def test_sample_clamps_to_the_clip():
    """Times before the start give frame 0, after the end the last frame."""
    m = make_motion(5)
    s = m.sample(np.array([-1.0, 0.0, 10.0]))
    assert_same_rotation(s.rot_local, m.rot_local[[0, 0, 4]])
    np.testing.assert_allclose(s.root_pos, m.root_pos[[0, 0, 4]])


def test_sample_half_way_by_hand():
    """Half way between a 0 and a 90 degree turn about Z is 45 degrees; the root is the midpoint."""
    rot = quat.identity((2, 3))
    rot[1, 1] = quat.from_axis_angle(np.array([0.0, 0, 1]), np.pi / 2)
    m = Motion(SK, 10, np.array([[0.0, 0, 0], [2.0, 4.0, -6.0]]), rot)
    s = m.sample(np.array([0.05]))
    np.testing.assert_allclose(
        s.rot_local[0, 1], quat.from_axis_angle(np.array([0.0, 0, 1]), np.pi / 4)
    )
    np.testing.assert_allclose(s.rot_local[0, 0], [1, 0, 0, 0])
    np.testing.assert_allclose(s.root_pos[0], [1.0, 2.0, -3.0])


# -- resampling ----------------------------------------------------------------------------------
@PROPS
@given(frames=st.integers(1, 40), seed=st.integers(0, 1000))
def test_resample_up_and_down_keeps_keyframes(frames, seed):
    """30 -> 60 fps doubles the frames keeping every keyframe; 60 -> 30 gives the original back."""
    m = make_motion(frames, fps=30.0, seed=seed, with_pos=True)
    up = m.resample(60.0)
    assert up.fps == 60.0 and up.num_frames == 2 * frames - 1
    assert up.duration == pytest.approx(m.duration)
    assert_same_rotation(up.rot_local[::2], m.rot_local)
    np.testing.assert_allclose(up.root_pos[::2], m.root_pos, atol=1e-12)
    np.testing.assert_allclose(
        up.root_pos[1::2], 0.5 * (m.root_pos[1:] + m.root_pos[:-1]), atol=1e-12
    )
    np.testing.assert_allclose(up.pos_local[::2], m.pos_local, atol=1e-12)
    back = up.resample(30.0)
    assert back.num_frames == frames
    assert_same_rotation(back.rot_local, m.rot_local)
    np.testing.assert_allclose(back.root_pos, m.root_pos, atol=1e-12)


@pytest.mark.parametrize("frames", [121, 122, 123, 124, 1201])
def test_resample_120_to_30_keeps_duration(frames):
    """120 -> 30 fps keeps the duration to within one output frame and every 4th frame exactly."""
    m = make_motion(frames, fps=120.0, seed=frames)
    d = m.resample(30.0)
    assert d.fps == 30.0
    assert m.duration - 1 / 30 < d.duration <= m.duration + 1e-12
    assert d.num_frames == (frames - 1) // 4 + 1
    if (frames - 1) % 4 == 0:
        assert d.duration == pytest.approx(m.duration, abs=1e-12)
    assert_same_rotation(d.rot_local, m.rot_local[::4][: d.num_frames])
    np.testing.assert_allclose(d.root_pos, m.root_pos[::4][: d.num_frames], atol=1e-12)


# -- concatenation -------------------------------------------------------------------------------
def test_concatenate_clips():
    """Frames follow one another; fps, skeleton and name come from the first clip."""
    a, b = make_motion(4, seed=1, name="a"), make_motion(3, seed=2, name="b")
    c = concatenate([a, b])
    assert c.num_frames == 7 and c.name == "a" and c.fps == 30.0 and c.skeleton is SK
    np.testing.assert_array_equal(c.rot_local, np.concatenate([a.rot_local, b.rot_local]))
    np.testing.assert_array_equal(c.root_pos, np.concatenate([a.root_pos, b.root_pos]))
    assert c.pos_local is None
    np.testing.assert_array_equal(concatenate([a]).rot_local, a.rot_local)


def test_concatenate_mixes_pos_local_and_offsets():
    """If any clip has pos_local, clips without it contribute their rest offsets."""
    a, b = make_motion(2, seed=1), make_motion(3, seed=2, with_pos=True)
    c = concatenate([a, b])
    assert c.pos_local.shape == (5, 3, 3)
    np.testing.assert_array_equal(c.pos_local[:2, 1:], np.broadcast_to(SK.offsets[1:], (2, 2, 3)))
    np.testing.assert_array_equal(c.pos_local[2:, 1:], b.pos_local[:, 1:])
    np.testing.assert_array_equal(
        c.translations_local(), np.concatenate([a.translations_local(), b.translations_local()])
    )


def test_concatenate_errors():
    """Different fps, different joints or no clips at all raise StylegraftError."""
    a = make_motion(3)
    with pytest.raises(StylegraftError, match="cannot concatenate 'b'"):
        concatenate([a, make_motion(3, fps=60.0, name="b")])
    other = Skeleton(("root", "a", "c"), SK.parents, SK.offsets)
    odd = Motion(other, 30.0, a.root_pos, a.rot_local, name="odd")
    with pytest.raises(StylegraftError, match="different skeleton or fps"):
        concatenate([a, odd])
    with pytest.raises(StylegraftError, match="empty"):
        concatenate([])


# -- translations and rotations ------------------------------------------------------------------
def test_translations_local_from_offsets():
    """Without pos_local: every frame has the rest offsets, the root row is root_pos."""
    m = make_motion(4)
    t = m.translations_local()
    assert t.shape == (4, 3, 3)
    np.testing.assert_array_equal(t[:, 0], m.root_pos)
    np.testing.assert_array_equal(t[:, 1:], np.broadcast_to(SK.offsets[1:], (4, 2, 3)))
    t[:, 1] = 99.0  # a writable copy, not a view of the skeleton
    np.testing.assert_array_equal(SK.offsets[1], [0.0, 2.0, 0.0])


def test_translations_local_from_pos_local():
    """With pos_local: its rows are used except the root row, which is root_pos."""
    m = make_motion(4, with_pos=True)
    before = m.pos_local.copy()
    t = m.translations_local()
    np.testing.assert_array_equal(t[:, 0], m.root_pos)
    np.testing.assert_array_equal(t[:, 1:], m.pos_local[:, 1:])
    t[:] = 0.0
    np.testing.assert_array_equal(m.pos_local, before)


def test_with_rotations():
    """A new motion with the given rotations; root path kept unless given; original unchanged."""
    m = make_motion(5, with_pos=True)
    rot = quat.identity((5, 3))
    n = m.with_rotations(rot)
    np.testing.assert_array_equal(n.rot_local, rot)
    np.testing.assert_array_equal(n.root_pos, m.root_pos)
    np.testing.assert_array_equal(n.pos_local, m.pos_local)
    assert n.fps == m.fps and n.name == m.name and n.skeleton is m.skeleton
    assert not np.array_equal(m.rot_local, rot)
    root = np.ones((5, 3))
    np.testing.assert_array_equal(m.with_rotations(rot, root).root_pos, root)
    with pytest.raises(StylegraftError, match="rot_local"):
        m.with_rotations(quat.identity((5, 2)))
