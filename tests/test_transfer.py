"""Building and solving the transfer (stylegraft.transfer) on known answers: a human onto itself,
no style at all, mirrors, phases, keep groups, windows, angle targets, and setup errors."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from stylegraft import metrics
from stylegraft.creatures import make_creature
from stylegraft.demo import HUMAN_ARM_L, HUMAN_HEAD, HUMAN_SWING_L, HUMAN_TORSO, bandai_clip
from stylegraft.errors import ProjectError, SolveError
from stylegraft.features import joint_angle, range_and_midpoint
from stylegraft.groups import mean_direction, unit
from stylegraft.io import load_motion, save_motion
from stylegraft.pipeline import extract_project_style, run_project, transfer_style
from stylegraft.project import MappingSpec, project_from_dict
from stylegraft.transfer import Character, build_problem, hold_clip_posture

HUMAN_HEAD_T = {"joints": ["spine_03", "neck_01", "head"]}
HUMAN_ARM_T = {"joints": ["clavicle_l", "upperarm_l", "lowerarm_l", "hand_l"]}


def project(tmp_path: Path, styled: str, target: Path, source_groups: dict, target_groups: dict,
            mapping: list, **extra):
    data = {"source": {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(styled)),
                       "groups": source_groups},
            "target": {"motion": str(target), "groups": target_groups, "feet": extra.pop("feet", "auto")},
            "mapping": mapping, "output": str(tmp_path / "out.bvh"), **extra}
    return project_from_dict(data, base_dir=tmp_path)


@pytest.fixture(scope="module")
def human_bvh(tmp_path_factory) -> Path:
    """The generated human (another skeleton than Bandai's), 240 frames, as a BVH file."""
    path = tmp_path_factory.mktemp("human") / "human.bvh"
    save_motion(make_creature("human", frames=240), path)
    return path


def rotation_change(a, b) -> np.ndarray:
    """[F, J] angle (rad) between two motions' local rotations."""
    dots = np.abs(np.sum(a.rot_local * b.rot_local, axis=-1))
    return 2 * np.arccos(np.clip(dots, 0.0, 1.0))


# -- a human onto its own skeleton ------------------------------------------------------------------
@pytest.fixture(scope="module")
def self_transfer(tmp_path_factory):
    """Bandai sad style onto the Bandai neutral walk itself (same skeleton, same groups)."""
    tmp = tmp_path_factory.mktemp("self")
    groups = {"head": HUMAN_HEAD, "arm_L": HUMAN_ARM_L}
    p = project(tmp, "sad", bandai_clip("normal"), groups,
                {"head": {"joints": HUMAN_HEAD["joints"]}, "arm_L": {"joints": HUMAN_ARM_L["joints"]}},
                [{"source": "head", "target": "head"}, {"source": "arm_L", "target": "arm_L"}],
                timing={"mode": "dtw"})
    style = extract_project_style(p)
    target = load_motion(bandai_clip("normal"))
    return style, target, transfer_style(style, target, p)


def test_self_transfer_gives_the_stylized_head_posture(self_transfer):
    """Sad onto the neutral human: the output head's mean direction sits where the sad head's does (within 1.5°)."""
    style, target, run = self_transfer
    sk = target.skeleton
    base, lead = sk.index("Chest"), sk.index("Head")
    out_mean = mean_direction(unit(Character.of(run.motion).rv(base, lead)))
    pos = style.groups["head"].position
    assert metrics.angle_between_deg(out_mean, pos.mean_styled) < 1.5
    assert metrics.angle_between_deg(out_mean, pos.mean_neutral) == pytest.approx(8.2, abs=1.5)


def test_self_transfer_gives_the_stylized_arm_swing(self_transfer):
    """Sad onto the neutral human: the output arm swings about 0.26× as wide as the input, as the sad one does."""
    style, target, run = self_transfer
    (amp,) = [g["amplitude"] for g in run.report["groups"] if g.get("amplitude")]
    assert amp["requested_ratio"] == pytest.approx(style.groups["arm_L"].amplitude.ratio)
    assert amp["achieved_ratio"] == pytest.approx(amp["requested_ratio"], rel=0.1)
    assert 0.2 < amp["achieved_ratio"] < 0.35


def test_self_transfer_alignment_is_the_identity(self_transfer):
    """Source and target groups are the same joints of the same clip: every alignment M is the identity."""
    style, target, run = self_transfer
    p = project(Path("."), "sad", bandai_clip("normal"), {"head": HUMAN_HEAD},
                {"head": {"joints": HUMAN_HEAD["joints"]}}, [{"source": "head", "target": "head"}])
    setup = build_problem(style, target, p.target, p.mapping, p.timing, p.solve)
    assert np.allclose(setup.links[0].alignment, np.eye(3), atol=1e-5)  # features are lightly smoothed


def test_no_style_leaves_the_target_as_it_was(tmp_path, human_bvh):
    """With the neutral clip as the stylized one, delta mode changes nothing: rotations move < 0.5°."""
    p = project(tmp_path, "normal", human_bvh, {"head": HUMAN_HEAD, "torso": HUMAN_TORSO, "swing": HUMAN_SWING_L},
                {"head": HUMAN_HEAD_T, "torso": {"joints": ["pelvis", "spine_01", "spine_02", "spine_03"]},
                 "arm": {"joints": HUMAN_ARM_T["joints"], "features": ["amplitude"]}},
                [{"source": "head", "target": "head", "mode": "delta"},
                 {"source": "torso", "target": "torso", "mode": "delta"},
                 {"source": "swing", "target": "arm"}])
    run = run_project(p, write=False)
    target = load_motion(human_bvh)
    assert np.degrees(rotation_change(target, run.motion)).max() < 0.5
    amp = [g["amplitude"] for g in run.report["groups"] if g.get("amplitude")][0]
    assert amp["requested_ratio"] == pytest.approx(1.0, abs=1e-9)


def test_style_moves_a_target_of_another_skeleton(tmp_path, human_bvh):
    """Sad head and arm onto the generated human (other names, proportions and fps) meet the error numbers."""
    p = project(tmp_path, "sad", human_bvh, {"head": HUMAN_HEAD, "arm": HUMAN_ARM_L},
                {"head": HUMAN_HEAD_T, "arm": HUMAN_ARM_T},
                [{"source": "head", "target": "head"}, {"source": "arm", "target": "arm"}])
    run = run_project(p, write=False)
    o = run.report["overall"]
    assert o["positional_error_mean_rel"] <= 0.01 and o["positional_error_max_rel"] <= 0.03
    assert o["amplitude_ratio_error_rel"] <= 0.10 and o["bone_length_error_rel"] <= 1e-6
    head = next(g for g in run.report["groups"] if g["target"] == "head")["position"]
    assert head["posture_shift_target_deg"] > 4.0  # the head really drops
    assert head["angle_correlation"] >= 0.9


# -- mirror, phase, keep, windows -------------------------------------------------------------------
@pytest.fixture(scope="module")
def sad_style():
    """The Bandai sad style with head, arm and torso groups (extracted once)."""
    p = project(Path("."), "sad", bandai_clip("normal"), {"head": HUMAN_HEAD, "arm": HUMAN_ARM_L, "torso": HUMAN_TORSO},
                {"head": {"joints": HUMAN_HEAD["joints"]}}, [{"source": "head", "target": "head"}])
    return extract_project_style(p)


def setup_for(sad_style, human_bvh, target_groups, mapping, **extra):
    p = project(Path("."), "sad", human_bvh, {"head": HUMAN_HEAD, "arm": HUMAN_ARM_L, "torso": HUMAN_TORSO},
                target_groups, mapping, **extra)
    target = load_motion(human_bvh)
    return build_problem(sad_style, target, p.target, p.mapping, p.timing, p.solve), target


def test_mirror_flips_the_alignment(sad_style, human_bvh):
    """A mirrored mapping (left arm onto right arm) has det M = −1 and still maps the mean directions onto each other."""
    right = {"joints": ["clavicle_r", "upperarm_r", "lowerarm_r", "hand_r"]}
    plain, target = setup_for(sad_style, human_bvh, {"arm_r": right}, [{"source": "arm", "target": "arm_r"}])
    mirrored, _ = setup_for(sad_style, human_bvh, {"arm_r": right},
                            [{"source": "arm", "target": "arm_r", "mirror": True}])
    m0, m1 = plain.links[0].alignment, mirrored.links[0].alignment
    assert np.linalg.det(m0) == pytest.approx(1.0) and np.linalg.det(m1) == pytest.approx(-1.0)
    src = sad_style.groups["arm"].position.mean_neutral
    g = mirrored.links[0].group
    tgt_mean = mean_direction(Character.of(target).rv(g.base, g.lead))
    assert np.allclose(m1 @ src, tgt_mean, atol=1e-9) and np.allclose(m0 @ src, tgt_mean, atol=1e-9)


def test_phase_shifts_the_source_in_time(sad_style, human_bvh):
    """One source head driving two targets with phases 0 and 0.5 s samples the source half a second apart."""
    groups = {"a": HUMAN_HEAD_T, "b": {"joints": ["spine_02", "spine_03", "neck_01", "head"]}}
    setup, target = setup_for(sad_style, human_bvh, groups,
                              [{"source": "head", "target": ["a", "b"], "phase": [0.0, 0.5],
                                "posture": "sampled"}],
                              timing={"mode": "scale", "scale": 1.0, "cyclic": False})
    a, b = setup.links
    shift = int(round(0.5 * target.fps))
    assert np.allclose(b.source_rv_styled[: 60], a.source_rv_styled[shift : shift + 60], atol=1e-9)
    assert not np.allclose(a.source_rv_styled, b.source_rv_styled, atol=1e-3)


def test_keep_group_holds_its_joints_to_the_original(tmp_path, human_bvh):
    """A ``keep`` group's joints keep their rotations exactly while another group takes the style."""
    torso = ["pelvis", "spine_01", "spine_02", "spine_03"]
    p = project(tmp_path, "sad", human_bvh, {"head": HUMAN_HEAD, "arm": HUMAN_ARM_L},
                {"head": {"joints": ["neck_01", "head"]}, "arm": HUMAN_ARM_T,
                 "torso": {"joints": torso, "keep": True}},
                [{"source": "head", "target": "head"}, {"source": "arm", "target": "arm"}],
                solve={"scope": "body"})
    run = run_project(p, write=False)
    target = load_motion(human_bvh)
    js = target.skeleton.indices(torso)
    assert rotation_change(target, run.motion)[:, js].max() < 1e-6  # arccos resolution near 1
    assert rotation_change(target, run.motion).max() > 0.02  # the others did move


def test_target_window_limits_when_a_constraint_acts(sad_style, human_bvh):
    """A target group with ``window: [1, 3]`` has its positional constraint active from 1 s to 3 s only."""
    setup, target = setup_for(sad_style, human_bvh, {"head": {**HUMAN_HEAD_T, "window": [1.0, 3.0]}},
                              [{"source": "head", "target": "head"}])
    active = setup.links[0].position.active
    t = target.times
    assert np.array_equal(active, (t >= 1.0) & (t <= 3.0))


def test_angle_targets_scale_the_swing_and_shift_the_midpoint(sad_style, human_bvh):
    """Each angle constraint asks for the joint's own swing × r, its midpoint moved by o·range (§5.2)."""
    setup, target = setup_for(sad_style, human_bvh, {"arm": HUMAN_ARM_T}, [{"source": "arm", "target": "arm"}])
    amp = sad_style.groups["arm"].amplitude
    (link,) = setup.links
    assert link.angles
    for c in link.angles:
        own = joint_angle(target.rot_local[:, c.joint], c.ref_rot, c.axis_local)
        span, mid = range_and_midpoint(own, target.fps, 0.05)
        t_span, t_mid = range_and_midpoint(c.target_rad, target.fps, 0.05)
        assert t_span == pytest.approx(amp.ratio * span, rel=0.02)
        assert t_mid == pytest.approx(mid + amp.offset_relative * span, abs=0.02 * span)


def test_no_feet_means_no_foot_constraints(sad_style, human_bvh):
    """``feet: none`` adds no foot constraints; ``auto`` finds the human's two feet."""
    none, _ = setup_for(sad_style, human_bvh, {"head": HUMAN_HEAD_T}, [{"source": "head", "target": "head"}],
                        feet="none")
    auto, target = setup_for(sad_style, human_bvh, {"head": HUMAN_HEAD_T}, [{"source": "head", "target": "head"}])
    assert none.feet == [] and not any(c.name.startswith("foot") for c in none.problem.constraints)
    assert len(auto.feet) == 2


# -- the edit loop ------------------------------------------------------------------------------------
def _trex_edit(data: dict, edit: str) -> None:
    """One studio edit of the T-Rex case's project data."""
    if edit == "stiffness":
        # stiffest at the base: a uniform scaling leaves a group solved on its own where it was
        joints = data["target"]["groups"]["tail"]["joints"]
        data["target"]["groups"]["tail"]["stiffness"] = dict(zip(joints, np.linspace(4.0, 1.0, len(joints))))
    elif edit == "weight":
        data["mapping"][0]["weight"] = 3.0
    elif edit == "rotate":
        data["mapping"][2]["rotate"] = [10.0, 0.0, 5.0]
    else:  # keep: the arms hold their own motion (their mapping goes)
        data["target"]["groups"]["arms"] = {"joints": data["target"]["groups"]["arms"]["joints"], "keep": True}
        data["mapping"] = [m for m in data["mapping"] if m["target"] != ["arms"]]


@pytest.mark.parametrize("edit", ["stiffness", "weight", "rotate", "keep"])
def test_transfer_after_an_edit_reuses_the_previous_solve_and_equals_a_full_one(edit):
    """``transfer_style(previous=...)`` after a stiffness, weight or rotation edit re-solves only
    part of the problem, after a keep edit all of it; either gives a full solve's motion."""
    from stylegraft import bench

    case = bench.get_case("trex")
    data = bench.case_project(case).model_dump(mode="json", exclude_none=True)
    before = project_from_dict(copy.deepcopy(data))
    style = extract_project_style(before)
    target = bench.make_creature(case.creature, frames=120)
    first = transfer_style(style, target, before)
    _trex_edit(data, edit)
    after = project_from_dict(data)
    again, full = transfer_style(style, target, after, previous=first), transfer_style(style, target, after)
    if edit != "weight":  # a weight moves the least-norm solution only where constraints conflict
        assert np.abs(full.motion.rot_local - first.motion.rot_local).max() > 1e-3  # the edit matters
    # a keep edit takes its group's constraints out of the problem: that is solved in full
    assert again.solved.partial == (edit != "keep")
    np.testing.assert_allclose(again.motion.rot_local, full.motion.rot_local, atol=1e-10)
    assert again.report["overall"]["converged"] == full.report["overall"]["converged"]


# -- setup errors -------------------------------------------------------------------------------------
def test_mapping_an_unknown_style_group_is_an_error_with_a_suggestion(sad_style, human_bvh):
    """A mapping whose source group is not in the style raises a ProjectError naming the key and the closest group."""
    p = project(Path("."), "sad", human_bvh, {"head": HUMAN_HEAD}, {"head": HUMAN_HEAD_T},
                [{"source": "head", "target": "head"}])
    target = load_motion(human_bvh)
    with pytest.raises(ProjectError, match=r"mapping\[0\]\.source.*'haed'.*did you mean 'head'"):
        build_problem(sad_style, target, p.target, [MappingSpec(source="haed", target=["head"])], p.timing, p.solve)


def test_one_joint_target_group_cannot_take_a_position(sad_style, human_bvh):
    """A one-joint target group mapped from a position group raises a SolveError naming the target group."""
    with pytest.raises(SolveError, match=r"group 'tip' of target\.groups\.tip.*one joint"):
        setup_for(sad_style, human_bvh, {"tip": {"joints": ["head"]}}, [{"source": "head", "target": "tip"}])


def test_held_posture_is_the_clips_and_the_motion_keeps_its_shape():
    """``hold_clip_posture`` turns sampled RV rows so their mean is the clip's, as one rotation:
    the angle-from-start curve (the style's dynamics) is unchanged."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0 * np.pi, 90)
    rows = unit(np.stack([np.sin(0.4 * np.sin(t)), -np.ones_like(t), 0.3 * np.cos(t)], axis=1))
    clip_mean = unit(np.array([0.2, -1.0, 0.5]) + 0.1 * rng.standard_normal(3))
    held = hold_clip_posture(rows, clip_mean)
    assert np.allclose(mean_direction(held), clip_mean, atol=1e-12)
    assert np.allclose(np.linalg.norm(held, axis=1), 1.0)
    assert np.allclose(metrics.rv_angle_from_start(held), metrics.rv_angle_from_start(rows), atol=1e-9)
    shift = np.degrees(np.arccos(mean_direction(rows) @ clip_mean))
    assert shift > 5.0  # the case moves the posture, so the test would see a no-op


def test_scaled_swings_stay_within_the_angle_range_and_are_met(tmp_path):
    """The CMU right shoulder swings 98° in its walk; the angry arm's ratio 1.95 would ask for 192°,
    past the 180° where rotation-vector angles wrap. Targets are held within ±150° of the mean pose,
    and the solved arm meets them (the wrapped targets were missed by up to 296° and spun the arm)."""
    from conftest import shared_path

    from stylegraft.constraints import JointAngle
    from stylegraft.transfer import MAX_JOINT_ANGLE_RAD

    cmu = shared_path("cmu", "131_01.bvh")
    arm = {"joints": ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"], "features": ["amplitude"]}
    p = project(tmp_path, "angry", cmu, {"arm": arm},
                {"arm": {"joints": ["RightCollar", "RightShoulder", "RightElbow", "RightWrist"]}},
                [{"source": "arm", "target": "arm"}], feet="none")
    run = run_project(p, write=False)
    angles = [c for c in run.setup.problem.constraints if isinstance(c, JointAngle)]
    assert any(c.name.endswith("RightShoulder") for c in angles)
    assert max(np.abs(c.target_rad).max() for c in angles) <= MAX_JOINT_ANGLE_RAD + 1e-12
    shoulder = next(c for c in angles if c.name.endswith("RightShoulder"))
    got = joint_angle(run.motion.rot_local[:, shoulder.joint], shoulder.ref_rot, shoulder.axis_local)
    assert np.degrees(np.abs(got - shoulder.target_rad).max()) < 10.0
