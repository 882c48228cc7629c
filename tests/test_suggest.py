"""Suggested roles, groups and mappings (``stylegraft suggest``) on Bandai and the creatures."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_path

from stylegraft.groups import make_group
from stylegraft.project import GroupSpec, load_project, save_project
from stylegraft.skeleton import Skeleton
from stylegraft.suggest import (
    HEAD_PHASE_STEP_S,
    body_roles,
    suggest,
    suggest_groups,
    suggest_mapping,
    suggest_project,
)

creatures = pytest.importorskip(
    "stylegraft.creatures", reason="stylegraft.creatures is not there yet"
)
CREATURES = ["dragon", "trex", "three-headed", "snake", "human", "spider"]

ARM_L = ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"]
ARM_R = ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"]


@pytest.fixture(scope="module")
def bandai_motion():
    bvh = pytest.importorskip("stylegraft.io.bvh", reason="the BVH reader is not there yet")
    return bvh.read_bvh(shared_path("bandai", "dataset-1_walk_normal_001.bvh"))


_CACHE: dict[str, object] = {}


def creature(name: str):
    if name not in _CACHE:
        if name not in creatures.creature_names():
            pytest.skip(f"creature {name!r} is not registered yet")
        _CACHE[name] = creatures.make_creature(name, frames=60)
    return _CACHE[name]


def names(skeleton: Skeleton, roles: dict[str, list[int]]) -> dict[str, list[str]]:
    return {r: [skeleton.names[j] for j in js] for r, js in roles.items()}


def check_valid(skeleton: Skeleton, groups: dict[str, GroupSpec]) -> None:
    """Every group resolves with make_group: joints exist, >= 2 for position, non-zero RV."""
    for name, spec in groups.items():
        g = make_group(skeleton, name, spec.joints, spec.features, spec.base, spec.lead)
        if "position" in spec.features:
            assert len(spec.joints) >= 2
            assert g.base != g.lead


def renamed(motion):
    """The same motion on a skeleton whose joints are called j0..jN."""
    sk = motion.skeleton
    anon = Skeleton(
        tuple(f"j{i}" for i in range(len(sk))),
        sk.parents,
        sk.offsets,
        sk.channels,
        sk.end_site_parents,
        sk.end_site_offsets,
    )
    return replace(motion, skeleton=anon)


# -- Bandai (the source) ------------------------------------------------------------------------
def test_bandai_roles(bandai_motion):
    """Bandai: head is the Neck-Head chain, two arms, two legs, torso Hips..Chest."""
    sk = bandai_motion.skeleton
    roles = names(sk, body_roles(sk))
    assert roles["head"] == ["Neck", "Head"]
    assert roles["arm_L"] == ARM_L and roles["arm_R"] == ARM_R
    assert roles["leg_L"][0] == "UpperLeg_L" and roles["leg_R"][0] == "UpperLeg_R"
    assert roles["torso"] == ["Hips", "Spine", "Chest"]
    assert not {"tail", "body", "wing_L", "wing_R", "head_2"} & set(roles)


def test_bandai_roles_same_with_motion(bandai_motion):
    """Reading the geometry from the walk instead of the flat rest pose changes nothing."""
    sk = bandai_motion.skeleton
    assert body_roles(sk, bandai_motion) == body_roles(sk)


def test_bandai_source_groups(bandai_motion):
    """Source groups: head [Chest, Neck, Head], arms with amplitude, torso; all valid."""
    sk = bandai_motion.skeleton
    groups = suggest_groups(sk, side="source")
    assert set(groups) == {"head", "arm_L", "arm_R", "torso"}
    assert groups["head"].joints == ["Chest", "Neck", "Head"]
    assert groups["head"].features == ["position"]
    assert groups["arm_L"].joints == ARM_L and groups["arm_R"].joints == ARM_R
    assert groups["arm_L"].features == ["position", "amplitude"]
    assert groups["torso"].joints == ["Hips", "Spine", "Chest"]
    assert all(g.base is None and g.lead is None for g in groups.values())
    check_valid(sk, groups)


# -- the creatures (the targets) ----------------------------------------------------------------
EXPECTED_ROLES = {
    "dragon": ({"head", "wing_L", "wing_R", "tail", "torso"}, 4),
    "trex": ({"head", "arm_L", "arm_R", "tail", "torso"}, 2),
    "three-headed": ({"head", "head_2", "head_3", "arm_L", "arm_R", "tail", "torso"}, 2),
    "snake": ({"body", "head"}, 0),
    "human": ({"head", "arm_L", "arm_R", "torso"}, 2),
    "spider": ({"head"}, 8),
}


@pytest.mark.parametrize("name", CREATURES)
def test_creature_roles(name):
    """Each creature's roles: the body parts the paper's examples use, and its legs."""
    m = creature(name)
    roles = body_roles(m.skeleton, m)
    expected, n_legs = EXPECTED_ROLES[name]
    assert {r for r in roles if not r.startswith("leg")} == expected
    assert sum(r.startswith("leg") for r in roles) == n_legs
    assert body_roles(m.skeleton) == roles  # the rest pose tells the same


def test_dragon_parts():
    """Dragon: the neck up to Head (no jaw), wings shoulder to hand (no fingers), the whole tail."""
    m = creature("dragon")
    roles = names(m.skeleton, body_roles(m.skeleton))
    assert roles["head"] == [f"Neck{k}" for k in range(1, 15)] + ["Head"]
    assert roles["wing_L"] == [
        "Wing_L_Clavicle",
        "Wing_L_UpperArm",
        "Wing_L_Forearm",
        "Wing_L_Hand",
    ]
    assert roles["tail"] == [f"Tail{k:02d}" for k in range(1, 39)]
    assert {r for r in roles if r.startswith("leg")} == {"leg_FL", "leg_FR", "leg_BL", "leg_BR"}
    assert roles["leg_FL"] == ["Leg_FL_Upper", "Leg_FL_Lower", "Leg_FL_Foot"]


def test_spider_has_no_torso():
    """Spider: the root is the torso; the head group hangs from it and leads into a fang."""
    m = creature("spider")
    groups = suggest_groups(m.skeleton, m)
    assert groups["head"].joints == ["Root", "Head", "Fang_L"]  # the held root can't move Head
    assert "torso" not in body_roles(m.skeleton)


@pytest.mark.parametrize("name", CREATURES)
def test_creature_groups_valid(name):
    """Every suggested source and target group of every creature passes make_group."""
    m = creature(name)
    for side in ("source", "target"):
        check_valid(m.skeleton, suggest_groups(m.skeleton, m, side=side))


def test_target_groups_per_creature():
    """Target groups: no legs; a torso only on upright bipeds; one body group on the snake."""
    got = {n: set(suggest_groups(creature(n).skeleton, creature(n))) for n in CREATURES}
    assert got["dragon"] == {"head", "wing_L", "wing_R", "tail"}
    assert got["trex"] == {"head", "arm_L", "arm_R", "tail"}
    assert got["three-headed"] == {"head", "head_2", "head_3", "arm_L", "arm_R", "tail", "torso"}
    assert got["snake"] == {"body"}
    assert got["human"] == {"head", "arm_L", "arm_R", "torso"}
    assert got["spider"] == {"head"}


@pytest.mark.parametrize("name", ["dragon", "trex", "three-headed"])
@pytest.mark.parametrize("with_motion", [False, True])
def test_topology_without_names(name, with_motion):
    """Joints named j0..jN: legs, head and tail are still found from the pose."""
    m = creature(name)
    anon = renamed(m)
    roles = body_roles(anon.skeleton, anon if with_motion else None)
    named = body_roles(m.skeleton)
    assert sum(r.startswith("leg") for r in roles) == EXPECTED_ROLES[name][1]
    assert roles["tail"] == named["tail"]
    head_end = m.skeleton.names[roles["head"][-1]]
    assert head_end in ("Head", "Jaw", "Jaw_M")  # the middle head; a jaw can't be told from names
    assert m.skeleton.names[roles["head"][0]] in ("Spine6", "Neck1", "Neck1_M")
    check_valid(anon.skeleton, suggest_groups(anon.skeleton, anon))


def test_topology_snake_without_names():
    """An unnamed snake is still one long body chain."""
    anon = renamed(creature("snake"))
    roles = body_roles(anon.skeleton)
    assert len(roles["body"]) == 51 and roles["body"][0] == 0


# -- mapping ------------------------------------------------------------------------------------
def _src(bandai_motion):
    return suggest_groups(bandai_motion.skeleton, side="source")


def _by_target(mapping):
    return {t: m for m in mapping for t in m.target}


def test_three_heads_get_three_phases(bandai_motion):
    """The source head drives all three heads, each with its own phase."""
    m = creature("three-headed")
    mapping = suggest_mapping(_src(bandai_motion), suggest_groups(m.skeleton, m))
    heads = [mp for mp in mapping if mp.source == "head"]
    assert len(heads) == 1 and heads[0].target == ["head", "head_2", "head_3"]
    phases = [heads[0].phase_of(i) for i in range(3)]
    assert len(set(phases)) == 3
    assert phases == pytest.approx([0.0, HEAD_PHASE_STEP_S, 2 * HEAD_PHASE_STEP_S])


def test_dragon_mapping(bandai_motion):
    """Sad human -> dragon: head replaces head; arms add onto same-side wings, torso onto tail."""
    m = creature("dragon")
    by_t = _by_target(suggest_mapping(_src(bandai_motion), suggest_groups(m.skeleton, m)))
    assert set(by_t) == {"head", "wing_L", "wing_R", "tail"}
    assert (by_t["head"].source, by_t["head"].mode) == ("head", "replace")
    for s in "LR":
        mp = by_t[f"wing_{s}"]
        assert (mp.source, mp.mode, mp.mirror) == (f"arm_{s}", "delta", False)
    assert (by_t["tail"].source, by_t["tail"].mode) == ("torso", "delta")


def test_trex_and_snake_mapping(bandai_motion):
    """Angry human -> T-Rex: arms and head replace; drunk human -> snake: one torso -> body map."""
    src = _src(bandai_motion)
    t = creature("trex")
    by_t = _by_target(suggest_mapping(src, suggest_groups(t.skeleton, t)))
    assert (by_t["arm_L"].source, by_t["arm_L"].mode, by_t["arm_L"].mirror) == (
        "arm_L",
        "replace",
        False,
    )
    assert by_t["arm_R"].source == "arm_R" and by_t["head"].source == "head"
    s = creature("snake")
    mapping = suggest_mapping(src, suggest_groups(s.skeleton, s))
    assert [(mp.source, mp.target, mp.mode) for mp in mapping] == [("torso", ["body"], "replace")]


def test_one_sided_target_is_mirrored():
    """A target side the source lacks is driven by the other arm, mirrored; both kinds of limb."""
    spec = GroupSpec(joints=["a", "b"])
    mapping = suggest_mapping({"arm_L": spec}, {"arm_R": spec, "wing_R": spec, "arm_L": spec})
    by_t = _by_target(mapping)
    assert (by_t["arm_R"].source, by_t["arm_R"].mirror) == ("arm_L", True)
    assert (by_t["arm_L"].source, by_t["arm_L"].mirror) == ("arm_L", False)
    assert (by_t["wing_R"].source, by_t["wing_R"].mirror, by_t["wing_R"].mode) == (
        "arm_L",
        True,
        "delta",
    )


def test_arms_and_wings_both_mapped():
    """A target with arms and wings gets arm -> arm (replace) and arm -> wing (delta)."""
    spec = GroupSpec(joints=["a", "b"])
    src = {"arm_L": spec, "arm_R": spec}
    by_t = _by_target(
        suggest_mapping(src, {"arm_L": spec, "wing_L": spec, "arm_R": spec, "wing_R": spec})
    )
    assert by_t["arm_L"].mode == "replace" and by_t["wing_L"].mode == "delta"
    assert by_t["wing_L"].source == "arm_L" and by_t["wing_R"].source == "arm_R"


def test_tail_without_source_torso():
    """Without a source torso the left arm drives the tail."""
    spec = GroupSpec(joints=["a", "b"])
    mapping = suggest_mapping({"arm_L": spec, "arm_R": spec}, {"tail": spec})
    assert [(m.source, m.target, m.mode) for m in mapping] == [("arm_L", ["tail"], "delta")]


# -- the project --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["dragon", "three-headed", "snake"])
def test_project_saves_and_loads(tmp_path: Path, bandai_motion, name):
    """A suggested project written with save_project loads back with load_project, unchanged."""
    m = creature(name)
    project = suggest_project(
        tmp_path / "walk_normal.bvh",
        tmp_path / "walk_sad.bvh",
        tmp_path / f"{name}.bvh",
        bandai_motion.skeleton,
        m.skeleton,
        m,
        tmp_path / "out" / f"{name}_sad.bvh",
    )
    path = save_project(project, tmp_path / "project.yaml")
    loaded = load_project(path)
    assert loaded == project
    assert loaded.output_path() == tmp_path / "out" / f"{name}_sad.bvh"
    mapped_t = {t for mp in loaded.mapping for t in mp.target}
    assert mapped_t == set(loaded.target.groups)
    assert {mp.source for mp in loaded.mapping} == set(loaded.source.groups)
    check_valid(m.skeleton, loaded.target.groups)
    check_valid(bandai_motion.skeleton, loaded.source.groups)
    if name == "snake":
        assert loaded.timing.mode == "scale"


def test_project_default_output(tmp_path: Path, bandai_motion):
    """Without an output path the restyled file goes beside the target as <stem>_styled."""
    m = creature("trex")
    project = suggest_project(
        "n.bvh", "s.bvh", "targets/trex.glb", bandai_motion.skeleton, m.skeleton, base_dir=tmp_path
    )
    assert project.output_path() == tmp_path / "targets" / "trex_styled.glb"


def test_nothing_to_map_is_an_error():
    """A source with nothing but legs maps nothing: a StylegraftError says so."""
    from stylegraft.errors import StylegraftError

    legs = Skeleton(
        ("hips", "thigh_l", "shin_l", "thigh_r", "shin_r"),
        np.array([-1, 0, 1, 0, 3]),
        np.array([[0, 90, 0], [10, 0, 0], [0, -45, 0], [-10, 0, 0], [0, -45, 0]]),
    )
    assert set(body_roles(legs)) == {"leg_L", "leg_R"}
    with pytest.raises(StylegraftError, match="no suggested mapping"):
        suggest(legs, legs)


def test_cmu_roles():
    """CMU naming (LeftCollar, lhand, lowerback, lowerneck): the same roles as Bandai."""
    bvh = pytest.importorskip("stylegraft.io.bvh", reason="the BVH reader is not there yet")
    sk = bvh.read_bvh(shared_path("cmu", "131_01.bvh")).skeleton
    roles = names(sk, body_roles(sk))
    assert roles["head"] == ["lowerneck", "Neck", "Head"]
    assert roles["arm_L"][0] == "LeftCollar" and roles["arm_L"][-1] == "lhand"
    assert roles["arm_R"][0] == "RightCollar" and roles["arm_R"][-1] == "rhand"
    assert roles["torso"] == ["Hips", "lowerback", "Chest", "Chest2"]
    assert {r for r in roles if r.startswith("leg")} == {"leg_L", "leg_R"}
    check_valid(sk, suggest_groups(sk, side="source"))


def test_mixamo_style_names():
    """Mixamo-style names (prefix, camelCase Left/Right, finger chains) give the usual roles."""
    rig = [
        ("mixamorig:Hips", -1, (0, 100, 0)),
        ("mixamorig:Spine", 0, (0, 10, 0)),
        ("mixamorig:Neck", 1, (0, 40, 0)),
        ("mixamorig:Head", 2, (0, 10, 0)),
        ("mixamorig:HeadTop_End", 3, (0, 18, 0)),
        ("mixamorig:LeftEye", 3, (3, 8, 8)),
    ]
    for side, x in (("Left", 1), ("Right", -1)):
        k = len(rig)
        rig += [
            (f"mixamorig:{side}Shoulder", 1, (5 * x, 35, 0)),
            (f"mixamorig:{side}Arm", k, (12 * x, 0, 0)),
            (f"mixamorig:{side}ForeArm", k + 1, (28 * x, 0, 0)),
            (f"mixamorig:{side}Hand", k + 2, (26 * x, 0, 0)),
            (f"mixamorig:{side}HandIndex1", k + 3, (8 * x, 0, 2)),
            (f"mixamorig:{side}HandThumb1", k + 3, (3 * x, 0, 4)),
        ]
        k = len(rig)
        rig += [
            (f"mixamorig:{side}UpLeg", 0, (9 * x, -5, 0)),
            (f"mixamorig:{side}Leg", k, (0, -45, 0)),
            (f"mixamorig:{side}Foot", k + 1, (0, -43, 0)),
            (f"mixamorig:{side}ToeBase", k + 2, (0, -7, 12)),
        ]
    sk = Skeleton(
        tuple(n for n, _, _ in rig),
        np.array([p for _, p, _ in rig]),
        np.array([o for _, _, o in rig], dtype=float),
    )
    roles = names(sk, body_roles(sk))
    assert roles["head"] == ["mixamorig:Neck", "mixamorig:Head", "mixamorig:HeadTop_End"]
    assert roles["arm_L"] == [f"mixamorig:Left{p}" for p in ("Shoulder", "Arm", "ForeArm", "Hand")]
    assert roles["arm_R"][-1] == "mixamorig:RightHand"
    assert roles["leg_R"][-1] == "mixamorig:RightToeBase"
    assert roles["torso"] == ["mixamorig:Hips", "mixamorig:Spine"]
    check_valid(sk, suggest_groups(sk, side="source"))
