"""The skeleton: joint names, a parent-index array and rest offsets, plus topology queries.

Conventions: ``parents[i] < i`` (parents come before children), ``parents[0] == -1`` for the one
root; ``offsets [J, 3]`` are each joint's rest translation in its parent's frame, in the file's
units. ``channels`` keeps each joint's BVH channel layout (e.g. ``("Xposition", ..., "Yrotation")``)
only so that files round-trip; ``end_sites`` are extra leaf points (BVH ``End Site``) with their
parent joint and offset.

The topology queries (depth, chains, distances, paths, limb chains) are what the paper's Groups of
Body Parts need: the representative vector joins the two joints of a group that are furthest
apart in the tree (Section 4.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import SkeletonError, unknown_name

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint tree; validated once on construction."""

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    offsets: np.ndarray  # (J, 3) rest translation in the parent frame
    channels: tuple[tuple[str, ...], ...] = ()
    end_site_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    end_site_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        parents = np.asarray(self.parents, dtype=np.int64)
        n = len(self.names)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        if offsets.ndim == 1 and offsets.size == 3 * n:  # a flat x, y, z, x, y, z... list
            offsets = offsets.reshape(n, 3)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        if n == 0:
            raise SkeletonError("a skeleton needs at least one joint")
        if parents.shape != (n,) or offsets.shape != (n, 3):
            raise SkeletonError(f"{n} names but parents {parents.shape} and offsets {offsets.shape}")
        if parents[0] != -1 or np.any(parents[1:] < 0):
            raise SkeletonError("joint 0 must be the only root (parent -1)")
        if np.any(parents[1:] >= np.arange(1, n)):
            bad = int(np.nonzero(parents[1:] >= np.arange(1, n))[0][0]) + 1
            raise SkeletonError(f"joint {self.names[bad]!r} comes before its parent (or is its own)")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise SkeletonError(f"duplicate joint names: {', '.join(dup)}")
        if not np.all(np.isfinite(offsets)):
            raise SkeletonError("offsets must be finite numbers")
        channels = tuple(tuple(c) for c in self.channels) or _default_channels(n)
        if len(channels) != n:
            raise SkeletonError(f"{n} joints but {len(channels)} channel layouts")
        object.__setattr__(self, "channels", channels)
        esp = np.asarray(self.end_site_parents, dtype=np.int64).reshape(-1)
        eso = np.asarray(self.end_site_offsets, dtype=np.float64)
        if eso.size != 3 * len(esp) or np.any((esp < 0) | (esp >= n)):
            raise SkeletonError("end sites need one valid parent joint each")
        eso = eso.reshape(-1, 3)
        if not np.all(np.isfinite(eso)):
            raise SkeletonError("end site offsets must be finite numbers")
        object.__setattr__(self, "end_site_parents", esp)
        object.__setattr__(self, "end_site_offsets", eso)

    # -- basic facts ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.names)

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str, where: str = "") -> int:
        """Index of joint ``name``; an unknown name raises with the closest suggestions."""
        try:
            return self._index[name]
        except KeyError:
            raise SkeletonError(unknown_name("joint", name, self.names, where)) from None

    def indices(self, names: list[str], where: str = "") -> np.ndarray:
        return np.array([self.index(n, where) for n in names], dtype=np.int64)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        kids: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents[1:], start=1):
            kids[p].append(j)
        return tuple(tuple(k) for k in kids)

    @cached_property
    def depth(self) -> np.ndarray:
        """(J,) number of edges from the root."""
        d = np.zeros(len(self), dtype=np.int64)
        for j in range(1, len(self)):
            d[j] = d[self.parents[j]] + 1
        return d

    @cached_property
    def leaves(self) -> np.ndarray:
        return np.array([j for j, k in enumerate(self.children) if not k], dtype=np.int64)

    @property
    def rotation_orders(self) -> tuple[str, ...]:
        """Per joint Euler order of its rotation channels, e.g. "ZXY" (file layout only)."""
        return tuple(
            "".join(c[0] for c in ch if c in ROTATION_CHANNELS) or "ZXY" for ch in self.channels
        )

    @property
    def has_position_channels(self) -> np.ndarray:
        """(J,) bool: the joint's translation is animated in the file."""
        return np.array([any(c in POSITION_CHANNELS for c in ch) for ch in self.channels])

    # -- topology ------------------------------------------------------------------------------
    def chain_to_root(self, joint: int) -> list[int]:
        """Joint, its parent, ..., the root."""
        chain = [int(joint)]
        while self.parents[chain[-1]] >= 0:
            chain.append(int(self.parents[chain[-1]]))
        return chain

    def is_ancestor(self, ancestor: int, joint: int) -> bool:
        return int(ancestor) in self.chain_to_root(joint)

    def common_ancestor(self, a: int, b: int) -> int:
        up_a = set(self.chain_to_root(a))
        return next(j for j in self.chain_to_root(b) if j in up_a)

    def path(self, a: int, b: int) -> list[int]:
        """Joints on the tree path from ``a`` to ``b``, both included."""
        c = self.common_ancestor(a, b)
        up = self.chain_to_root(a)
        down = self.chain_to_root(b)
        return up[: up.index(c) + 1] + down[: down.index(c)][::-1]

    def distance(self, a: int, b: int) -> int:
        """Topological distance: number of bones between two joints."""
        c = self.common_ancestor(a, b)
        return int(self.depth[a] + self.depth[b] - 2 * self.depth[c])

    @cached_property
    def ancestors(self) -> np.ndarray:
        """[J, J] bool: entry [c, k] is True when k is a proper ancestor of c."""
        return ancestor_matrix(self.parents)

    def distance_matrix(self, joints: np.ndarray | list[int]) -> np.ndarray:
        """[n, n] topological distances between ``joints``, all pairs at once (a Python pair loop
        was 37% of a batch job). Two joints share exactly their deepest common ancestor's
        ancestors-or-self, depth + 1 of them, so one product of the [n, J] ancestor-or-self rows
        counts them."""
        js = np.asarray(joints, dtype=np.int64)
        up = (self.ancestors[js] | (np.arange(len(self)) == js[:, None])).astype(np.int32)
        common_depth = up @ up.T - 1
        return (self.depth[js][:, None] + self.depth[js][None, :] - 2 * common_depth).astype(np.int64)

    def subtree(self, joint: int) -> np.ndarray:
        """The joint and all its descendants (indices ascending)."""
        inside = np.zeros(len(self), dtype=bool)
        inside[joint] = True
        for j in range(joint + 1, len(self)):
            inside[j] = inside[self.parents[j]]
        return np.nonzero(inside)[0]

    def limb_chains(self) -> list[list[int]]:
        """Chains from each branch point (or the root) down to each leaf.

        A chain starts at the first joint after a joint with two or more children (or after the
        root) and follows single children to a leaf; e.g. an arm, a tail, a neck with its head.
        Chains are listed root-side first.
        """
        chains = []
        for leaf in self.leaves:
            chain = [int(leaf)]
            while True:
                p = int(self.parents[chain[-1]])
                if p < 0 or len(self.children[p]) > 1:
                    break
                chain.append(p)
            chains.append(chain[::-1])
        return chains

    def height(self) -> float:
        """Rest-pose extent along the largest axis: the scale for tolerances."""
        return self._rest_extent

    @cached_property
    def _rest_extent(self) -> float:
        # Cached: groups, constraints and reports all ask for it, and each answer is a full FK.
        from .kinematics import rest_positions

        pos = rest_positions(self)
        ext = np.ptp(pos, axis=0).max() if len(self) > 1 else 0.0
        return float(ext) if ext > 0 else 1.0


def _default_channels(n: int) -> tuple[tuple[str, ...], ...]:
    root = POSITION_CHANNELS + ("Zrotation", "Xrotation", "Yrotation")
    rest = ("Zrotation", "Xrotation", "Yrotation")
    return (root,) + (rest,) * (n - 1)


def ancestor_matrix(parents: np.ndarray) -> np.ndarray:
    """[J, J] bool: entry [c, k] is True when k is a proper ancestor of c (parents before children)."""
    n = len(parents)
    anc = np.zeros((n, n), dtype=bool)
    for c in range(1, n):
        anc[c] = anc[parents[c]]
        anc[c, parents[c]] = True
    return anc
