"""Forward kinematics against hand-worked chains and a 4x4-matrix reference written here."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from stylegraft import kinematics, quat
from stylegraft.motion import Motion
from stylegraft.skeleton import Skeleton

PROPS = settings(max_examples=30, deadline=None)
Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])


def rz(deg):
    return quat.from_axis_angle(Z, np.radians(deg))


def rx(deg):
    return quat.from_axis_angle(X, np.radians(deg))


@pytest.fixture
def chain() -> Skeleton:
    """root -> j1 (0,1,0) -> j2 (1,0,0), plus j3 (-1,0,0) off the root; end site on j2."""
    return Skeleton(
        names=("root", "j1", "j2", "j3"),
        parents=np.array([-1, 0, 1, 0]),
        offsets=np.array([[0.0, 0, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]]),
        end_site_parents=[2],
        end_site_offsets=[[0.0, 0.5, 0.0]],
    )


@pytest.fixture
def chain_motion(chain) -> Motion:
    """Frame 0: j1 turned 90 deg about Z. Frame 1: also the root turned 90 deg about X, at (5,0,0)."""
    rot = quat.identity((2, 4))
    rot[:, 1] = rz(90)
    rot[1, 0] = rx(90)
    return Motion(chain, fps=30, root_pos=np.array([[0.0, 0, 0], [5.0, 0, 0]]), rot_local=rot)


def test_forward_hand_worked_chain(chain_motion):
    """World positions and rotations written down by hand for the two frames."""
    rot_w, pos_w = kinematics.forward(chain_motion)
    assert rot_w.shape == (2, 4, 4) and pos_w.shape == (2, 4, 3)
    # frame 0: j1 = (0,1,0); Rz90 takes j2's offset x -> y: j2 = (0,1,0) + (0,1,0)
    np.testing.assert_allclose(pos_w[0], [[0, 0, 0], [0, 1, 0], [0, 2, 0], [-1, 0, 0]], atol=1e-15)
    # frame 1: Rx90 takes y -> z, so j1 = (5,0,1); Rx90 Rz90 takes x -> y -> z: j2 = (5,0,2)
    np.testing.assert_allclose(pos_w[1], [[5, 0, 0], [5, 0, 1], [5, 0, 2], [4, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(rot_w[0, 2], rz(90), atol=1e-15)
    np.testing.assert_allclose(rot_w[1, 1], quat.mul(rx(90), rz(90)), atol=1e-15)
    np.testing.assert_allclose(rot_w[1, 3], rx(90), atol=1e-15)
    np.testing.assert_allclose(kinematics.positions(chain_motion), pos_w)


def test_end_site_hand_worked(chain_motion):
    """The end site (0,0.5,0) on j2: frame 0 Rz90 -> (-0.5,0,0); frame 1 Rx90 Rz90 -> (-0.5,0,0)."""
    rot_w, pos_w = kinematics.forward(chain_motion)
    ends = kinematics.end_site_positions(chain_motion.skeleton, rot_w, pos_w)
    assert ends.shape == (2, 1, 3)
    np.testing.assert_allclose(ends[:, 0], [[-0.5, 2, 0], [4.5, 0, 2]], atol=1e-15)


def test_rest_positions_hand_worked(chain):
    """Rest pose: offsets summed down the tree, the root at its own offset."""
    np.testing.assert_allclose(
        kinematics.rest_positions(chain), [[0, 0, 0], [0, 1, 0], [1, 1, 0], [-1, 0, 0]], atol=0
    )
    lifted = Skeleton(
        chain.names, chain.parents, chain.offsets + [[2.0, 3, 4], [0, 0, 0], [0, 0, 0], [0, 0, 0]]
    )
    np.testing.assert_allclose(
        kinematics.rest_positions(lifted), [[2, 3, 4], [2, 4, 4], [3, 4, 4], [1, 3, 4]], atol=0
    )


# -- random trees against a 4x4 reference ----------------------------------------------------------
def homogeneous(q_wxyz: np.ndarray, t: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(quat.to_xyzw(q_wxyz)).as_matrix()
    m[:3, 3] = t
    return m


def reference_fk(skeleton: Skeleton, rot_local: np.ndarray, trans_local: np.ndarray):
    """World 4x4 transforms composed joint by joint and frame by frame: M_j = M_parent T_j R_j."""
    f, j = rot_local.shape[:2]
    out = np.empty((f, j, 4, 4))
    for a in range(f):
        for b in range(j):
            local = homogeneous(rot_local[a, b], trans_local[a, b])
            p = skeleton.parents[b]
            out[a, b] = local if p < 0 else out[a, p] @ local
    return out


@st.composite
def random_motions(draw, max_joints=12, max_frames=4, with_pos=None):
    """A random tree with random offsets, unit rotations, root path and maybe pos_local."""
    n = draw(st.integers(1, max_joints))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    f = draw(st.integers(1, max_frames))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    sk = Skeleton(
        tuple(f"j{i}" for i in range(n)),
        np.array(parents),
        rng.normal(size=(n, 3)),
        end_site_parents=rng.integers(0, n, size=3),
        end_site_offsets=rng.normal(size=(3, 3)),
    )
    rot = quat.normalize(rng.normal(size=(f, n, 4)))
    use_pos = draw(st.booleans()) if with_pos is None else with_pos
    pos = rng.normal(size=(f, n, 3)) * 2 if use_pos else None
    return Motion(sk, fps=30.0, root_pos=rng.normal(size=(f, 3)) * 3, rot_local=rot, pos_local=pos)


@PROPS
@given(m=random_motions())
def test_forward_matches_matrix_reference(m):
    """World positions and rotations equal the 4x4 chain products, with offsets or pos_local."""
    ref = reference_fk(m.skeleton, m.rot_local, m.translations_local())
    rot_w, pos_w = kinematics.forward(m)
    np.testing.assert_allclose(pos_w, ref[..., :3, 3], atol=1e-10)
    np.testing.assert_allclose(quat.to_matrix(rot_w), ref[..., :3, :3], atol=1e-10)


@PROPS
@given(m=random_motions(with_pos=True))
def test_forward_uses_pos_local_but_root_pos_for_the_root(m):
    """Changing pos_local of the root row changes nothing; of another joint, moves its subtree."""
    _, pos_w = kinematics.forward(m)
    pos = m.pos_local.copy()
    pos[:, 0] += 100.0
    _, same = kinematics.forward(Motion(m.skeleton, m.fps, m.root_pos, m.rot_local, pos))
    np.testing.assert_allclose(same, pos_w, atol=1e-12)
    if len(m.skeleton) > 1:
        pos[:, -1] += 1.0
        _, moved = kinematics.forward(Motion(m.skeleton, m.fps, m.root_pos, m.rot_local, pos))
        assert np.all(np.linalg.norm(moved[:, -1] - pos_w[:, -1], axis=-1) > 0.5)


@PROPS
@given(m=random_motions())
def test_end_sites_match_matrix_reference(m):
    """End site = parent's world transform applied to its offset."""
    ref = reference_fk(m.skeleton, m.rot_local, m.translations_local())
    rot_w, pos_w = kinematics.forward(m)
    ends = kinematics.end_site_positions(m.skeleton, rot_w, pos_w)
    sk = m.skeleton
    hom = np.concatenate([sk.end_site_offsets, np.ones((len(sk.end_site_offsets), 1))], axis=1)
    expected = np.einsum("feij,ej->fei", ref[:, sk.end_site_parents], hom)[..., :3]
    np.testing.assert_allclose(ends, expected, atol=1e-10)


@PROPS
@given(m=random_motions())
def test_local_from_world_inverts_forward(m):
    """local_from_world(forward(m) rotations) gives back the local rotations (up to sign)."""
    rot_w, _ = kinematics.forward(m)
    back = kinematics.local_from_world(m.skeleton, rot_w)
    sign = np.where(np.sum(back * m.rot_local, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(back, sign * m.rot_local, atol=1e-12)
    np.testing.assert_array_equal(back[:, 0], rot_w[:, 0])


@PROPS
@given(m=random_motions(max_frames=6))
def test_multi_frame_forward_equals_per_frame(m):
    """FK of all frames at once equals FK of each one-frame slice."""
    rot_w, pos_w = kinematics.forward(m)
    for f in range(m.num_frames):
        r1, p1 = kinematics.forward(m.slice(f, f + 1))
        np.testing.assert_allclose(r1[0], rot_w[f], atol=1e-14)
        np.testing.assert_allclose(p1[0], pos_w[f], atol=1e-14)


@PROPS
@given(m=random_motions(max_frames=1, with_pos=False))
def test_rest_positions_is_identity_pose_fk(m):
    """rest_positions equals FK with identity rotations and the root at its rest offset."""
    sk = m.skeleton
    rest = Motion(sk, 30.0, sk.offsets[:1], quat.identity((1, len(sk))))
    np.testing.assert_allclose(
        kinematics.rest_positions(sk), kinematics.positions(rest)[0], atol=1e-12
    )
    ref = reference_fk(sk, quat.identity((1, len(sk))), sk.offsets[None])
    np.testing.assert_allclose(kinematics.rest_positions(sk), ref[0, :, :3, 3], atol=1e-12)


def test_forward_arrays_does_not_modify_inputs(chain_motion):
    """forward_arrays reads its inputs only."""
    rot = chain_motion.rot_local.copy()
    trans = chain_motion.translations_local()
    trans0 = trans.copy()
    kinematics.forward_arrays(chain_motion.skeleton, rot, trans)
    np.testing.assert_array_equal(rot, chain_motion.rot_local)
    np.testing.assert_array_equal(trans, trans0)
