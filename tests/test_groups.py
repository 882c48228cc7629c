"""Groups of body parts, representative vectors, heading frames and alignment (stylegraft.groups)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stylegraft import quat
from stylegraft.errors import SkeletonError, SolveError, StylegraftError
from stylegraft.groups import (
    alignment,
    heading_rotation,
    make_group,
    mirror_matrix,
    representative_vector,
    unit,
)
from stylegraft.skeleton import Skeleton

PROPS = settings(max_examples=60, deadline=None)


def humanoid() -> Skeleton:
    """A small Y-up humanoid: Hips > Spine > Chest > Neck > Head (+ Head_end at the same place),
    Chest > Shoulder/UpperArm/Hand on both sides, Hips > Thigh > Foot on both sides."""
    joints = [
        ("Hips", -1, (0, 100, 0)),
        ("Spine", 0, (0, 10, 0)),
        ("Chest", 1, (0, 15, 0)),
        ("Neck", 2, (0, 15, 0)),
        ("Head", 3, (0, 10, 0)),
        ("Head_end", 4, (0, 0, 0)),  # zero-length bone: same place as Head
        ("Shoulder_L", 2, (5, 10, 0)),
        ("UpperArm_L", 6, (10, 0, 0)),
        ("Hand_L", 7, (25, 0, 0)),
        ("Shoulder_R", 2, (-5, 10, 0)),
        ("UpperArm_R", 9, (-10, 0, 0)),
        ("Hand_R", 10, (-25, 0, 0)),
        ("Thigh_L", 0, (8, -5, 0)),
        ("Foot_L", 12, (0, -90, 0)),
        ("Thigh_R", 0, (-8, -5, 0)),
        ("Foot_R", 14, (0, -90, 0)),
    ]
    names, parents, offsets = zip(*joints)
    return Skeleton(names, np.array(parents), np.array(offsets, dtype=float))


SK = humanoid()


def ids(*names: str) -> list[int]:
    return [SK.index(n) for n in names]


def y_rot(angle_rad: float) -> np.ndarray:
    return quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.asarray(angle_rad))


def x_rot(angle_rad: float) -> np.ndarray:
    return quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.asarray(angle_rad))


def z_rot(angle_rad: float) -> np.ndarray:
    return quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.asarray(angle_rad))


def same_rotation(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.all(np.abs(np.abs(np.sum(a * b, axis=-1)) - 1.0) < tol))


# -- representative vector ------------------------------------------------------------------------
def test_rv_of_a_chain_runs_from_its_root_end_to_its_leaf_end():
    """The RV of a spine-to-head chain is Spine -> Head, whatever order the joints are listed in."""
    assert representative_vector(SK, ids("Head", "Neck", "Spine", "Chest")) == tuple(ids("Spine", "Head"))


def test_rv_picks_the_furthest_pair_of_non_adjacent_joints():
    """Among Chest, Neck and Hand_L the furthest pair is Neck..Hand_L (4 bones), base Neck (nearer the root)."""
    base, lead = representative_vector(SK, ids("Chest", "Neck", "Hand_L"))
    assert (base, lead) == tuple(ids("Neck", "Hand_L"))
    assert SK.distance(base, lead) == 4


def test_rv_tie_prefers_the_base_nearest_the_root():
    """Spine..Hand_L and Neck..Hand_L are both 4 bones: the base nearest the root (Spine) wins."""
    assert SK.distance(*ids("Spine", "Hand_L")) == SK.distance(*ids("Neck", "Hand_L")) == 4
    assert representative_vector(SK, ids("Neck", "Hand_L", "Spine")) == tuple(ids("Spine", "Hand_L"))


def test_rv_of_two_symmetric_joints_is_deterministic():
    """Hand_L and Hand_R (same depth) give one RV between them, the same on every call."""
    rv = representative_vector(SK, ids("Hand_L", "Hand_R"))
    assert set(rv) == set(ids("Hand_L", "Hand_R"))
    assert all(representative_vector(SK, ids("Hand_L", "Hand_R")) == rv for _ in range(3))


@st.composite
def trees_and_groups(draw):
    n = draw(st.integers(2, 14))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    sk = Skeleton(tuple(f"j{i}" for i in range(n)), np.array(parents), np.ones((n, 3)))
    group = draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=n, unique=True))
    return sk, group


@PROPS
@given(trees_and_groups())
def test_rv_is_a_furthest_pair_with_the_shallowest_base_then_the_deepest_lead(case):
    """On random trees the RV maximizes the tree distance, then minimizes the base depth, then maximizes the lead depth."""
    sk, group = case
    base, lead = representative_vector(sk, group)
    assert base in group and lead in group and base != lead
    assert sk.depth[base] <= sk.depth[lead]
    pairs = [(a, b) for a in group for b in group if a != b and sk.depth[a] <= sk.depth[b]]
    best = max(sk.distance(a, b) for a, b in pairs)
    assert sk.distance(base, lead) == best
    far = [(a, b) for a, b in pairs if sk.distance(a, b) == best]
    assert sk.depth[base] == min(sk.depth[a] for a, _ in far)
    assert sk.depth[lead] == max(sk.depth[b] for a, b in far if sk.depth[a] == sk.depth[base])


def test_base_and_lead_can_be_overridden():
    """A group's automatic RV (Spine -> Head) gives way to a given base and lead (Chest -> Neck)."""
    auto = make_group(SK, "head", ["Spine", "Chest", "Neck", "Head"])
    assert (auto.base, auto.lead) == tuple(ids("Spine", "Head"))
    g = make_group(SK, "head", ["Spine", "Chest", "Neck", "Head"], base="Chest", lead="Neck")
    assert (g.base, g.lead) == tuple(ids("Chest", "Neck"))
    only_lead = make_group(SK, "head", ["Spine", "Chest", "Neck", "Head"], lead="Neck")
    assert (only_lead.base, only_lead.lead) == tuple(ids("Spine", "Neck"))


# -- errors ---------------------------------------------------------------------------------------
def test_empty_group_is_an_error_naming_the_group():
    """A group without joints raises a SolveError that names the group."""
    with pytest.raises(SolveError, match=r"group 'head'.*empty"):
        make_group(SK, "head", [])


def test_unknown_joint_suggests_the_closest_name_and_names_the_group():
    """An unknown joint raises a StylegraftError naming the group and suggesting 'Neck' for 'Nek'."""
    with pytest.raises(SkeletonError) as info:
        make_group(SK, "head", ["Chest", "Nek", "Head"])
    msg = str(info.value)
    assert "'Nek'" in msg and "did you mean 'Neck'" in msg
    assert "head" in msg, msg


def test_unknown_joint_error_names_the_project_key_when_given():
    """With ``where`` (the project key path) the unknown-joint message names that key."""
    with pytest.raises(SkeletonError, match=r"source\.groups\.head.*did you mean 'Neck'"):
        make_group(SK, "head", ["Chest", "Nek"], where="source.groups.head")


def test_unknown_base_joint_suggests_the_closest_name():
    """An unknown base override is an error with a suggestion too."""
    with pytest.raises(StylegraftError, match=r"did you mean 'Chest'"):
        make_group(SK, "head", ["Chest", "Neck", "Head"], base="Chets")


def test_position_group_with_one_joint_is_an_error_naming_the_group():
    """A position group of one joint cannot give an RV: a SolveError naming the group and the way out."""
    with pytest.raises(SolveError, match=r"group 'tip'.*one joint.*amplitude"):
        make_group(SK, "tip", ["Head"], features=["position"])


def test_zero_length_rv_is_an_error_naming_the_group():
    """A base and lead at the same place (a zero-length bone) raise a SolveError naming the group and both joints."""
    with pytest.raises(SolveError, match=r"group 'head'.*'Head'.*'Head_end'.*same place"):
        make_group(SK, "head", ["Head", "Head_end"])


def test_base_equal_to_lead_is_an_error():
    """Overriding base and lead with the same joint raises a SolveError."""
    with pytest.raises(SolveError, match=r"group 'head'.*same joint"):
        make_group(SK, "head", ["Chest", "Neck"], base="Neck", lead="Neck")


def test_unknown_feature_is_an_error_naming_the_group():
    """A feature other than position/amplitude raises a SolveError naming the group."""
    with pytest.raises(SolveError, match=r"group 'head'.*'speed'"):
        make_group(SK, "head", ["Chest", "Neck"], features=["speed"])


def test_amplitude_only_group_may_be_a_single_joint():
    """An amplitude-only group needs no RV: one joint is fine and it has no base/lead."""
    g = make_group(SK, "elbow", ["UpperArm_L"], features=["amplitude"])
    assert not g.has_rv and g.base is None and g.lead is None
    assert g.joints.tolist() == ids("UpperArm_L")


# -- heading frame --------------------------------------------------------------------------------
angles = st.floats(-np.radians(179), np.radians(179))
tilts = st.floats(-np.radians(80), np.radians(80))


@PROPS
@given(tilts, st.sampled_from(["x", "z"]))
def test_heading_of_a_pitched_or_rolled_root_is_the_identity(tilt, axis):
    """A root only pitched or rolled (no yaw) has the identity heading: tilt stays in the features."""
    q = x_rot(tilt) if axis == "x" else z_rot(tilt)
    assert same_rotation(heading_rotation(q[None])[0], quat.identity())


@PROPS
@given(angles, tilts, st.sampled_from(["yaw-first", "tilt-first"]), st.sampled_from(["x", "z"]))
def test_heading_of_a_yawed_and_tilted_root_is_its_yaw(yaw, tilt, order, axis):
    """A root yawed by psi and tilted (either composition order) has heading R_y(psi)."""
    t = x_rot(tilt) if axis == "x" else z_rot(tilt)
    q = quat.mul(y_rot(yaw), t) if order == "yaw-first" else quat.mul(t, y_rot(yaw))
    h = heading_rotation(q[None])[0]
    assert same_rotation(h, y_rot(yaw), 1e-9)


def test_heading_is_batched_over_frames():
    """heading_rotation works on [F, 4] and keeps every frame's own yaw."""
    yaws = np.linspace(-3.0, 3.0, 7)
    q = quat.mul(y_rot(yaws), x_rot(np.full(7, 0.4)))
    assert same_rotation(heading_rotation(q), y_rot(yaws))


# -- alignment ------------------------------------------------------------------------------------
unit_vectors = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.2
).map(unit)


@PROPS
@given(unit_vectors, unit_vectors)
def test_alignment_maps_the_source_mean_direction_onto_the_target_one(src, tgt):
    """M is a rotation taking the source RV's mean direction exactly onto the target's."""
    m = alignment(src, tgt)
    assert np.allclose(m @ src, tgt, atol=1e-9)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(m), 1.0)


@PROPS
@given(unit_vectors, unit_vectors, unit_vectors)
def test_mirrored_alignment_reflects_then_aligns(src, tgt, lateral):
    """With a mirror, M = R·F still maps the source direction onto the target and has determinant -1."""
    f = mirror_matrix(lateral)
    m = alignment(src, tgt, mirror=f)
    assert np.allclose(m @ src, tgt, atol=1e-9)
    assert np.isclose(np.linalg.det(m), -1.0)


@PROPS
@given(unit_vectors)
def test_mirror_reflects_the_lateral_axis_and_keeps_the_sagittal_plane(lateral):
    """mirror_matrix(n) sends n to -n and leaves directions perpendicular to n unchanged."""
    f = mirror_matrix(lateral)
    assert np.allclose(f @ lateral, -lateral, atol=1e-12)
    perp = unit(np.cross(lateral, [0.3, 0.5, 0.7] if abs(lateral[1]) < 0.99 else [1.0, 0, 0]))
    assert np.allclose(f @ perp, perp, atol=1e-12)


def test_mirror_swaps_left_and_right_for_an_x_lateral_axis():
    """Mirroring about X maps a left arm pointing +X, down and forward to the right arm: -X, down, forward."""
    f = mirror_matrix(np.array([1.0, 0.0, 0.0]))
    assert np.allclose(f @ [0.6, -0.7, 0.2], [-0.6, -0.7, 0.2])


@pytest.mark.parametrize(
    ("rotate", "axis"), [((90.0, 0.0, 0.0), "x"), ((0.0, 90.0, 0.0), "y"), ((0.0, 0.0, -45.0), "z")]
)
def test_rotate_correction_is_applied_after_the_alignment(rotate, axis):
    """``rotate: [x, y, z]`` degrees turns the aligned direction about the target heading axes."""
    src, tgt = unit(np.array([0.2, 0.9, 0.1])), unit(np.array([0.0, 0.3, 1.0]))
    m = alignment(src, tgt, rotate_deg=rotate)
    angle = np.radians(sum(rotate))
    r = {"x": x_rot, "y": y_rot, "z": z_rot}[axis](angle)
    assert np.allclose(m @ src, quat.rotate(r, tgt), atol=1e-9)
    assert np.allclose(alignment(src, tgt, rotate_deg=(0, 0, 0)) @ src, tgt, atol=1e-9)
