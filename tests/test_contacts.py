"""Foot detection, contact detection and contact targets (stylegraft.contacts)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import shared_path

from stylegraft import kinematics, quat
from stylegraft.contacts import (
    clean_spans,
    contact_spans,
    contact_targets,
    detect_contacts,
    find_feet,
    find_feet_in_motion,
    is_in_place,
    pose_size,
)
from stylegraft.motion import Motion
from stylegraft.skeleton import Skeleton

FPS = 30.0
PERIOD_S = 1.0
STANCE = 0.6  # fraction of the cycle a foot is planted
STRIDE = 100.0  # cm per cycle
LIFT = 15.0
FOOT_Y = 2.0


# -- synthetic walker ----------------------------------------------------------------------------
def _foot_track(t: np.ndarray, phase0: float, side_x: float) -> tuple[np.ndarray, np.ndarray]:
    """World positions [F, 3] of one foot and its true stance mask [F]."""
    u = t / PERIOD_S + phase0
    n = np.floor(u)
    phi = u - n
    stance = phi < STANCE
    s = np.clip((phi - STANCE) / (1 - STANCE), 0.0, 1.0)
    ease = 0.5 * (1 - np.cos(np.pi * s))
    z = (n + np.where(stance, 0.0, ease)) * STRIDE
    y = FOOT_Y + np.where(stance, 0.0, LIFT * np.sin(np.pi * s))
    return np.stack([np.full_like(t, side_x), y, z], axis=-1), stance


def walker(frames: int = 150, noise: float = 0.0, seed: int = 0, fps: float = FPS):
    """A two-leg walking figure [F, 6, 3]: hips, head, knee_L, foot_L, knee_R, foot_R (cm)."""
    t = np.arange(frames) / fps
    foot_l, st_l = _foot_track(t, 0.0, 10.0)
    foot_r, st_r = _foot_track(t, 0.5, -10.0)
    hips = np.stack(
        [np.zeros_like(t), 90 + 2 * np.cos(4 * np.pi * t), STRIDE * t / PERIOD_S + 20], -1
    )
    head = hips + [0.0, 80.0, 0.0]
    knee_l = 0.5 * (hips + foot_l) + [10.0, 0.0, 8.0]
    knee_r = 0.5 * (hips + foot_r) + [-10.0, 0.0, 8.0]
    pos = np.stack([hips, head, knee_l, foot_l, knee_r, foot_r], axis=1)
    if noise:
        pos = pos + np.random.default_rng(seed).normal(0.0, noise, pos.shape)
    return pos, np.stack([st_l, st_r], axis=1)


WALKER_PARENTS = np.array([-1, 0, 0, 2, 0, 4])


def motion_from_world(names: list[str], parents: np.ndarray, pos: np.ndarray) -> Motion:
    """A Motion reproducing world positions exactly: identity rotations, animated translations."""
    local = pos.copy()
    local[:, 1:] = pos[:, 1:] - pos[:, parents[1:]]
    sk = Skeleton(names, parents, local[0])
    rot = quat.identity((pos.shape[0], len(names)))
    return Motion(sk, FPS, pos[:, 0], rot, pos_local=local)


def _assert_spans_match(found: np.ndarray, truth: np.ndarray, tol: int = 2) -> None:
    for k in range(truth.shape[1]):
        want = contact_spans(truth[:, k])
        got = contact_spans(found[:, k])
        assert len(got) == len(want), (k, got, want)
        for (a, b), (c, d) in zip(got, want):
            assert abs(a - c) <= tol and abs(b - d) <= tol, (k, got, want)


# -- detect_contacts -----------------------------------------------------------------------------
def test_walker_contacts_match_stance_phases():
    """Clean walker: every stance span is found with start and stop within 2 frames."""
    pos, truth = walker()
    found = detect_contacts(pos, [3, 5], FPS)
    assert found.shape == truth.shape and found.dtype == bool
    _assert_spans_match(found, truth)


def test_noisy_walker_contacts_match_stance_phases():
    """Walker with 5 mm Gaussian mocap noise on every joint still gives the right spans."""
    pos, truth = walker(noise=0.5, seed=1)
    _assert_spans_match(detect_contacts(pos, [3, 5], FPS), truth)


def test_contacts_do_not_depend_on_units():
    """The same walk in metres gives the same contacts (tolerances scale with the size)."""
    pos, _ = walker(noise=0.3, seed=2)
    np.testing.assert_array_equal(
        detect_contacts(pos, [3, 5], FPS), detect_contacts(pos / 100, [3, 5], FPS)
    )


def test_contacts_at_higher_frame_rate():
    """The walker sampled at 120 fps gives the same spans in time (within 2/30 s)."""
    pos, truth = walker(frames=600, fps=120.0)
    _assert_spans_match(detect_contacts(pos, [3, 5], 120.0), truth, tol=8)


def test_in_place_walk_is_detected_and_judged_on_height():
    """A treadmill walk (planted feet slide back under a still body) gives the stance spans."""
    moving, truth = walker()
    pos = moving - moving[:, :1] * [
        0.0,
        0.0,
        1.0,
    ]  # remove the hips' forward travel from every joint
    assert is_in_place(pos, [3, 5]) and not is_in_place(moving, [3, 5])
    _assert_spans_match(detect_contacts(pos, [3, 5], FPS), truth)


def test_lifted_foot_never_touches_down():
    """A foot held still 40 cm in the air all clip long has no contacts; the planted one has."""
    pos, _ = walker()
    pos[:, 5] = [-10.0, 40.0, 50.0]
    pos[:, 3] = [10.0, FOOT_Y, 50.0]
    c = detect_contacts(pos, [3, 5], FPS, size=170.0)
    assert c[:, 0].all() and not c[:, 1].any()


def test_no_feet_gives_empty_contacts():
    """An empty foot list gives an [F, 0] array."""
    pos, _ = walker(frames=20)
    assert detect_contacts(pos, [], FPS).shape == (20, 0)


def test_explicit_tolerances_are_used():
    """A speed tolerance below the planted foot's noise speed leaves fewer contact frames."""
    pos, _ = walker(noise=0.5, seed=3)
    loose = detect_contacts(pos, [3], FPS)
    strict = detect_contacts(pos, [3], FPS, speed_tol=1e-3, adaptive_speed=False)
    assert strict.sum() < loose.sum()


def test_clean_spans_closes_gaps_then_drops_short_spans():
    """Gaps of <= 2 frames are closed, then spans shorter than 3 frames removed."""
    m = np.array([1, 1, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 0, 0, 1, 1, 1], dtype=bool)
    out = clean_spans(m, max_gap=2, min_span=3)
    assert contact_spans(out) == [(0, 5), (17, 20)]


def test_contact_spans_are_half_open():
    """Spans are (start, stop) with stop exclusive, including spans touching the clip ends."""
    c = np.array([True, True, False, False, True, False, True, True, True])
    assert contact_spans(c) == [(0, 2), (4, 5), (6, 9)]
    assert contact_spans(np.zeros(4, bool)) == []


def test_contact_targets_hold_one_position_per_span():
    """Targets are constant within each span, NaN outside, and at the planted foot position."""
    pos, _ = walker(noise=0.3, seed=4)
    feet = [3, 5]
    c = detect_contacts(pos, feet, FPS)
    tgt = contact_targets(pos, feet, c)
    assert tgt.shape == (pos.shape[0], 2, 3)
    assert np.all(np.isnan(tgt[~c])) and np.all(np.isfinite(tgt[c]))
    clean, _ = walker()
    for k, f in enumerate(feet):
        for a, b in contact_spans(c[:, k]):
            span = tgt[a:b, k]
            np.testing.assert_array_equal(span, np.broadcast_to(span[0], span.shape))
            mid = (a + b) // 2
            assert np.linalg.norm(span[0] - clean[mid, f]) < 1.0


def test_contact_targets_can_hold_height_only():
    """hold_horizontal=False keeps the original ground-plane path and holds one height per span."""
    pos, _ = walker(noise=0.3, seed=6)
    c = detect_contacts(pos, [3], FPS)
    tgt = contact_targets(pos, [3], c, hold_horizontal=False)
    np.testing.assert_array_equal(tgt[c[:, 0], 0][:, [0, 2]], pos[c[:, 0], 3][:, [0, 2]])
    for a, b in contact_spans(c[:, 0]):
        assert np.ptp(tgt[a:b, 0, 1]) == 0.0


def test_pose_size_skips_a_root_left_at_the_origin():
    """A root joint left at the origin while the body walks away does not inflate the size."""
    pos, _ = walker()
    with_root = np.concatenate([np.zeros((pos.shape[0], 1, 3)), pos], axis=1)
    assert pose_size(with_root) == pytest.approx(pose_size(pos[:, :]), rel=0.05)


# -- find_feet -----------------------------------------------------------------------------------
def _skeleton(spec: list[tuple[str, str | None, tuple[float, float, float]]]) -> Skeleton:
    names = [n for n, _, _ in spec]
    parents = [-1 if p is None else names.index(p) for _, p, _ in spec]
    return Skeleton(names, np.array(parents), np.array([o for _, _, o in spec], dtype=float))


def biped() -> Skeleton:
    """Upright human: legs with Foot and Toes, T-pose arms with hands."""
    spec = [
        ("Hips", None, (0, 100, 0)),
        ("Spine", "Hips", (0, 15, 0)),
        ("Chest", "Spine", (0, 20, 0)),
        ("Neck", "Chest", (0, 20, 0)),
        ("Head", "Neck", (0, 10, 0)),
    ]
    for s, x in (("L", 1), ("R", -1)):
        spec += [
            (f"Shoulder_{s}", "Chest", (x * 5, 15, 0)),
            (f"UpperArm_{s}", f"Shoulder_{s}", (x * 12, 0, 0)),
            (f"LowerArm_{s}", f"UpperArm_{s}", (x * 28, 0, 0)),
            (f"Hand_{s}", f"LowerArm_{s}", (x * 25, 0, 0)),
            (f"UpperLeg_{s}", "Hips", (x * 10, -5, 0)),
            (f"LowerLeg_{s}", f"UpperLeg_{s}", (0, -45, 0)),
            (f"Foot_{s}", f"LowerLeg_{s}", (0, -42, 0)),
            (f"Toes_{s}", f"Foot_{s}", (0, -6, 12)),
        ]
    return _skeleton(spec)


def quadruped() -> Skeleton:
    """Centaur-like quadruped: four legs, raised arms with hands, a tail whose tip drags low."""
    spec = [
        ("Root", None, (0, 0, 0)),
        ("Hips", "Root", (0, 60, -40)),
        ("Spine", "Hips", (0, 0, 40)),
        ("Chest", "Spine", (0, 0, 40)),
        ("Neck", "Chest", (0, 40, 10)),
        ("Head", "Neck", (0, 15, 5)),
        ("Tail1", "Hips", (0, -20, -20)),
        ("Tail2", "Tail1", (0, -20, -15)),
        ("Tail3", "Tail2", (0, -17, -10)),
    ]
    for s, x in (("L", 1), ("R", -1)):
        spec += [
            (f"UpperArm_{s}", "Neck", (x * 12, 0, 0)),
            (f"ForeArm_{s}", f"UpperArm_{s}", (x * 25, 10, 0)),
            (f"Hand_{s}", f"ForeArm_{s}", (x * 20, 10, 0)),
            (f"Leg_F{s}_Upper", "Chest", (x * 12, -5, 0)),
            (f"Leg_F{s}_Lower", f"Leg_F{s}_Upper", (0, -25, 0)),
            (f"Leg_F{s}_Foot", f"Leg_F{s}_Lower", (0, -28, 5)),
            (f"HindThigh_{s}", "Hips", (x * 12, -5, 0)),
            (f"HindShin_{s}", f"HindThigh_{s}", (0, -25, -5)),
            (f"HindPaw_{s}", f"HindShin_{s}", (0, -28, 5)),
        ]
    return _skeleton(spec)


def _names(sk: Skeleton, joints: list[int]) -> set[str]:
    return {sk.names[j] for j in joints}


def test_find_feet_biped_picks_the_toes():
    """Upright biped: one joint per leg, the toes (the lowest foot joint at rest), no hands."""
    sk = biped()
    assert _names(sk, find_feet(sk)) == {"Toes_L", "Toes_R"}


def test_find_feet_quadruped_excludes_hands_and_tail():
    """Quadruped with raised hands and a low-hanging tail: exactly the four feet."""
    sk = quadruped()
    assert _names(sk, find_feet(sk)) == {"Leg_FL_Foot", "Leg_FR_Foot", "HindPaw_L", "HindPaw_R"}


def test_find_feet_front_legs_rigged_as_arms():
    """A fox-like rig whose front paws are named Hand and stand on the ground counts them."""
    spec = [
        ("Hips", None, (0, 50, -30)),
        ("Spine", "Hips", (0, 0, 50)),
        ("Head", "Spine", (0, 10, 15)),
    ]
    for s, x in (("Left", 1), ("Right", -1)):
        spec += [
            (f"{s}UpperArm", "Spine", (x * 7, -5, 0)),
            (f"{s}ForeArm", f"{s}UpperArm", (0, -22, 0)),
            (f"{s}Hand", f"{s}ForeArm", (0, -22, 0)),
            (f"{s}Leg01", "Hips", (x * 7, -5, 0)),
            (f"{s}Leg02", f"{s}Leg01", (0, -20, 2)),
            (f"{s}Foot01", f"{s}Leg02", (0, -15, -8)),
            (f"{s}Foot02", f"{s}Foot01", (0, -9, 4)),
        ]
    sk = _skeleton(spec)
    assert _names(sk, find_feet(sk)) == {"LeftHand", "RightHand", "LeftFoot02", "RightFoot02"}


def test_find_feet_skips_named_feet_high_off_the_ground():
    """A T-rex-like rig: the tiny front legs named FrontFoot hang in the air and are excluded."""
    spec = [
        ("Body", None, (0, 60, 0)),
        ("Torso", "Body", (0, 10, 20)),
        ("Head", "Torso", (0, 20, 20)),
    ]
    for s, x in (("L", 1), ("R", -1)):
        spec += [
            (f"FrontLeg.{s}", "Torso", (x * 8, -5, 5)),
            (f"FrontFoot.{s}", f"FrontLeg.{s}", (0, -10, 5)),
            (f"BackUpLeg.{s}", "Body", (x * 10, -5, 0)),
            (f"BackLowLeg.{s}", f"BackUpLeg.{s}", (0, -27, -5)),
            (f"BackFoot.{s}", f"BackLowLeg.{s}", (0, -27, 8)),
        ]
    sk = _skeleton(spec)
    assert _names(sk, find_feet(sk)) == {"BackFoot.L", "BackFoot.R"}


def test_find_feet_unnamed_legs_by_topology():
    """Joints named only Bone0..: the two chain ends hanging to the ground are the feet."""
    offs = [
        (0, 90, 0),
        (0, 60, 0),
        (10, -5, 0),
        (0, -40, 0),
        (0, -44, 5),
        (-10, -5, 0),
        (0, -40, 0),
        (0, -44, 5),
    ]
    parents = [-1, 0, 0, 2, 3, 0, 5, 6]
    sk = Skeleton([f"Bone{i}" for i in range(8)], np.array(parents), np.array(offs, dtype=float))
    assert find_feet(sk) == [4, 7]


def test_find_feet_flat_rest_pose_uses_names():
    """A rest pose lying flat (every bone along X, as in the Bandai files) falls back to names."""
    spec = [
        ("Hips", None, (0, 94, 0)),
        ("Spine", "Hips", (15, 0, 0)),
        ("Head", "Spine", (20, 0, 0)),
    ]
    for s, z in (("L", 6), ("R", -6)):
        spec += [
            (f"UpperArm_{s}", "Spine", (5, 0, z)),
            (f"Hand_{s}", f"UpperArm_{s}", (40, 0, 0)),
            (f"UpperLeg_{s}", "Hips", (-2, 0, z)),
            (f"LowerLeg_{s}", f"UpperLeg_{s}", (39, 0, 0)),
            (f"Foot_{s}", f"LowerLeg_{s}", (41, 0, 0)),
            (f"Toes_{s}", f"Foot_{s}", (12, 0, 0)),
        ]
    sk = _skeleton(spec)
    assert _names(sk, find_feet(sk)) == {"Toes_L", "Toes_R"}


def test_find_feet_none():
    """An upper body (head and arms only) has no feet; neither has a single joint."""
    spec = [
        ("Chest", None, (0, 140, 0)),
        ("Neck", "Chest", (0, 15, 0)),
        ("Head", "Neck", (0, 10, 0)),
        ("UpperArm_L", "Chest", (15, 0, 0)),
        ("Hand_L", "UpperArm_L", (50, 0, 0)),
        ("UpperArm_R", "Chest", (-15, 0, 0)),
        ("Hand_R", "UpperArm_R", (-50, 0, 0)),
    ]
    assert find_feet(_skeleton(spec)) == []
    assert find_feet(Skeleton(("Root",), np.array([-1]), np.zeros((1, 3)))) == []


def test_find_feet_in_motion_unnamed_walker():
    """The synthetic walker with meaningless names: the motion shows which joints are feet."""
    pos, _ = walker()
    motion = motion_from_world([f"j{i}" for i in range(6)], WALKER_PARENTS, pos)
    np.testing.assert_allclose(kinematics.positions(motion), pos, atol=1e-9)
    assert find_feet_in_motion(motion) == [3, 5]


# -- the real Bandai data ------------------------------------------------------------------------
def _read_bandai(name: str) -> Motion:
    path = shared_path("bandai", name)
    bvh = pytest.importorskip("stylegraft.io.bvh", reason="stylegraft.io.bvh is not available yet")
    if not hasattr(bvh, "read_bvh"):
        pytest.skip("stylegraft.io.bvh has no read_bvh yet")
    motion = bvh.read_bvh(path)
    if isinstance(motion, tuple):
        motion = next(m for m in motion if isinstance(m, Motion))
    return motion


def test_bandai_feet_are_the_feet_or_toes():
    """On the Bandai skeleton find_feet returns Toes_L/R (or Foot_L/R), one per side."""
    sk = _read_bandai("dataset-1_walk_normal_001.bvh").skeleton
    assert _names(sk, find_feet(sk)) in ({"Toes_L", "Toes_R"}, {"Foot_L", "Foot_R"})


def test_bandai_walk_contacts_alternate():
    """Bandai normal walk: each foot planted 40-80% of frames, the feet's spans alternating."""
    motion = _read_bandai("dataset-1_walk_normal_001.bvh")
    feet = find_feet(motion.skeleton)
    assert find_feet_in_motion(motion) == feet
    c = detect_contacts(kinematics.positions(motion), feet, motion.fps)
    frac = c.mean(axis=0)
    assert np.all((frac >= 0.4) & (frac <= 0.8)), frac
    spans = sorted((a, k) for k in range(2) for a, _ in contact_spans(c[:, k]))
    order = [k for _, k in spans]
    assert len(order) >= 6
    assert all(x != y for x, y in itertools.pairwise(order)), order
