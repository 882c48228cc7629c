"""Skeleton validation and topology queries, on a hand-built biped and on random trees."""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stylegraft.errors import SkeletonError, StylegraftError
from stylegraft.skeleton import Skeleton

PROPS = settings(max_examples=40, deadline=None)

#        name         parent  offset
BIPED = [
    ("Hips", -1, (0.0, 1.0, 0.0)),  # 0
    ("Spine", 0, (0.0, 0.2, 0.0)),  # 1
    ("Chest", 1, (0.0, 0.3, 0.0)),  # 2
    ("Neck", 2, (0.0, 0.2, 0.0)),  # 3
    ("Head", 3, (0.0, 0.15, 0.0)),  # 4
    ("LShoulder", 2, (0.2, 0.1, 0.0)),  # 5
    ("LElbow", 5, (0.3, 0.0, 0.0)),  # 6
    ("LHand", 6, (0.25, 0.0, 0.0)),  # 7
    ("RShoulder", 2, (-0.2, 0.1, 0.0)),  # 8
    ("RElbow", 8, (-0.3, 0.0, 0.0)),  # 9
    ("RHand", 9, (-0.25, 0.0, 0.0)),  # 10
    ("LHip", 0, (0.1, 0.0, 0.0)),  # 11
    ("LKnee", 11, (0.0, -0.45, 0.0)),  # 12
    ("LFoot", 12, (0.0, -0.45, 0.05)),  # 13
    ("RHip", 0, (-0.1, 0.0, 0.0)),  # 14
    ("RKnee", 14, (0.0, -0.45, 0.0)),  # 15
    ("RFoot", 15, (0.0, -0.45, 0.05)),  # 16
]


def make(rows) -> Skeleton:
    names, parents, offsets = zip(*rows)
    return Skeleton(names=names, parents=np.array(parents), offsets=np.array(offsets))


@pytest.fixture
def biped() -> Skeleton:
    return make(BIPED)


@st.composite
def trees(draw, max_joints=25):
    """Random valid skeletons: parent of joint i drawn from 0..i-1."""
    n = draw(st.integers(1, max_joints))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    offsets = np.arange(3 * n, dtype=float).reshape(n, 3) % 7 - 3
    return Skeleton(
        names=tuple(f"j{i}" for i in range(n)), parents=np.array(parents), offsets=offsets
    )


def bfs_distances(sk: Skeleton, start: int) -> list[int]:
    """Reference: hop counts over the undirected bone graph."""
    adj = [[] for _ in range(len(sk))]
    for j in range(1, len(sk)):
        adj[j].append(int(sk.parents[j]))
        adj[int(sk.parents[j])].append(j)
    dist = [-1] * len(sk)
    dist[start] = 0
    todo = deque([start])
    while todo:
        a = todo.popleft()
        for b in adj[a]:
            if dist[b] < 0:
                dist[b] = dist[a] + 1
                todo.append(b)
    return dist


# -- construction --------------------------------------------------------------------------------
def test_valid_construction_normalises_types(biped):
    """Names become a tuple, parents int64, offsets float64 (J, 3); default channels ZXY."""
    assert biped.names[0] == "Hips" and isinstance(biped.names, tuple)
    assert biped.parents.dtype == np.int64 and biped.offsets.dtype == np.float64
    assert biped.offsets.shape == (17, 3) and len(biped) == biped.num_joints == 17
    assert biped.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Xrotation",
        "Yrotation",
    )
    assert biped.channels[5] == ("Zrotation", "Xrotation", "Yrotation")
    assert biped.rotation_orders == ("ZXY",) * 17
    assert biped.has_position_channels.tolist() == [True] + [False] * 16
    assert biped.end_site_parents.shape == (0,) and biped.end_site_offsets.shape == (0, 3)


def test_flat_offsets_are_read_as_rows():
    """A flat x, y, z, x, y, z list of 3J numbers is the same as the (J, 3) array."""
    sk = Skeleton(("a", "b"), [-1, 0], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(sk.offsets, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize(
    "names, parents, offsets, match",
    [
        (("a", "b", "c"), [-1, 2, 0], np.zeros((3, 3)), "'b' comes before its parent"),
        (("a", "b", "c"), [-1, 0, 2], np.zeros((3, 3)), "'c' comes before its parent"),
        (("a", "b"), [-1, -1], np.zeros((2, 3)), "only root"),
        (("a", "b"), [0, -1], np.zeros((2, 3)), "only root"),
        (("a", "b", "c"), [-1, 0, -1], np.zeros((3, 3)), "only root"),
        (("a", "b"), [-1, 0, 1], np.zeros((2, 3)), "2 names but parents"),
        (("a", "b"), [-1, 0], np.zeros((3, 3)), "offsets"),
        (("a", "b"), [-1, 0], np.zeros((2, 2)), "offsets"),  # 4 numbers: not even x, y, z rows
        (
            ("a", "b", "c", "d"),
            [-1, 0, 1, 2],
            np.zeros((3, 4)),
            "offsets",
        ),  # 12 numbers, wrong layout
        (("a", "b", "a"), [-1, 0, 1], np.zeros((3, 3)), "duplicate joint names: a"),
        (("a", "b"), [-1, 0], [[0, 0, 0], [np.nan, 0, 0]], "finite"),
        (("a", "b"), [-1, 0], [[0, 0, np.inf], [0, 0, 0]], "finite"),
        ((), [], np.zeros((0, 3)), "at least one joint"),
    ],
)
def test_constructor_rejects_inconsistent_skeletons(names, parents, offsets, match):
    """Unsorted parents, several roots, shape mismatches, duplicates, NaN/inf raise SkeletonError."""
    with pytest.raises(SkeletonError, match=match):
        Skeleton(names=names, parents=np.array(parents), offsets=np.array(offsets, dtype=float))


def test_constructor_checks_channels_and_end_sites():
    """Channel layouts must match the joint count; end sites need a valid parent and x, y, z."""
    args = (("a", "b"), [-1, 0], np.zeros((2, 3)))
    with pytest.raises(SkeletonError, match="2 joints but 1 channel layouts"):
        Skeleton(*args, channels=(("Xrotation",),))
    for esp, eso in [
        ([2], [[0, 0, 1]]),
        ([-1], [[0, 0, 1]]),
        ([0, 1], [[0, 0, 1]]),
        ([1], [[0, 1]]),
    ]:
        with pytest.raises(SkeletonError, match="end sites"):
            Skeleton(*args, end_site_parents=esp, end_site_offsets=eso)
    with pytest.raises(SkeletonError, match="finite"):
        Skeleton(*args, end_site_parents=[1], end_site_offsets=[[0, np.nan, 0]])
    sk = Skeleton(*args, end_site_parents=[1, 1], end_site_offsets=[[0, 1, 0], [0, 2, 0]])
    assert sk.end_site_parents.tolist() == [1, 1] and sk.end_site_offsets.shape == (2, 3)


def test_skeleton_error_is_a_stylegraft_error():
    """The CLI catches StylegraftError; SkeletonError must be one."""
    assert issubclass(SkeletonError, StylegraftError)


def test_rotation_orders_follow_the_channels():
    """rotation_orders reads the rotation channel letters in file order; position flags too."""
    sk = Skeleton(
        ("r", "a", "b"),
        [-1, 0, 1],
        np.zeros((3, 3)),
        channels=(
            ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation"),
            ("Xrotation", "Yrotation", "Zrotation", "Xposition", "Yposition", "Zposition"),
            (),
        ),
    )
    assert sk.rotation_orders == ("YXZ", "XYZ", "ZXY")
    assert sk.has_position_channels.tolist() == [True, True, False]


# -- names ---------------------------------------------------------------------------------------
def test_index_and_suggestions(biped):
    """index finds names; an unknown one raises SkeletonError suggesting the close name."""
    assert biped.index("Head") == 4 and biped.index("RFoot") == 16
    np.testing.assert_array_equal(biped.indices(["LHand", "Hips"]), [7, 0])
    with pytest.raises(
        SkeletonError, match=r"joint 'Hed' is not in retarget map; did you mean 'Head'"
    ):
        biped.index("Hed", where="retarget map")
    with pytest.raises(SkeletonError, match=r"'Zzzz' is not known \(known: Hips, Spine"):
        biped.index("Zzzz")
    with pytest.raises(SkeletonError, match="'Lhand'"):
        biped.indices(["Head", "Lhand"])


# -- topology on the biped -----------------------------------------------------------------------
def test_children_depth_leaves(biped):
    """Hand-checked children lists, depths and leaves of the biped."""
    assert biped.children[0] == (1, 11, 14)
    assert biped.children[2] == (3, 5, 8)
    assert biped.children[4] == ()
    assert biped.depth.tolist() == [0, 1, 2, 3, 4, 3, 4, 5, 3, 4, 5, 1, 2, 3, 1, 2, 3]
    assert biped.leaves.tolist() == [4, 7, 10, 13, 16]


def test_chain_to_root_and_ancestors(biped):
    """chain_to_root walks parents to the root; is_ancestor and common_ancestor agree."""
    assert biped.chain_to_root(7) == [7, 6, 5, 2, 1, 0]
    assert biped.chain_to_root(0) == [0]
    assert biped.is_ancestor(2, 7) and biped.is_ancestor(7, 7) and not biped.is_ancestor(7, 2)
    assert not biped.is_ancestor(11, 7)
    assert biped.common_ancestor(7, 10) == 2
    assert biped.common_ancestor(7, 16) == 0
    assert biped.common_ancestor(3, 4) == 3


def test_path_in_both_directions(biped):
    """Paths go up to the common ancestor and down again; reversed for b -> a."""
    assert biped.path(7, 10) == [7, 6, 5, 2, 8, 9, 10]
    assert biped.path(10, 7) == [10, 9, 8, 2, 5, 6, 7]
    assert biped.path(7, 16) == [7, 6, 5, 2, 1, 0, 14, 15, 16]
    assert biped.path(1, 4) == [1, 2, 3, 4]  # straight down
    assert biped.path(4, 1) == [4, 3, 2, 1]  # straight up
    assert biped.path(5, 5) == [5]


def test_distance_by_hand(biped):
    """Bone counts between joints, and the distance matrix built from them."""
    assert biped.distance(7, 10) == 6
    assert biped.distance(7, 16) == 8
    assert biped.distance(4, 0) == 4
    assert biped.distance(13, 13) == 0
    m = biped.distance_matrix([4, 7, 13])
    np.testing.assert_array_equal(m, [[0, 5, 7], [5, 0, 8], [7, 8, 0]])
    assert m.dtype == np.int64


def test_subtree(biped):
    """subtree is the joint and every descendant, ascending."""
    assert biped.subtree(2).tolist() == [2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert biped.subtree(11).tolist() == [11, 12, 13]
    assert biped.subtree(7).tolist() == [7]
    assert biped.subtree(0).tolist() == list(range(17))


def test_limb_chains_of_a_biped(biped):
    """Neck+head, both arms and both legs, each starting right after a branch point."""
    chains = biped.limb_chains()
    assert chains == [[3, 4], [5, 6, 7], [8, 9, 10], [11, 12, 13], [14, 15, 16]]
    for chain in chains:
        assert len(biped.children[biped.parents[chain[0]]]) >= 2  # starts after a branch point
        assert all(len(biped.children[j]) == 1 for j in chain[:-1])  # no branching inside


def test_limb_chains_with_a_tail_and_a_stub():
    """A tail off the hips is a chain; a one-joint twig off the chest is a chain of one."""
    rows = BIPED + [
        ("Tail1", 0, (0, 0, -0.2)),
        ("Tail2", 17, (0, 0, -0.2)),
        ("Twig", 2, (0, 0, 0.1)),
    ]
    sk = make(rows)
    chains = sk.limb_chains()
    assert [17, 18] in chains and [19] in chains and [3, 4] in chains
    assert len(chains) == 7


def test_height(biped):
    """Largest rest-pose extent: y from foot (0.1) to head (1.85); degenerate cases give 1."""
    assert biped.height() == pytest.approx(1.75, abs=1e-12)
    assert Skeleton(("a",), [-1], [[3.0, 4.0, 5.0]]).height() == 1.0
    assert Skeleton(("a", "b"), [-1, 0], np.zeros((2, 3))).height() == 1.0
    stick = Skeleton(("a", "b", "c"), [-1, 0, 1], [[9, 9, 9], [0, 0, -2.0], [0.5, 0, -1.0]])
    assert stick.height() == pytest.approx(3.0)


# -- properties on random trees ------------------------------------------------------------------
@PROPS
@given(sk=trees(), data=st.data())
def test_distance_and_path_on_random_trees(sk, data):
    """distance is the BFS hop count, symmetric, a metric, and len(path) - 1; paths walk bones."""
    n = len(sk)
    a, b, c = (data.draw(st.integers(0, n - 1)) for _ in range(3))
    ref = bfs_distances(sk, a)
    assert sk.distance(a, b) == ref[b]
    assert sk.distance(a, b) == sk.distance(b, a)
    assert (sk.distance(a, b) == 0) == (a == b)
    assert sk.distance(a, c) <= sk.distance(a, b) + sk.distance(b, c)
    p = sk.path(a, b)
    assert p[0] == a and p[-1] == b and len(set(p)) == len(p)
    assert len(p) - 1 == sk.distance(a, b)
    assert sk.path(b, a) == p[::-1]
    for x, y in itertools.pairwise(p):
        assert sk.parents[x] == y or sk.parents[y] == x
    assert sk.common_ancestor(a, b) in p
    assert sk.distance_matrix(list(range(n)))[a].tolist() == ref


@PROPS
@given(sk=trees())
def test_tree_queries_on_random_trees(sk):
    """depth, chain_to_root, subtree and leaves agree with their definitions."""
    n = len(sk)
    for j in range(n):
        chain = sk.chain_to_root(j)
        assert chain[0] == j and chain[-1] == 0 and len(chain) == sk.depth[j] + 1
        assert all(sk.parents[x] == y for x, y in itertools.pairwise(chain))
        expected_sub = [k for k in range(n) if j in sk.chain_to_root(k)]
        assert sk.subtree(j).tolist() == expected_sub
    is_parent = set(sk.parents[1:].tolist())
    assert sk.leaves.tolist() == [j for j in range(n) if j not in is_parent]
    for chain in sk.limb_chains():
        assert chain[-1] in sk.leaves
        assert all(sk.parents[y] == x for x, y in itertools.pairwise(chain))
        assert all(len(sk.children[x]) == 1 for x in chain[:-1])
