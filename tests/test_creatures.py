"""The paper's target characters (Table 1): skeletons, and neutral walks that are smooth, periodic,
travel forward and plant their feet."""

from __future__ import annotations

import re
from functools import cache

import numpy as np
import pytest
from conftest import SHARED_DATA

from stylegraft import kinematics, quat
from stylegraft.creatures import CREATURES, CreatureError, creature_names, make_creature
from stylegraft.errors import StylegraftError

TABLE_1 = {
    "dragon": (177, 1200),
    "trex": (43, 1200),
    "three-headed": (70, 900),
    "snake": (53, 1000),
    "human": (30, 900),
}
LEGGED = [n for n in CREATURES if CREATURES[n].contacts]
BANDAI_JOINTS = [
    "joint_Root",
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "Shoulder_L",
    "Shoulder_R",
    "UpperArm_L",
    "UpperArm_R",
    "LowerArm_L",
    "LowerArm_R",
    "Hand_L",
    "Hand_R",
    "UpperLeg_L",
    "UpperLeg_R",
    "LowerLeg_L",
    "LowerLeg_R",
    "Foot_L",
    "Foot_R",
    "Toes_L",
    "Toes_R",
]
CONTACT_CM = 1.0  # a contact joint lower than this is on the ground


@cache
def clip(name: str, frames: int | None = None):
    """(motion, joint positions [F, J, 3], end-site positions [F, E, 3]) of a neutral clip."""
    m = make_creature(name, frames)
    rot_w, pos_w = kinematics.forward(m)
    return m, pos_w, kinematics.end_site_positions(m.skeleton, rot_w, pos_w)


def period_frames(name: str) -> int:
    return round(CREATURES[name].period_s * 30)


def legs(name: str) -> dict[str, list[int]]:
    """Contact joint indices grouped by leg (the name before the toe part)."""
    sk = clip(name)[0].skeleton
    groups: dict[str, list[int]] = {}
    for c in CREATURES[name].contacts:
        key = (
            c if not c.startswith("Leg_") else "_".join(c.split("_")[:2])
        )  # Leg_FL_Toe1_1 -> Leg_FL
        groups.setdefault(key, []).append(sk.index(c))
    return groups


def foot_heights(name: str) -> dict[str, np.ndarray]:
    """Per leg, the lowest contact joint's height over the clip."""
    _, pos, _ = clip(name)
    return {leg: pos[:, idx, 1].min(axis=1) for leg, idx in legs(name).items()}


@pytest.mark.parametrize("name", list(TABLE_1))
def test_table1_joint_and_frame_counts(name):
    """Each Table 1 creature has exactly the paper's joint count, default frame count and 30 fps."""
    m = make_creature(name)
    assert (m.skeleton.num_joints, m.num_frames) == TABLE_1[name]
    assert m.fps == 30.0
    assert CREATURES[name].frames == TABLE_1[name][1]


def test_spider_hangs_everything_on_the_root():
    """The spider's root is its whole torso: the head and all eight legs are its direct children."""
    m = make_creature("spider")
    sk = m.skeleton
    kids = {sk.names[k] for k in sk.children[0]}
    assert len(kids) >= 9 and "Head" in kids
    assert {f"Leg_{s}{i}_Coxa" for s in "LR" for i in range(1, 5)} <= kids
    assert m.num_frames == 900 and m.fps == 30.0
    assert all(
        len(sk.subtree(sk.index(f"Leg_{s}{i}_Coxa"))) >= 4 for s in "LR" for i in range(1, 5)
    )


def test_creature_names_lists_the_registry():
    """creature_names() returns every registered creature, the paper's five plus the spider."""
    assert creature_names() == list(CREATURES)
    assert set(creature_names()) == set(TABLE_1) | {"spider"}


@pytest.mark.parametrize("name", creature_names())
def test_skeleton_layout(name):
    """Joints use 6 root / 3 rotation channels and every leaf has an end site with a real length."""
    sk = clip(name)[0].skeleton
    assert sk.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Xrotation",
        "Yrotation",
    )
    assert all(c == ("Zrotation", "Xrotation", "Yrotation") for c in sk.channels[1:])
    assert set(sk.end_site_parents.tolist()) == set(sk.leaves.tolist())
    assert np.all(np.linalg.norm(sk.end_site_offsets, axis=1) > 0.5)
    assert np.all(np.linalg.norm(sk.offsets[1:], axis=1) > 0.5)


@pytest.mark.parametrize("name", creature_names())
def test_finite_unit_quaternions(name):
    """Rotations and root path are finite and every rotation is a unit quaternion."""
    m = clip(name)[0]
    assert np.all(np.isfinite(m.rot_local)) and np.all(np.isfinite(m.root_pos))
    np.testing.assert_allclose(np.linalg.norm(m.rot_local, axis=-1), 1.0, atol=1e-9)


@pytest.mark.parametrize("name", creature_names())
def test_smooth(name):
    """No jitter: bounded angular velocity and acceleration, small position second differences."""
    m, pos, _ = clip(name)
    rel = quat.to_rotvec(
        quat.mul(quat.inv(m.rot_local[:-1]), m.rot_local[1:])
    )  # per-frame rotation
    assert np.linalg.norm(rel, axis=-1).max() < 0.35  # rad per frame (20 degrees)
    assert np.linalg.norm(np.diff(rel, axis=0), axis=-1).max() < 0.3
    size = m.skeleton.height()
    accel = np.linalg.norm(pos[2:] - 2 * pos[1:-1] + pos[:-2], axis=-1)
    assert accel.max() < 0.06 * size
    assert np.median(accel) < 0.005 * size


@pytest.mark.parametrize("name", creature_names())
def test_periodic(name):
    """One period later the root-relative pose is the same; half a period later it is not."""
    p = period_frames(name)
    assert abs(CREATURES[name].period_s * 30 - p) < 1e-9
    m = CREATURES[name].build(2 * p + 1, 30.0)  # evaluated at every frame, not repeated
    rot_w, pos = kinematics.forward(m)
    ends = kinematics.end_site_positions(m.skeleton, rot_w, pos)
    rel = np.concatenate([pos, ends], axis=1) - m.root_pos[:, None]
    size = m.skeleton.height()
    assert np.abs(rel[p:] - rel[: p + 1]).max() < 1e-6 * size
    assert np.abs(rel[p // 2 : p // 2 + p] - rel[:p]).max() > 0.02 * size


@pytest.mark.parametrize("name", creature_names())
def test_travels_forward(name):
    """The root moves along +Z at a steady speed, with only a small sideways and vertical wobble."""
    m = clip(name)[0]
    step = np.diff(m.root_pos, axis=0)
    assert np.all(step[:, 2] > 0)
    speed = (m.root_pos[-1, 2] - m.root_pos[0, 2]) / m.duration
    assert 20.0 < speed < 200.0  # cm/s
    assert np.ptp(m.root_pos[:, 0]) < 0.2 * m.skeleton.height()
    assert np.ptp(m.root_pos[:, 1]) < 0.05 * m.skeleton.height()


@pytest.mark.parametrize("name", LEGGED)
def test_feet_touch_ground_and_lift(name):
    """Every foot reaches the ground (within 2 cm) during stance and lifts clear during swing."""
    for leg, h in foot_heights(name).items():
        assert -0.5 < h.min() < 2.0, leg
        assert h.max() > 4.0, leg
        down = np.mean(h < CONTACT_CM)
        assert 0.45 < down < 0.85, (leg, down)


@pytest.mark.parametrize("name", LEGGED)
def test_planted_feet_do_not_slide(name):
    """While a contact joint is on the ground its horizontal speed averages under 2 cm/s."""
    m, pos, _ = clip(name)
    ci = m.skeleton.indices(list(CREATURES[name].contacts))
    y = pos[:, ci, 1]
    v = np.linalg.norm(np.diff(pos[:, ci][..., [0, 2]], axis=0), axis=-1) * m.fps
    planted = (y[1:] < CONTACT_CM) & (y[:-1] < CONTACT_CM)
    assert planted.mean() > 0.4
    assert v[planted].mean() < 2.0
    assert np.percentile(v[planted], 95) < 5.0


@pytest.mark.parametrize("name", creature_names())
def test_nothing_goes_below_ground(name):
    """No joint or end site sinks more than 1 cm below the ground plane."""
    _, pos, ends = clip(name)
    assert min(pos[..., 1].min(), ends[..., 1].min()) > -1.0


@pytest.mark.parametrize(
    ("name", "min_down"),
    [("human", 1), ("trex", 1), ("three-headed", 1), ("dragon", 2), ("spider", 4)],
)
def test_walk_always_supported(name, min_down):
    """It is a walk, not a run: at every frame enough feet are on the ground."""
    down = np.stack([h < CONTACT_CM for h in foot_heights(name).values()]).sum(axis=0)
    assert down.min() >= min_down


@pytest.mark.parametrize(
    ("name", "together", "opposed"),
    [
        ("human", [], [("ball_l", "ball_r")]),
        ("trex", [], [("Leg_L", "Leg_R")]),
        ("three-headed", [], [("Leg_L", "Leg_R")]),
        (
            "dragon",
            [("Leg_FL", "Leg_BR"), ("Leg_FR", "Leg_BL")],
            [("Leg_FL", "Leg_FR"), ("Leg_BL", "Leg_BR")],
        ),
        (
            "spider",
            [
                ("Leg_L1", "Leg_R2"),
                ("Leg_L1", "Leg_L3"),
                ("Leg_R1", "Leg_L2"),
                ("Leg_R1", "Leg_R3"),
                ("Leg_L1", "Leg_R4"),
            ],
            [("Leg_L1", "Leg_R1"), ("Leg_L1", "Leg_L2"), ("Leg_R3", "Leg_L3")],
        ),
    ],
)
def test_gait_pattern(name, together, opposed):
    """Legs step in pattern: left/right alternate, diagonal pairs (dragon), tetrapods (spider)."""
    h = foot_heights(name)
    for a, b in together:
        assert np.corrcoef(h[a], h[b])[0, 1] > 0.7, (a, b)
    for a, b in opposed:
        assert np.corrcoef(h[a], h[b])[0, 1] < -0.2, (a, b)


@pytest.mark.parametrize("name", LEGGED)
def test_one_step_per_cycle(name):
    """Each foot lifts off exactly once per gait cycle (so the stride matches the root speed)."""
    m = clip(name)[0]
    cycles = m.duration / CREATURES[name].period_s * (2 if name == "dragon" else 1)
    for leg, h in foot_heights(name).items():
        down = h < CONTACT_CM
        lift_offs = np.count_nonzero(down[:-1] & ~down[1:])
        assert abs(lift_offs - cycles) <= 1.0, leg


@pytest.mark.parametrize(
    ("name", "axis", "low", "high"),
    [
        ("dragon", 2, 350, 500),
        ("trex", 2, 420, 580),
        ("human", 1, 168, 182),
        ("snake", 2, 270, 330),
        ("spider", 0, 85, 115),
        ("three-headed", 1, 180, 280),
    ],
)
def test_plausible_size(name, axis, low, high):
    """Rest extent (cm): dragon ~4 m long, T-Rex ~5 m, human ~1.75 m, snake ~3 m, spider ~1 m."""
    sk = clip(name)[0].skeleton
    rest = kinematics.rest_positions(sk)
    pts = np.concatenate([rest, rest[sk.end_site_parents] + sk.end_site_offsets])
    assert low < np.ptp(pts[:, axis]) < high
    assert -1.0 < pts[:, 1].min() < 4.0  # the rest pose stands (or, the snake, lies) on the ground


def test_human_skeleton_differs_from_bandai():
    """The human shares no joint name with the Bandai skeleton and has a different topology."""
    sk = clip("human")[0].skeleton
    assert not set(sk.names) & set(BANDAI_JOINTS)
    bvh = SHARED_DATA / "bandai" / "dataset-1_walk_normal_001.bvh"
    if bvh.exists():  # the real file's hierarchy, when the shared data is present
        header = bvh.read_text().split("MOTION")[0]
        bandai = set(re.findall(r"(?:ROOT|JOINT)\s+(\S+)", header))
        assert bandai == set(BANDAI_JOINTS)
        assert not set(sk.names) & bandai
    assert sk.num_joints != len(BANDAI_JOINTS)
    assert all(n == n.lower() for n in sk.names)


@pytest.mark.parametrize(
    ("name", "roles"),
    [
        (
            "dragon",
            {
                "Neck": 14,
                "Head": 1,
                "Jaw": 1,
                "Tail": 38,
                "Spine": 6,
                "Wing_L_": 31,
                "Wing_R_": 31,
                "Leg_FL_": 11,
                "Leg_FR_": 11,
                "Leg_BL_": 11,
                "Leg_BR_": 11,
                "Toe": 32,
            },
        ),
        (
            "trex",
            {
                "Neck": 3,
                "Head": 1,
                "Jaw": 1,
                "Tail": 12,
                "Spine": 3,
                "Arm_L_": 5,
                "Arm_R_": 5,
                "Leg_L_": 6,
                "Leg_R_": 6,
                "Foot": 2,
            },
        ),
        (
            "three-headed",
            {
                "Neck": 18,
                "Head_": 3,
                "Jaw_": 3,
                "Tail": 13,
                "Spine": 4,
                "Arm_L_": 2,
                "Hand_L": 7,
                "Clavicle_": 2,
                "Leg_L_": 4,
                "Leg_R_": 4,
            },
        ),
        ("snake", {"Spine": 40, "Tail": 11, "Head": 1, "Jaw": 1}),
        (
            "human",
            {
                "spine_": 3,
                "neck": 1,
                "head": 1,
                "clavicle_": 2,
                "upperarm_": 2,
                "lowerarm_": 2,
                "hand_": 2,
                "thigh_": 2,
                "calf_": 2,
                "foot_": 2,
                "ball_": 2,
            },
        ),
        ("spider", {"Leg_L": 20, "Leg_R": 20, "Head": 1, "Fang": 2, "Foot": 8}),
    ],
)
def test_role_names(name, roles):
    """Joint names carry the role words the group suggester relies on, in the documented numbers."""
    names = clip(name)[0].skeleton.names
    for word, count in roles.items():
        assert sum(word in n for n in names) == count, word


def test_three_necks_sway_out_of_phase():
    """The three-headed creature's heads do not move in lockstep."""
    m, pos, _ = clip("three-headed")
    sk = m.skeleton
    x = {s: pos[:, sk.index(f"Head_{s}"), 0] - m.root_pos[:, 0] for s in "LMR"}
    for a, b in (("L", "M"), ("M", "R"), ("L", "R")):
        assert np.corrcoef(x[a], x[b])[0, 1] < 0.8
    assert all(np.ptp(v) > 2.0 for v in x.values())


def test_dragon_wings_flap_and_tail_sways():
    """The dragon's wing tips rise and fall by tens of cm, and its tail tip swings side to side."""
    m, pos, _ = clip("dragon")
    sk = m.skeleton
    for s in "LR":
        assert np.ptp(pos[:, sk.index(f"Wing_{s}_Finger1_6"), 1]) > 60.0
    tail_x = pos[:, sk.index("Tail38"), 0] - m.root_pos[:, 0]
    assert np.ptp(tail_x) > 20.0
    hips_x = pos[:, sk.index("Tail01"), 0] - m.root_pos[:, 0]
    assert np.ptp(tail_x) > 3 * np.ptp(hips_x)


def test_snake_body_follows_its_path():
    """Serpenoid slither: the body moves along itself with little side slip; the head is steady."""
    m, pos, _ = clip("snake")
    sk = m.skeleton
    body = [j for j, n in enumerate(sk.names) if n.startswith(("Spine", "Tail"))]
    tangent = pos[:, body[:-1]] - pos[:, body[1:]]
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    vel = np.diff(pos[:, body[:-1]], axis=0) * m.fps
    along = np.sum(vel * tangent[1:], axis=-1, keepdims=True)
    side = np.linalg.norm(vel - along * tangent[1:], axis=-1)
    assert side.mean() < 0.15 * np.abs(along).mean()
    assert np.ptp(pos[:, body[len(body) // 2], 0] - m.root_pos[:, 0]) > 10.0  # a real lateral wave
    rot_w, _ = kinematics.forward(m)
    fwd = quat.rotate(rot_w[:, [sk.index("Head"), body[10]]], np.array([0.0, 0.0, 1.0]))
    yaw = np.arctan2(fwd[..., 0], fwd[..., 2])
    assert np.ptp(yaw[:, 0]) < 0.5 * np.ptp(yaw[:, 1])


def test_frames_and_fps_parameters():
    """`frames` sets the clip length, `fps` the sampling, and bad values raise the package error."""
    assert make_creature("trex", frames=100).num_frames == 100
    assert make_creature("snake", frames=1).num_frames == 1
    m = make_creature("human", frames=61, fps=60.0)
    assert m.fps == 60.0 and m.duration == pytest.approx(1.0)
    ref = make_creature("human", frames=31)
    np.testing.assert_allclose(kinematics.positions(m)[::2], kinematics.positions(ref), atol=1e-6)
    for bad in (0, -5, 2.5):
        with pytest.raises(CreatureError):
            make_creature("human", frames=bad)
    with pytest.raises(CreatureError):
        make_creature("human", fps=0.0)


@pytest.mark.parametrize("name", creature_names())
def test_long_clips_match_direct_evaluation(name):
    """A clip built by repeating the cycle equals evaluating the motion at every frame directly."""
    frames = 3 * period_frames(name) + 7
    tiled = make_creature(name, frames)
    direct = CREATURES[name].build(frames, 30.0)
    np.testing.assert_allclose(tiled.root_pos, direct.root_pos, atol=1e-8)
    np.testing.assert_allclose(tiled.rot_local, direct.rot_local, atol=1e-9)


def test_hundred_thousand_frames_are_cheap():
    """100,000 frames of the 177-joint dragon build (by repeating one exact cycle) and keep walking."""
    m = make_creature("dragon", frames=100_000)
    assert m.rot_local.shape == (100_000, 177, 4)
    assert np.all(np.diff(m.root_pos[:, 2]) > 0)
    del m


def test_unknown_name_suggests_close_names():
    """A misspelt creature raises the package's error and suggests the intended name."""
    with pytest.raises(StylegraftError, match="did you mean 'dragon'"):
        make_creature("dragn")
    with pytest.raises(CreatureError, match="known: .*spider"):
        make_creature("kraken")
