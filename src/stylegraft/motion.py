"""A motion: the paper's m = {p, q_1 ... q_l} (Section 4) as dense arrays.

``root_pos [F, 3]`` is the root joint's translation, ``rot_local [F, J, 4]`` every joint's
rotation in its parent's frame (unit quaternions, w, x, y, z), ``fps`` the frame rate. Files that
animate translations of other joints too (Bandai's six channels on every joint) keep them in the
optional ``pos_local [F, J, 3]``; where it is ``None`` the skeleton's rest offsets are used. A
``Motion`` is frozen: every stage returns a new one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import quat
from .errors import StylegraftError
from .skeleton import Skeleton


@dataclass(frozen=True, eq=False)
class Motion:
    skeleton: Skeleton
    fps: float
    root_pos: np.ndarray  # [F, 3]
    rot_local: np.ndarray  # [F, J, 4]
    pos_local: np.ndarray | None = None  # [F, J, 3]; row 0 is ignored (root_pos wins)
    name: str = ""

    def __post_init__(self) -> None:
        rot = np.asarray(self.rot_local, dtype=np.float64)
        root = np.asarray(self.root_pos, dtype=np.float64)
        j = self.skeleton.num_joints
        if rot.ndim != 3 or rot.shape[1:] != (j, 4):
            raise StylegraftError(f"rot_local must be [F, {j}, 4], got {rot.shape}")
        if root.shape != (rot.shape[0], 3):
            raise StylegraftError(f"root_pos must be [{rot.shape[0]}, 3], got {root.shape}")
        if rot.shape[0] == 0:
            raise StylegraftError(f"motion {self.name!r} has no frames")
        if not self.fps > 0:
            raise StylegraftError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "rot_local", rot)
        object.__setattr__(self, "root_pos", root)
        object.__setattr__(self, "fps", float(self.fps))
        if self.pos_local is not None:
            pos = np.asarray(self.pos_local, dtype=np.float64)
            if pos.shape != (rot.shape[0], j, 3):
                raise StylegraftError(f"pos_local must be [{rot.shape[0]}, {j}, 3], got {pos.shape}")
            object.__setattr__(self, "pos_local", pos)

    @property
    def num_frames(self) -> int:
        return self.rot_local.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.num_frames) / self.fps

    def translations_local(self) -> np.ndarray:
        """[F, J, 3] every joint's translation in its parent frame, root row = ``root_pos``."""
        if self.pos_local is None:
            t = np.broadcast_to(self.skeleton.offsets, (self.num_frames, self.skeleton.num_joints, 3))
            t = t.copy()
        else:
            t = self.pos_local.copy()
        t[:, 0] = self.root_pos
        return t

    def with_rotations(self, rot_local: np.ndarray, root_pos: np.ndarray | None = None) -> Motion:
        """Same motion with new local rotations (and optionally a new root path)."""
        return replace(self, rot_local=rot_local, root_pos=self.root_pos if root_pos is None else root_pos)

    def slice(self, start: int, stop: int | None = None) -> Motion:
        """Frames ``start:stop``."""
        s = np.s_[start:stop]
        pos = None if self.pos_local is None else self.pos_local[s]
        return replace(self, root_pos=self.root_pos[s], rot_local=self.rot_local[s], pos_local=pos)

    def sample(self, times_s: np.ndarray) -> Motion:
        """The motion at arbitrary times (seconds, clamped to the clip): slerp and lerp."""
        f = np.clip(np.asarray(times_s, dtype=np.float64) * self.fps, 0, self.num_frames - 1)
        i0 = np.floor(f).astype(np.int64)
        i1 = np.minimum(i0 + 1, self.num_frames - 1)
        a = f - i0
        rot = quat.slerp(self.rot_local[i0], self.rot_local[i1], np.repeat(a[:, None], self.skeleton.num_joints, 1))

        def lerp(x: np.ndarray) -> np.ndarray:
            w = a.reshape((-1,) + (1,) * (x.ndim - 1))
            return (1 - w) * x[i0] + w * x[i1]

        pos = None if self.pos_local is None else lerp(self.pos_local)
        return replace(self, root_pos=lerp(self.root_pos), rot_local=rot, pos_local=pos)

    def resample(self, fps: float) -> Motion:
        """The same clip at another frame rate (same duration, first frame kept)."""
        n = int(np.floor(self.duration * fps + 1e-9)) + 1
        return replace(self.sample(np.arange(n) / fps), fps=fps)


def concatenate(motions: list[Motion]) -> Motion:
    """Clips of one skeleton and frame rate, one after the other."""
    if not motions:
        raise StylegraftError("cannot concatenate an empty list of motions")
    first = motions[0]
    for m in motions[1:]:
        if m.skeleton.names != first.skeleton.names or m.fps != first.fps:
            raise StylegraftError(f"cannot concatenate {m.name!r}: different skeleton or fps")
    has_pos = any(m.pos_local is not None for m in motions)
    pos = np.concatenate([m.translations_local() for m in motions]) if has_pos else None
    return replace(
        first,
        root_pos=np.concatenate([m.root_pos for m in motions]),
        rot_local=np.concatenate([m.rot_local for m in motions]),
        pos_local=pos,
    )
