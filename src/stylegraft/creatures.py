"""The paper's target characters (Table 1), each with a neutral periodic walk: the demo targets.

Each creature is a :class:`~stylegraft.skeleton.Skeleton` built here plus a neutral motion that is a
smooth function of time (sinusoids of the gait phase), so any frame count can be generated and the
clip repeats exactly every ``period_s`` seconds (in root-relative coordinates). Conventions: Y up,
centimetres, the character faces and travels along +Z, +X is the character's left; joints of the
left side are named ``*_L`` (or ``*_l`` for the human), the right ``*_R``.

Legs are not keyframed by angle: every foot follows a planned world trajectory (planted during
stance, lifted on a smooth arc during swing, stride = root speed x period) and a vectorised
analytic two-bone IK turns it into local rotations, so stance feet do not slide. Everything is
vectorised over frames; Python loops run over joints and legs only.

=============  ======  ======  ========================================================
creature       joints  frames  body
=============  ======  ======  ========================================================
dragon         177     1200    quadruped, long neck and tail, two membrane wings
trex           43      1200    biped with tiny arms and a long tail
three-headed   70      900     biped with three necks and heads, arms and a tail
snake          53      1000    serpenoid slither, no limbs
human          30      900     biped, skeleton and names unlike the Bandai source
spider         45      900     eight legs and a head all on the root (the paper's Fig. 5)
=============  ======  ======  ========================================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import jv

from . import quat
from .errors import StylegraftError, unknown_name
from .kinematics import rest_positions
from .motion import Motion
from .skeleton import Skeleton

TAU = 2.0 * np.pi
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")


class CreatureError(StylegraftError):
    """An unknown creature name or an invalid frame count / frame rate."""


# ---------------------------------------------------------------------------------------------
# Skeleton construction
# ---------------------------------------------------------------------------------------------
class _Rig:
    """Accumulates joints (parents always before children) and end sites, then builds a Skeleton."""

    def __init__(self, root: str, root_height: float) -> None:
        self.names: list[str] = [root]
        self.parents: list[int] = [-1]
        self.offsets: list[np.ndarray] = [np.array([0.0, root_height, 0.0])]
        self.ends: dict[str, np.ndarray] = {}
        self._index = {root: 0}

    def add(
        self, name: str, parent: str, offset: Sequence[float], end: Sequence[float] | None = None
    ) -> str:
        self._index[name] = len(self.names)
        self.names.append(name)
        self.parents.append(self._index[parent])
        self.offsets.append(np.asarray(offset, dtype=np.float64))
        if end is not None:
            self.ends[name] = np.asarray(end, dtype=np.float64)
        return name

    def chain(
        self,
        names: Sequence[str],
        parent: str,
        offsets: Sequence[Sequence[float]],
        end: Sequence[float] | None = None,
    ) -> list[str]:
        """Joints each the child of the previous; ``end`` is the last joint's end site."""
        for name, off in zip(names, offsets, strict=True):
            self.add(name, parent, off)
            parent = name
        if end is not None:
            self.ends[names[-1]] = np.asarray(end, dtype=np.float64)
        return list(names)

    def skeleton(self) -> Skeleton:
        has_child = set(self.parents[1:])
        esp, eso = [], []
        for j, name in enumerate(self.names):
            if j in has_child:
                continue
            end = self.ends.get(name)
            if end is None:  # continue the incoming bone by half its length
                off = self.offsets[j]
                end = 0.5 * off if np.linalg.norm(off) > 0 else np.array([0.0, 0.0, 1.0])
            esp.append(j)
            eso.append(end)
        channels = (ROOT_CHANNELS,) + (JOINT_CHANNELS,) * (len(self.names) - 1)
        return Skeleton(
            tuple(self.names),
            np.array(self.parents),
            np.array(self.offsets),
            channels,
            np.array(esp, dtype=np.int64),
            np.array(eso).reshape(-1, 3),
        )


def _polyline(
    lengths: Sequence[float],
    pitch_deg: Sequence[float],
    yaw_deg: float | Sequence[float] = 0.0,
    back: bool = False,
) -> np.ndarray:
    """Offsets of a chain with given segment lengths; pitch is elevation above horizontal (degrees),
    yaw turns from +Z toward +X; ``back`` points the chain along -Z."""
    n = len(lengths)
    p = np.radians(np.broadcast_to(np.asarray(pitch_deg, dtype=float), (n,)))
    y = np.radians(np.broadcast_to(np.asarray(yaw_deg, dtype=float), (n,)))
    fwd = -1.0 if back else 1.0
    l_arr = np.asarray(lengths, dtype=float)
    return np.stack(
        [
            l_arr * np.cos(p) * np.sin(y) * fwd,
            l_arr * np.sin(p),
            l_arr * np.cos(p) * np.cos(y) * fwd,
        ],
        -1,
    )


def _fan(length: float, angle_deg: float, side: float) -> np.ndarray:
    """A horizontal vector pointing out to ``side`` (+1 left / -1 right), swept by ``angle_deg``
    toward +Z (positive) or -Z (negative)."""
    a = np.radians(angle_deg)
    return np.array([side * length * np.cos(a), 0.0, length * np.sin(a)])


# ---------------------------------------------------------------------------------------------
# Animation state and helpers
# ---------------------------------------------------------------------------------------------
def _rv(x: object = 0.0, y: object = 0.0, z: object = 0.0) -> np.ndarray:
    """Rotation vectors ``[..., 3]`` from per-axis angles (radians), broadcast together."""
    return np.stack(
        np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)), -1
    )


def _side(rv: np.ndarray, side: float) -> np.ndarray:
    """Mirror a left-side rotation vector to the right side (reflection through the YZ plane)."""
    return rv * np.array([1.0, side, side])


def _hump(phi: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """0 outside [a, c], rising smoothly (C1) to 1 at b, then back to 0 at c."""
    rise = 0.5 * (1.0 - np.cos(np.pi * np.clip((phi - a) / (b - a), 0.0, 1.0)))
    fall = 0.5 * (1.0 + np.cos(np.pi * np.clip((phi - b) / (c - b), 0.0, 1.0)))
    return np.where(phi < b, rise, fall)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _basis(a: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Orthonormal frames ``[..., 3, 3]`` whose columns are a, n (made orthogonal to a), a x n."""
    a = _unit(a)
    n = _unit(n - np.sum(n * a, axis=-1, keepdims=True) * a)
    return np.stack([a, n, quat.cross(a, n)], axis=-1)


class _Pose:
    """Local rotations being filled in, plus cached world transforms of already-posed joints."""

    def __init__(self, skel: Skeleton, t: np.ndarray) -> None:
        self.skel = skel
        self.t = t
        # Joint-major [J, F, 4]: each joint's frames are contiguous while it is being filled in.
        self.rot = np.zeros((skel.num_joints, len(t), 4))
        self.rot[..., 0] = 1.0
        self.root_pos = np.zeros((len(t), 3))
        self.rest = rest_positions(skel)
        self._world: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def j(self, name: str) -> int:
        return self.skel.index(name)

    def set_q(self, names: str | Sequence[str], q: np.ndarray) -> None:
        """Set local rotations ``[F, 4]`` (shared by all ``names``) or ``[F, n, 4]``."""
        if isinstance(names, str):
            self.rot[self.j(names)] = q
            return
        idx = self.skel.indices(list(names))
        self.rot[idx] = q[None] if q.ndim == 2 else np.moveaxis(q, 1, 0)

    def set_rv(self, names: str | Sequence[str], rv: np.ndarray) -> None:
        """Set local rotations from rotation vectors ``[F, 3]`` (one joint) or ``[F, n, 3]``."""
        self.set_q(names, quat.from_rotvec(rv))

    def set_seq(self, name: str, *rvs: np.ndarray) -> None:
        """Local rotation R(rvs[0]) R(rvs[1]) ...: the last one is applied first (local axes)."""
        q = quat.from_rotvec(rvs[0])
        for rv in rvs[1:]:
            q = quat.mul(q, quat.from_rotvec(rv))
        self.set_q(name, q)

    def world(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """World rotation ``[F, 4]`` and position ``[F, 3]`` of joint ``j`` (ancestors posed)."""
        if j not in self._world:
            if j == 0:
                self._world[0] = (self.rot[0], self.root_pos)
            else:
                qp, pp = self.world(int(self.skel.parents[j]))
                self._world[j] = (
                    quat.mul(qp, self.rot[j]),
                    pp + quat.rotate(qp, self.skel.offsets[j]),
                )
        return self._world[j]

    def joint_origin(self, j: int) -> np.ndarray:
        """World position ``[F, 3]`` of joint ``j`` (depends on its ancestors only)."""
        qp, pp = self.world(int(self.skel.parents[j]))
        return pp + quat.rotate(qp, self.skel.offsets[j])

    def motion(self, fps: float, name: str) -> Motion:
        rot = np.ascontiguousarray(np.moveaxis(quat.make_continuous(self.rot, axis=1), 1, 0))
        return Motion(self.skel, fps, self.root_pos, rot, name=name)


# ---------------------------------------------------------------------------------------------
# Legs: planned foot trajectories + analytic two-bone IK
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Leg:
    """One leg: ``upper`` and ``lower`` are solved by IK so ``foot``'s contacts follow the plan.

    ``contacts`` are children of ``foot`` at the same height (toes); ``toes`` get the toe rotation.
    ``aim`` (spider coxa) is a joint above ``upper`` that yaws the whole leg toward its foot.
    ``pitch`` (rad, + = toes down) tilts the foot around its contact point from ``heel`` of the
    cycle before lift-off through the swing; ``curl`` bends the toes during swing.
    """

    upper: str
    lower: str
    foot: str
    contacts: tuple[str, ...]
    phase: float
    pole: tuple[float, float, float]
    toes: tuple[str, ...] = ()
    aim: str | None = None
    lift: float = 10.0
    pitch: float = 0.0
    heel: float = 0.0
    curl: float = 0.0
    shift: float = 0.0  # moves the planned footfalls forward (cm)


_CLEAR = 0.1  # fraction of the swing spent lifting (and setting down) the foot before it travels


def _gait_phase(t: np.ndarray, period: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
    tau = t / period + offset
    cycle = np.floor(tau)
    return cycle, tau - cycle


def _solve_leg(pose: _Pose, leg: _Leg, period: float, speed: float, duty: float) -> None:
    """Pose one leg for all frames: plan its contact point, then IK the two bones above the foot."""
    sk, rest, t = pose.skel, pose.rest, pose.t
    up, lo, ft = pose.j(leg.upper), pose.j(leg.lower), pose.j(leg.foot)
    ci = sk.indices(list(leg.contacts))
    cycle, phi = _gait_phase(t, period, leg.phase)
    u = np.clip((phi - duty) / (1.0 - duty), 0.0, 1.0)  # swing progress, 0 through stance
    # The foot first lifts, then travels (zero velocity at both ends), then sets down.
    u_travel = np.clip((u - _CLEAR) / (1.0 - 2.0 * _CLEAR), 0.0, 1.0)
    ease = u_travel - np.sin(TAU * u_travel) / TAU
    bump = 0.5 * (1.0 - np.cos(TAU * u))

    # Planned contact point: fixed in the world during stance, one stride further after each swing.
    c_rest = rest[ci].mean(axis=0)
    rel = c_rest - rest[0]
    stride = speed * period
    target = np.empty((len(t), 3))
    target[:, 0] = rel[0]
    target[:, 1] = c_rest[1] + leg.lift * bump
    target[:, 2] = stride * (cycle + ease + 0.5 * duty - leg.phase) + rel[2] + leg.shift

    # Foot orientation in the world: flat in stance, tilted about its contact point around lift-off.
    start = duty - leg.heel
    peak = duty + 0.35 * (1.0 - duty) if leg.heel == 0 else duty
    tilt = leg.pitch * _hump(phi, start, peak, 1.0)
    q_foot = quat.from_rotvec(_rv(tilt))
    if leg.aim is not None:
        a = pose.j(leg.aim)
        q_par, _ = pose.world(int(sk.parents[a]))
        origin = pose.joint_origin(a)
        d0 = (c_rest - rest[a]) * np.array([1.0, 0.0, 1.0])
        d = (target - origin) * np.array([1.0, 0.0, 1.0])
        yaw = np.arctan2(d0[2] * d[:, 0] - d0[0] * d[:, 2], d0[0] * d[:, 0] + d0[2] * d[:, 2])
        q_aim = quat.from_rotvec(_rv(0.0, yaw))
        pose.set_q(leg.aim, quat.mul(quat.inv(q_par), q_aim))
        q_parent = q_aim
        hip = origin + quat.rotate(q_aim, sk.offsets[up])
        q_foot = quat.mul(q_aim, q_foot)
    else:
        q_parent, _ = pose.world(int(sk.parents[up]))
        hip = pose.joint_origin(up)
    c_local = sk.offsets[ci].mean(axis=0)
    ankle = target - quat.rotate(q_foot, c_local)

    # Two-bone IK, knee in the plane of hip, ankle and the pole direction.
    l1, l2 = np.linalg.norm(sk.offsets[lo]), np.linalg.norm(sk.offsets[ft])
    d = ankle - hip
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    u_dir = d / dist
    pole = np.asarray(leg.pole, dtype=float)
    v_dir = _unit(pole - np.sum(pole * u_dir, -1, keepdims=True) * u_dir)
    dc = np.clip(dist, abs(l1 - l2) + 1e-6, (l1 + l2) * (1.0 - 1e-6))
    cos_a = (l1 * l1 + dc * dc - l2 * l2) / (2.0 * l1 * dc)
    sin_a = np.sqrt(np.maximum(0.0, 1.0 - cos_a * cos_a))
    knee = hip + l1 * (cos_a * u_dir + sin_a * v_dir)
    end = hip + dc * u_dir
    n = quat.cross(u_dir, v_dir)

    p0, k0, a0 = rest[up], rest[lo], rest[ft]
    u0 = _unit(a0 - p0)
    v0 = (k0 - p0) - np.dot(k0 - p0, u0) * u0
    if np.linalg.norm(v0) < 1e-3 * l1:  # straight rest leg: bend toward the pole
        v0 = pole - np.dot(pole, u0) * u0
    n0 = np.cross(u0, _unit(v0))
    r_up = _basis(knee - hip, n) @ _basis(k0 - p0, n0).T
    r_lo = _basis(end - knee, n) @ _basis(a0 - k0, n0).T
    q_up, q_lo = quat.from_matrix(r_up), quat.from_matrix(r_lo)
    pose.set_q(leg.upper, quat.mul(quat.inv(q_parent), q_up))
    pose.set_q(leg.lower, quat.mul(quat.inv(q_up), q_lo))
    pose.set_q(leg.foot, quat.mul(quat.inv(q_lo), q_foot))

    if leg.toes:
        # Toes stay flat on the ground while the heel lifts, then relax and curl during swing.
        keep = np.where(phi < duty, 1.0, 0.5 * (1.0 + np.cos(np.pi * u)))
        toe = quat.from_rotvec(_rv(-tilt * keep + leg.curl * bump))
        pose.set_q(list(leg.toes), np.repeat(toe[:, None], len(leg.toes), axis=1))


# ---------------------------------------------------------------------------------------------
# Dragon: 177 joints
# ---------------------------------------------------------------------------------------------
_DRAGON_T = 2.0  # gait cycle (s); the wings flap once every two cycles
_DRAGON_NECK, _DRAGON_TAIL, _DRAGON_FINGERS, _DRAGON_FINGER_SEGS = 14, 38, 4, 6


def _dragon_rig() -> Skeleton:
    rig = _Rig("Hips", 98.0)
    spine = rig.chain(
        [f"Spine{k}" for k in range(1, 7)],
        "Hips",
        [(0, 2, 16), (0, 1, 16), (0, 1, 16), (0, 1, 16), (0, 0, 16), (0, 3, 14)],
    )
    neck = [f"Neck{k}" for k in range(1, _DRAGON_NECK + 1)]
    neck_off = _polyline([10.0] + [8.0] * (_DRAGON_NECK - 1), np.linspace(55, 5, _DRAGON_NECK))
    rig.chain(neck, spine[-1], neck_off)
    rig.add("Head", neck[-1], (0, 3, 8), end=(0, -6, 40))
    rig.add("Jaw", "Head", (0, -7, 5), end=(0, -3, 32))
    rig.chain(
        [f"Tongue{k}" for k in range(1, 5)],
        "Jaw",
        [(0, 2, 5), (0, 0, 6), (0, 0, 6), (0, 0, 5)],
        end=(0, 0, 4),
    )
    for s, x in (("L", 1.0), ("R", -1.0)):
        rig.chain(
            [f"Horn_{s}_1", f"Horn_{s}_2"],
            "Head",
            [(6 * x, 9, 6), (3 * x, 5, -10)],
            end=(2 * x, 3, -12),
        )
        rig.add(f"Eye_{s}", "Head", (7 * x, 4, 20), end=(1 * x, 0, 2))
    tail_len = np.linspace(8.0, 2.6, _DRAGON_TAIL)
    tail_off = _polyline(tail_len, np.linspace(-16, 4, _DRAGON_TAIL), back=True)
    tail_off[0] = (0, -1, -14)
    rig.chain(
        [f"Tail{k:02d}" for k in range(1, _DRAGON_TAIL + 1)], "Hips", tail_off, end=(0, 0, -3)
    )
    for s, x in (("L", 1.0), ("R", -1.0)):
        w = f"Wing_{s}_"
        rig.chain(
            [w + "Clavicle", w + "UpperArm", w + "Forearm", w + "Hand"],
            "Spine5",
            [(8 * x, 12, 2), (12 * x, 3, 0), (45 * x, 0, -2), (55 * x, 0, 2)],
        )
        rig.chain(
            [w + f"Thumb{k}" for k in (1, 2, 3)],
            w + "Hand",
            [(3 * x, 1, 4), (2 * x, 0, 5), (1 * x, 0, 4)],
            end=(0, -1, 3),
        )
        for f, (angle, total) in enumerate(
            zip((8, -22, -52, -82), (132, 116, 96, 74), strict=True), start=1
        ):
            seg = _fan(total / _DRAGON_FINGER_SEGS, angle, x)
            names = [w + f"Finger{f}_{k}" for k in range(1, _DRAGON_FINGER_SEGS + 1)]
            rig.chain(
                names, w + "Hand", [_fan(6, angle, x)] + [seg] * (_DRAGON_FINGER_SEGS - 1), end=seg
            )
    for leg, parent, hip, bones in (
        ("FL", "Spine5", (20, -14, 4), [(0, -36, -10), (0, -36, 10), (0, -17, 5)]),
        ("FR", "Spine5", (-20, -14, 4), [(0, -36, -10), (0, -36, 10), (0, -17, 5)]),
        ("BL", "Hips", (20, -8, -4), [(0, -34, 14), (0, -36, -14), (0, -20, 8)]),
        ("BR", "Hips", (-20, -8, -4), [(0, -34, 14), (0, -36, -14), (0, -20, 8)]),
    ):
        x = 1.0 if leg.endswith("L") else -1.0
        p = f"Leg_{leg}_"
        rig.chain([p + "Upper", p + "Lower", p + "Foot"], parent, [hip] + bones[:2])
        foot_y, foot_z = bones[2][1], bones[2][2]
        for k, (dx, dz) in enumerate(((-6, -2), (-2, 1), (2, 1), (6, -2)), start=1):
            rig.chain(
                [p + f"Toe{k}_1", p + f"Toe{k}_2"],
                p + "Foot",
                [(dx * x, foot_y, foot_z + dz), (dx * 0.2 * x, 0, 8)],
                end=(0, 0, 5),
            )
    return rig.skeleton()


def _dragon(frames: int, fps: float) -> Motion:
    skel = _dragon_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    T, speed, duty = _DRAGON_T, 45.0, 0.62
    w, w2 = TAU / T, TAU / (2 * T)
    sin, cos = np.sin, np.cos
    lag = 0.3 * T  # mid-stance of the FL/BR pair
    pose.root_pos[:, 0] = 1.5 * sin(w * (t - lag))
    pose.root_pos[:, 1] = 98.0 - 5.0 + 1.5 * cos(2 * w * (t - lag))
    pose.root_pos[:, 2] = speed * t
    pose.set_rv("Hips", _rv(0.012 * sin(2 * w * t), 0.035 * sin(w * t), 0.025 * cos(w * t)))

    k = np.arange(1, 7)
    pose.set_rv(
        [f"Spine{i}" for i in k],
        _rv(0.006 * sin(2 * w * t[:, None] - 0.3 * k), -0.012 * sin(w * t[:, None] - 0.35 * k)),
    )
    k = np.arange(_DRAGON_NECK)
    neck = [f"Neck{i}" for i in range(1, _DRAGON_NECK + 1)]
    pose.set_rv(
        neck,
        _rv(
            0.018 * sin(2 * w * t[:, None] - 0.9 - 0.25 * k),
            0.02 * sin(w * t[:, None] + 0.6 - 0.18 * k),
            0.006 * sin(w * t[:, None] - 0.2 * k),
        ),
    )
    pose.set_rv(
        "Head",
        _rv(-0.12 * sin(2 * w * t - 0.9 - 0.25 * _DRAGON_NECK) + 0.05, -0.1 * sin(w * t - 1.9)),
    )
    pose.set_rv("Jaw", _rv(0.1 + 0.07 * sin(w2 * t)))
    k = np.arange(1, 5)
    pose.set_rv(
        [f"Tongue{i}" for i in k],
        _rv(0.03 * sin(w2 * t[:, None] - 0.5 * k), 0.02 * sin(w * t[:, None] - k)),
    )
    k = np.arange(_DRAGON_TAIL)
    amp = 0.018 + 0.03 * k / _DRAGON_TAIL
    pose.set_rv(
        [f"Tail{i:02d}" for i in range(1, _DRAGON_TAIL + 1)],
        _rv(0.01 * sin(2 * w * t[:, None] - 0.2 * k), amp * sin(w * t[:, None] - 0.75 - 0.2 * k)),
    )

    # Wings: a slow flap (elevation) while the wing opens (up) and folds (down); fingers trail.
    flap = sin(w2 * t)
    fold = 0.55 - 0.3 * flap
    spread = np.radians(np.array([8, -22, -52, -82]))
    for s, x in (("L", 1.0), ("R", -1.0)):
        n = f"Wing_{s}_"
        pose.set_rv(n + "Clavicle", _side(_rv(0.0, 0.05 * fold, 0.12 * flap), x))
        pose.set_seq(
            n + "UpperArm",
            _side(_rv(0.0, 0.0, 0.1 + 0.45 * flap), x),
            _side(_rv(0.0, 0.9 * fold), x),
        )
        pose.set_rv(n + "Forearm", _side(_rv(0.0, -1.7 * fold, -0.05 * flap), x))
        pose.set_rv(n + "Hand", _side(_rv(0.0, 1.3 * fold, 0.08 * sin(w2 * t - 0.6)), x))
        pose.set_rv([n + f"Thumb{i}" for i in (1, 2, 3)], _side(_rv(0.0, -0.2 * fold, -0.1), x))
        for f in range(_DRAGON_FINGERS):
            close = 0.75 * fold * (spread[f] - spread[-1])
            segs = np.arange(_DRAGON_FINGER_SEGS)
            trail = 0.05 * sin(w2 * t[:, None] - 0.8 - 0.35 * segs - 0.3 * f)
            base_y = np.where(segs == 0, 1.0, 0.0) * close[:, None]
            pose.set_rv(
                [n + f"Finger{f + 1}_{i}" for i in segs + 1],
                _side(
                    _rv(0.0, base_y + 0.02 * fold[:, None] * segs, -0.03 * (segs > 0) + trail), x
                ),
            )

    legs = []
    for leg, phase in (("FL", 0.0), ("BR", -0.04), ("FR", 0.5), ("BL", 0.46)):
        p = f"Leg_{leg}_"
        toes = tuple(p + f"Toe{k}_1" for k in range(1, 5))
        front = leg[0] == "F"
        legs.append(
            _Leg(
                p + "Upper",
                p + "Lower",
                p + "Foot",
                toes,
                phase,
                (0.0, 0.0, -1.0 if front else 1.0),
                toes=toes,
                lift=14.0,
                pitch=0.45,
                curl=-0.25,
                shift=-6.0 if front else 2.0,
            )
        )
    for leg in legs:
        _solve_leg(pose, leg, T, speed, duty)
    return pose.motion(fps, "dragon_neutral_walk")


# ---------------------------------------------------------------------------------------------
# T-Rex: 43 joints
# ---------------------------------------------------------------------------------------------
_TREX_T, _TREX_TAIL = 1.6, 12


def _trex_rig() -> Skeleton:
    rig = _Rig("Pelvis", 138.0)
    rig.chain(["Spine1", "Spine2", "Spine3"], "Pelvis", [(0, 3, 24), (0, 3, 24), (0, 2, 22)])
    rig.chain(["Neck1", "Neck2", "Neck3"], "Spine3", [(0, 6, 12), (0, 8, 10), (0, 6, 10)])
    rig.add("Head", "Neck3", (0, 5, 10), end=(0, -6, 64))
    rig.add("Jaw", "Head", (0, -12, 8), end=(0, -5, 50))
    for s, x in (("L", 1.0), ("R", -1.0)):
        rig.chain(
            [f"Arm_{s}_Upper", f"Arm_{s}_Lower", f"Arm_{s}_Hand"],
            "Spine3",
            [(16 * x, -22, 6), (2 * x, -16, 6), (0, -6, 14)],
        )
        rig.add(f"Arm_{s}_Finger1", f"Arm_{s}_Hand", (1.5 * x, -1, 6), end=(0, -2, 5))
        rig.add(f"Arm_{s}_Finger2", f"Arm_{s}_Hand", (-1.5 * x, -1, 6), end=(0, -2, 5))
    tail_off = _polyline(np.linspace(38, 16, _TREX_TAIL), np.linspace(-8, 2, _TREX_TAIL), back=True)
    tail_off[0] = (0, 0, -22)
    rig.chain(
        [f"Tail{k:02d}" for k in range(1, _TREX_TAIL + 1)], "Pelvis", tail_off, end=(0, 0, -12)
    )
    for s, x in (("L", 1.0), ("R", -1.0)):
        p = f"Leg_{s}_"
        rig.chain(
            [p + "Thigh", p + "Shin", p + "Foot"],
            "Pelvis",
            [(20 * x, -10, 0), (0, -50, 22), (0, -52, -22)],
        )
        for k, (dx, dz, ex) in enumerate(((-7, 10, -3), (0, 13, 0), (7, 10, 3)), start=1):
            rig.add(p + f"Toe{k}", p + "Foot", (dx * x, -26, dz), end=(ex * x, 0, 16))
    return rig.skeleton()


def _trex(frames: int, fps: float) -> Motion:
    skel = _trex_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    T, speed, duty = _TREX_T, 85.0, 0.6
    w = TAU / T
    sin, cos = np.sin, np.cos
    mid = 0.5 * duty * T  # mid-stance of the left leg
    pose.root_pos[:, 0] = 3.0 * cos(w * (t - mid))
    pose.root_pos[:, 1] = 138.0 - 7.0 + 2.5 * cos(2 * w * (t - mid))
    pose.root_pos[:, 2] = speed * t
    pose.set_rv("Pelvis", _rv(0.02 * sin(2 * w * t), 0.06 * sin(w * t), -0.04 * cos(w * (t - mid))))
    k = np.arange(3)
    pose.set_rv(
        ["Spine1", "Spine2", "Spine3"],
        _rv(-0.005 * sin(2 * w * t[:, None]), -0.02 * sin(w * t[:, None] - 0.3 * k)),
    )
    pose.set_rv(
        ["Neck1", "Neck2", "Neck3"],
        _rv(
            0.03 * sin(2 * w * (t[:, None] - mid) - 0.4 * k), -0.02 * sin(w * t[:, None] - 0.4 * k)
        ),
    )
    pose.set_rv("Head", _rv(-0.08 * sin(2 * w * (t - mid) - 1.2), 0.04 * sin(w * t - 1.6)))
    pose.set_rv("Jaw", _rv(0.06 + 0.04 * sin(w * t)))
    for s, x in (("L", 1.0), ("R", -1.0)):
        ph = 0.0 if s == "L" else np.pi
        pose.set_rv(
            f"Arm_{s}_Upper", _side(_rv(0.15 * sin(w * t + ph), 0.0, 0.05 * sin(w * t + ph)), x)
        )
        pose.set_rv(f"Arm_{s}_Lower", _side(_rv(-0.25 + 0.1 * sin(w * t + ph - 0.5)), x))
        pose.set_rv(f"Arm_{s}_Hand", _side(_rv(0.1 * sin(w * t + ph - 1.0)), x))
        pose.set_rv(
            [f"Arm_{s}_Finger1", f"Arm_{s}_Finger2"],
            _side(_rv(0.2 + 0.1 * sin(w * t + ph - 1.4)), x),
        )
    k = np.arange(_TREX_TAIL)
    pose.set_rv(
        [f"Tail{i:02d}" for i in range(1, _TREX_TAIL + 1)],
        _rv(
            0.012 * sin(2 * w * (t[:, None] - mid) - 0.3 * k),
            -(0.025 + 0.02 * k / _TREX_TAIL) * sin(w * t[:, None] - 0.35 * k),
        ),
    )
    for s, phase in (("L", 0.0), ("R", 0.5)):
        p = f"Leg_{s}_"
        toes = (p + "Toe1", p + "Toe2", p + "Toe3")
        _solve_leg(
            pose,
            _Leg(
                p + "Thigh",
                p + "Shin",
                p + "Foot",
                toes,
                phase,
                (0.0, 0.0, 1.0),
                toes=toes,
                lift=22.0,
                pitch=0.55,
                curl=-0.35,
            ),
            T,
            speed,
            duty,
        )
    return pose.motion(fps, "trex_neutral_walk")


# ---------------------------------------------------------------------------------------------
# Three-headed creature: 70 joints
# ---------------------------------------------------------------------------------------------
_THREE_T, _THREE_TAIL = 1.2, 13


def _arm_chain(
    rig: _Rig,
    parent: str,
    s: str,
    x: float,
    clav: Sequence[float],
    bones: Sequence[float],
    fingers: int,
    finger_len: float,
    clav_name: str,
    fmt: Callable[[str, str], str],
) -> None:
    """Clavicle + T-pose arm along +/-X with ``fingers`` two-segment fingers.

    ``bones`` = clavicle, upper arm, lower arm and palm lengths.
    """
    clavicle, upper, lower, hand = bones
    rig.chain(
        [clav_name, fmt("Upper", s), fmt("Lower", s), fmt("Hand", s)],
        parent,
        [clav, (clavicle * x, 0, 0), (upper * x, 0, 0), (lower * x, 0, 0)],
    )
    for f in range(fingers):
        dz = (f - (fingers - 1) / 2) * 2.5
        seg = (finger_len * x, 0, 0)
        names = [fmt(f"Finger{f + 1}_1", s), fmt(f"Finger{f + 1}_2", s)]
        rig.chain(names, fmt("Hand", s), [(hand * x, 0, dz), seg], end=(0.7 * finger_len * x, 0, 0))


def _three_rig() -> Skeleton:
    rig = _Rig("Hips", 115.0)
    spine = rig.chain(
        [f"Spine{k}" for k in range(1, 5)],
        "Hips",
        [(0, 12, -1), (0, 14, 0), (0, 14, 1), (0, 14, 1)],
    )
    for s, base, direction in (
        ("L", (16, 16, 0), (4.5, 5.5, 1)),
        ("M", (0, 19, 2), (0, 6.5, 1.5)),
        ("R", (-16, 16, 0), (-4.5, 5.5, 1)),
    ):
        names = [f"Neck{k}_{s}" for k in range(1, 7)]
        rig.chain(names, spine[-1], [base] + [direction] * 5)
        rig.add(f"Head_{s}", names[-1], (0, 5, 1), end=(0, 10, 16))
        rig.add(f"Jaw_{s}", f"Head_{s}", (0, -1, 6), end=(0, -4, 12))
    for s, x in (("L", 1.0), ("R", -1.0)):
        _arm_chain(
            rig,
            spine[-1],
            s,
            x,
            (7 * x, 10, 0),
            (16.0, 34.0, 31.0, 10.0),
            3,
            5.0,
            f"Clavicle_{s}",
            lambda part, side: (
                f"Arm_{side}_{part}"
                if part in ("Upper", "Lower")
                else (f"Hand_{side}" if part == "Hand" else f"Hand_{side}_{part}")
            ),
        )
    tail_off = _polyline(
        np.linspace(13, 5, _THREE_TAIL), np.linspace(-45, -20, _THREE_TAIL), back=True
    )
    rig.chain(
        [f"Tail{k:02d}" for k in range(1, _THREE_TAIL + 1)],
        "Hips",
        [(0, -4, -12)] + list(tail_off[1:]),
        end=(0, -1, -4),
    )
    for s, x in (("L", 1.0), ("R", -1.0)):
        p = f"Leg_{s}_"
        rig.chain(
            [p + "Thigh", p + "Shin", p + "Foot", p + "Toe"],
            "Hips",
            [(14 * x, -8, 0), (0, -50, 0), (0, -48, 0), (0, -9, 17)],
            end=(0, 0, 9),
        )
    return rig.skeleton()


def _biped_arms(
    pose: _Pose,
    t: np.ndarray,
    w: float,
    names: Callable[[str, str], str],
    clav: Callable[[str], str],
    down: float,
    swing: float,
    fingers: Sequence[str],
    labels: tuple[str, str] = ("L", "R"),
) -> None:
    """Arms lowered from the T-pose, swinging opposite to the legs (left arm forward at 0.5)."""
    sin = np.sin
    for s, x in ((labels[0], 1.0), (labels[1], -1.0)):
        ph = 0.0 if x > 0 else np.pi  # left leg is forward at phase 0, so the left arm is back
        pose.set_rv(clav(s), _side(_rv(0.0, 0.04 * sin(w * t + ph), 0.03 * sin(2 * w * t)), x))
        pose.set_seq(
            names("Upper", s),
            _side(_rv(swing * sin(w * t + ph + np.pi / 2)), x),
            _side(_rv(0.0, 0.0, -down), x),
        )
        pose.set_rv(
            names("Lower", s), _side(_rv(0.0, -0.2 - 0.12 * (1 - sin(w * t + ph + np.pi / 2))), x)
        )
        pose.set_rv(names("Hand", s), _side(_rv(0.05 * sin(w * t + ph), 0.0, -0.1), x))
        fn = [f.format(s=s) for f in fingers]
        pose.set_rv(fn, _side(_rv(0.0, 0.0, -0.3 - 0.05 * sin(w * t + ph)), x))


def _three_headed(frames: int, fps: float) -> Motion:
    skel = _three_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    T, speed, duty = _THREE_T, 95.0, 0.6
    w = TAU / T
    sin, cos = np.sin, np.cos
    mid = 0.5 * duty * T
    pose.root_pos[:, 0] = 3.0 * cos(w * (t - mid))
    pose.root_pos[:, 1] = 115.0 - 7.5 + 2.5 * cos(2 * w * (t - mid))
    pose.root_pos[:, 2] = speed * t
    pose.set_rv(
        "Hips", _rv(0.03 + 0.015 * sin(2 * w * t), 0.07 * sin(w * t), -0.04 * cos(w * (t - mid)))
    )
    k = np.arange(4)
    pose.set_rv(
        [f"Spine{i}" for i in range(1, 5)],
        _rv(
            0.01 * sin(2 * w * t[:, None] - 0.5) + 0.01,
            -0.025 * sin(w * t[:, None] - 0.2 * k),
            0.012 * cos(w * (t[:, None] - mid)),
        ),
    )
    k = np.arange(6)
    for s, x, ph in (("L", 1.0, 0.0), ("M", 1.0, 2.1), ("R", -1.0, 4.2)):
        pose.set_rv(
            [f"Neck{i}_{s}" for i in range(1, 7)],
            _rv(
                0.02 * sin(2 * w * t[:, None] + ph - 0.3 * k),
                0.035 * sin(w * t[:, None] + ph - 0.25 * k),
                0.03 * x * sin(w * t[:, None] + ph + 1.0 - 0.25 * k),
            ),
        )
        pose.set_rv(
            f"Head_{s}", _rv(-0.06 * sin(2 * w * t + ph - 1.8), 0.12 * sin(w * t + ph - 1.5))
        )
        pose.set_rv(f"Jaw_{s}", _rv(0.08 + 0.06 * sin(w * t + ph)))
    _biped_arms(
        pose,
        t,
        w,
        lambda part, s: f"Arm_{s}_{part}" if part != "Hand" else f"Hand_{s}",
        lambda s: f"Clavicle_{s}",
        down=1.2,
        swing=0.35,
        fingers=[f"Hand_{{s}}_Finger{f}_{k}" for f in (1, 2, 3) for k in (1, 2)],
    )
    k = np.arange(_THREE_TAIL)
    pose.set_rv(
        [f"Tail{i:02d}" for i in range(1, _THREE_TAIL + 1)],
        _rv(
            0.02 * sin(2 * w * t[:, None] - 0.3 * k),
            -(0.04 + 0.03 * k / _THREE_TAIL) * sin(w * t[:, None] - 0.4 * k),
        ),
    )
    for s, phase in (("L", 0.0), ("R", 0.5)):
        p = f"Leg_{s}_"
        _solve_leg(
            pose,
            _Leg(
                p + "Thigh",
                p + "Shin",
                p + "Foot",
                (p + "Toe",),
                phase,
                (0.0, 0.0, 1.0),
                toes=(p + "Toe",),
                lift=7.0,
                pitch=0.55,
                heel=0.15,
                shift=-6.0,
            ),
            T,
            speed,
            duty,
        )
    return pose.motion(fps, "three_headed_neutral_walk")


# ---------------------------------------------------------------------------------------------
# Snake: 53 joints
# ---------------------------------------------------------------------------------------------
_SNAKE_SPINE, _SNAKE_TAIL = 40, 11
_SNAKE_WAVE = 110.0  # wavelength along the body (cm of arc)
_SNAKE_SPEED = 33.0  # cm/s along the body's path
_SNAKE_AMP = 0.9  # heading amplitude (rad)


def _snake_rig() -> Skeleton:
    rig = _Rig("Spine01", 3.0)
    spine = [f"Spine{k:02d}" for k in range(1, _SNAKE_SPINE + 1)]
    for k, name in enumerate(spine[1:], start=1):
        rig.add(name, spine[k - 1], (0, 0, -6.0))
    tail = [f"Tail{k:02d}" for k in range(1, _SNAKE_TAIL + 1)]
    rig.chain(
        tail,
        spine[-1],
        [(0, 0, -float(v)) for v in np.linspace(5.5, 2.0, _SNAKE_TAIL)],
        end=(0, 0, -2),
    )
    rig.add("Head", "Spine01", (0, 1, 4), end=(0, -1, 10))
    rig.add("Jaw", "Head", (0, -1.5, 1.5), end=(0, -0.5, 8))
    return rig.skeleton()


def _serpenoid_path(
    s: np.ndarray, k: float, amp: float, terms: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Position (x, z) at arc length ``s`` on the curve of heading ``amp * sin(k s)``.

    Integrated in closed form with the Jacobi-Anger expansion of cos/sin(amp sin(k s)).
    """
    z = jv(0, amp) * s
    x = np.zeros_like(s)
    for n in range(1, terms + 1):
        z = z + 2 * jv(2 * n, amp) * np.sin(2 * n * k * s) / (2 * n * k)
        m = 2 * n - 1
        x = x - 2 * jv(m, amp) * np.cos(m * k * s) / (m * k)
    return x, z


def _snake(frames: int, fps: float) -> Motion:
    skel = _snake_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    kw = TAU / _SNAKE_WAVE
    s0 = _SNAKE_SPEED * t  # arc length travelled by the front of the body
    body = skel.indices(
        [f"Spine{k:02d}" for k in range(1, _SNAKE_SPINE + 1)]
        + [f"Tail{k:02d}" for k in range(1, _SNAKE_TAIL + 1)]
    )
    lengths = np.array(
        [np.linalg.norm(skel.offsets[b]) for b in body[1:]]
        + [np.linalg.norm(skel.end_site_offsets[-1])]
    )
    arc = np.concatenate([[0.0], np.cumsum(lengths)])  # arc position of each joint behind the front
    mid = arc[:-1] + 0.5 * lengths  # bone midpoints
    # Each bone points back along the path the front has travelled: its heading is the path heading
    # at its midpoint, so every body point follows the same track (no sideways slip).
    heading = _SNAKE_AMP * np.sin(kw * (s0[:, None] - mid))  # [F, bones]
    x, z = _serpenoid_path(s0, kw, _SNAKE_AMP)
    pose.root_pos[:] = np.stack([x, np.full_like(x, 3.0), z], -1)
    local = heading.copy()
    local[:, 1:] = heading[:, 1:] - heading[:, :-1]
    pose.set_rv(list(np.array(skel.names)[body]), _rv(0.0, local))
    w = TAU * _SNAKE_SPEED / _SNAKE_WAVE
    # The head looks mostly forward: it cancels most of the neck's heading.
    pose.set_rv("Head", _rv(-0.12 + 0.03 * np.sin(w * t), -0.8 * heading[:, 0]))
    pose.set_rv("Jaw", _rv(0.03 + 0.03 * np.sin(2 * w * t) ** 8))
    return pose.motion(fps, "snake_neutral_slither")


# ---------------------------------------------------------------------------------------------
# Human: 30 joints, a convention unlike the Bandai skeleton
# ---------------------------------------------------------------------------------------------
_HUMAN_T = 1.0


def _human_rig() -> Skeleton:
    rig = _Rig("pelvis", 99.0)
    rig.chain(
        ["spine_01", "spine_02", "spine_03", "neck_01", "head"],
        "pelvis",
        [(0, 9, -1), (0, 12, 0), (0, 12, 1), (0, 18, -1), (0, 10, 1.5)],
        end=(0, 15, 1),
    )
    for s, x in (("l", 1.0), ("r", -1.0)):
        rig.chain(
            [f"clavicle_{s}", f"upperarm_{s}", f"lowerarm_{s}", f"hand_{s}"],
            "spine_03",
            [(3 * x, 10, 0), (15 * x, 1, -1), (29 * x, 0, 0), (26 * x, 0, 0)],
        )
        rig.chain(
            [f"thumb_01_{s}", f"thumb_02_{s}"],
            f"hand_{s}",
            [(2 * x, -1, 3), (3 * x, 0, 2)],
            end=(2 * x, 0, 1),
        )
        rig.chain(
            [f"index_01_{s}", f"index_02_{s}"],
            f"hand_{s}",
            [(9 * x, 0, 2), (4 * x, 0, 0)],
            end=(3 * x, 0, 0),
        )
        rig.chain(
            [f"thigh_{s}", f"calf_{s}", f"foot_{s}", f"ball_{s}"],
            "pelvis",
            [(9 * x, -5, 0), (0, -44, 0), (0, -43, 0), (0, -7, 13)],
            end=(0, 0, 7),
        )
    return rig.skeleton()


def _human(frames: int, fps: float) -> Motion:
    skel = _human_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    T, speed, duty = _HUMAN_T, 105.0, 0.6
    w = TAU / T
    sin, cos = np.sin, np.cos
    mid = 0.5 * duty * T
    pose.root_pos[:, 0] = 2.0 * cos(w * (t - mid))
    pose.root_pos[:, 1] = 99.0 - 5.5 + 1.5 * cos(2 * w * (t - mid))
    pose.root_pos[:, 2] = speed * t
    pose.set_rv(
        "pelvis", _rv(0.04 + 0.02 * sin(2 * w * t), 0.08 * sin(w * t), -0.05 * cos(w * (t - mid)))
    )
    k = np.arange(3)
    pose.set_rv(
        ["spine_01", "spine_02", "spine_03"],
        _rv(
            -0.01 + 0.008 * sin(2 * w * t[:, None]),
            -0.045 * sin(w * t[:, None] - 0.1 * k),
            0.02 * cos(w * (t[:, None] - mid)),
        ),
    )
    pose.set_rv(
        "neck_01", _rv(-0.02 - 0.015 * sin(2 * w * t), 0.03 * sin(w * t), 0.01 * cos(w * t))
    )
    pose.set_rv("head", _rv(-0.01 - 0.02 * sin(2 * w * t - 0.6), 0.01 * sin(w * t)))
    _biped_arms(
        pose,
        t,
        w,
        lambda part, s: f"{part.lower()}arm_{s}" if part != "Hand" else f"hand_{s}",
        lambda s: f"clavicle_{s}",
        down=1.3,
        swing=0.3,
        fingers=["thumb_01_{s}", "thumb_02_{s}", "index_01_{s}", "index_02_{s}"],
        labels=("l", "r"),
    )
    for s, phase in (("l", 0.0), ("r", 0.5)):
        _solve_leg(
            pose,
            _Leg(
                f"thigh_{s}",
                f"calf_{s}",
                f"foot_{s}",
                (f"ball_{s}",),
                phase,
                (0.0, 0.0, 1.0),
                toes=(f"ball_{s}",),
                lift=6.0,
                pitch=0.6,
                heel=0.18,
                shift=-6.0,
            ),
            T,
            speed,
            duty,
        )
    return pose.motion(fps, "human_neutral_walk")


# ---------------------------------------------------------------------------------------------
# Spider: everything hangs off the root (Fig. 5)
# ---------------------------------------------------------------------------------------------
_SPIDER_T = 1.0
_SPIDER_ANGLES = (45.0, 15.0, -15.0, -45.0)  # leg 1 (front) .. 4 (back), degrees toward +Z


def _spider_rig() -> Skeleton:
    femur, tibia, tarsus = 24.0, 28.0, 16.0
    drop = (
        -femur * np.sin(np.radians(45))
        + tibia * np.sin(np.radians(65))
        + tarsus * np.sin(np.radians(80))
    )
    rig = _Rig("Root", float(drop))
    rig.add("Head", "Root", (0, 2, 12), end=(0, 0, 7))
    rig.add("Fang_L", "Head", (3, -3, 6), end=(-0.5, -4, 2))
    rig.add("Fang_R", "Head", (-3, -3, 6), end=(0.5, -4, 2))
    rig.add("Abdomen", "Root", (0, 3, -12), end=(0, 3, -30))
    up = np.array([0.0, 1.0, 0.0])
    for s, x in (("L", 1.0), ("R", -1.0)):
        for i, angle in enumerate(_SPIDER_ANGLES, start=1):
            d = _fan(1.0, angle, x)
            p = f"Leg_{s}{i}_"
            bones = [
                10 * d,
                6 * d,
                femur * (np.cos(np.radians(45)) * d + np.sin(np.radians(45)) * up),
                tibia * (np.cos(np.radians(65)) * d - np.sin(np.radians(65)) * up),
                tarsus * (np.cos(np.radians(80)) * d - np.sin(np.radians(80)) * up),
            ]
            rig.chain(
                [p + n for n in ("Coxa", "Femur", "Tibia", "Tarsus", "Foot")],
                "Root",
                bones,
                end=3 * d,
            )
    return rig.skeleton()


def _spider(frames: int, fps: float) -> Motion:
    skel = _spider_rig()
    t = np.arange(frames) / fps
    pose = _Pose(skel, t)
    T, speed, duty = _SPIDER_T, 30.0, 0.6
    w = TAU / T
    sin = np.sin
    pose.root_pos[:, 1] = skel.offsets[0, 1] - 2.0 + 0.6 * np.cos(2 * w * t)
    pose.root_pos[:, 2] = speed * t
    pose.set_rv("Root", _rv(0.015 * sin(2 * w * t), 0.03 * sin(w * t), 0.02 * sin(w * t + 1.0)))
    pose.set_rv("Head", _rv(0.04 * sin(2 * w * t - 0.5), 0.06 * sin(w * t - 0.8)))
    pose.set_rv(["Fang_L", "Fang_R"], _rv(0.08 * sin(w * t)))
    pose.set_rv("Abdomen", _rv(0.05 * sin(2 * w * t - 1.0), -0.05 * sin(w * t - 0.5)))
    for s in ("L", "R"):
        for i in range(1, 5):
            group_a = (i % 2 == 1) == (s == "L")  # L1, R2, L3, R4 step together
            p = f"Leg_{s}{i}_"
            leg = _Leg(
                p + "Femur",
                p + "Tibia",
                p + "Tarsus",
                (p + "Foot",),
                0.0 if group_a else 0.5,
                (0.0, 1.0, 0.0),
                aim=p + "Coxa",
                lift=7.0,
            )
            _solve_leg(pose, leg, T, speed, duty)
    return pose.motion(fps, "spider_neutral_walk")


# ---------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CreatureSpec:
    """A registered creature: its builder, Table 1 frame count, cycle period and foot joints."""

    name: str
    build: Callable[[int, float], Motion]
    frames: int
    period_s: float  # the motion repeats exactly after this many seconds (root-relative)
    contacts: tuple[str, ...]  # joints that touch the ground during stance
    description: str


def _contacts(prefixes: Sequence[str], suffixes: Sequence[str]) -> tuple[str, ...]:
    return tuple(p + s for p in prefixes for s in suffixes)


CREATURES: dict[str, CreatureSpec] = {
    spec.name: spec
    for spec in (
        CreatureSpec(
            "dragon",
            _dragon,
            1200,
            2 * _DRAGON_T,
            _contacts(
                [f"Leg_{k}_" for k in ("FL", "FR", "BL", "BR")], [f"Toe{i}_1" for i in range(1, 5)]
            ),
            "winged quadruped: long neck and tail, diagonal-pair walk, slow wing flaps",
        ),
        CreatureSpec(
            "trex",
            _trex,
            1200,
            _TREX_T,
            _contacts(["Leg_L_", "Leg_R_"], ["Toe1", "Toe2", "Toe3"]),
            "biped: bipedal walk, tail counter-sway, head bob, small arm motion",
        ),
        CreatureSpec(
            "three-headed",
            _three_headed,
            900,
            _THREE_T,
            ("Leg_L_Toe", "Leg_R_Toe"),
            "biped with three necks swaying out of phase, two arms and a tail",
        ),
        CreatureSpec(
            "snake",
            _snake,
            1000,
            _SNAKE_WAVE / _SNAKE_SPEED,
            (),
            "limbless: serpenoid slither, the body follows the head's path",
        ),
        CreatureSpec(
            "human",
            _human,
            900,
            _HUMAN_T,
            ("ball_l", "ball_r"),
            "human with a skeleton and names unlike the Bandai source: normal walk",
        ),
        CreatureSpec(
            "spider",
            _spider,
            900,
            _SPIDER_T,
            tuple(f"Leg_{s}{i}_Foot" for s in "LR" for i in range(1, 5)),
            "eight legs and a head attached directly to the root: alternating tetrapod gait",
        ),
    )
}


def creature_names() -> list[str]:
    """Names accepted by :func:`make_creature`, in Table 1 order."""
    return list(CREATURES)


def creature_spec(name: str) -> CreatureSpec:
    """The registry entry for ``name``; an unknown name raises :class:`CreatureError`."""
    try:
        return CREATURES[name]
    except KeyError:
        raise CreatureError(unknown_name("creature", name, CREATURES)) from None


def make_creature(name: str, frames: int | None = None, fps: float = 30.0) -> Motion:
    """The neutral motion of creature ``name``: ``frames`` frames (default: Table 1) at ``fps``.

    Long clips are built from one exact repeat of the cycle (the motion is periodic up to a
    constant root displacement per cycle): the same frames as evaluating every time directly.
    """
    spec = creature_spec(name)
    n = spec.frames if frames is None else frames
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise CreatureError(f"frames must be a positive integer, got {frames!r}")
    if (
        isinstance(fps, bool)
        or not isinstance(fps, (int, float, np.integer, np.floating))
        or not np.isfinite(fps)
        or fps <= 0
    ):
        raise CreatureError(f"fps must be a positive number, got {fps!r}")
    n, fps = int(n), float(fps)
    block = _repeat_frames(spec.period_s, fps, n // 2)
    if block is None:
        return spec.build(n, fps)
    return _tile(spec.build(block + 1, fps), block, n)


def _repeat_frames(period_s: float, fps: float, limit: int) -> int | None:
    """Smallest whole number of frames spanning a whole number of periods, if at most ``limit``."""
    per = period_s * fps
    k = 1
    while k * per <= limit + 0.5 and k <= 10_000:
        frames = round(k * per)
        if frames >= 1 and abs(k * per - frames) < 1e-7 * max(1.0, k * per):
            return frames
        k += 1
    return None


def _tile(one: Motion, block: int, frames: int) -> Motion:
    """Repeat the first ``block`` frames of ``one`` (which has ``block + 1``) to ``frames``."""
    cycle, within = np.divmod(np.arange(frames), block)
    rot = one.rot_local[:block][within]
    # A joint whose continuous quaternion returns negated after a block alternates sign per block.
    flipped = np.nonzero(np.sum(one.rot_local[block] * one.rot_local[0], axis=-1) < 0)[0]
    if len(flipped):
        rot[:, flipped] *= np.where(cycle % 2 == 1, -1.0, 1.0)[:, None, None]
    step = one.root_pos[block] - one.root_pos[0]
    root = one.root_pos[:block][within] + cycle[:, None] * step
    return replace(one, root_pos=root, rot_local=rot)
