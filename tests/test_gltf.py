"""glTF reading and writing (stylegraft.io.gltf) against an independent reference.

The reference (``_Reference``) reads files with pygltflib, decodes accessors with its own code,
interpolates samplers itself and composes 4x4 node matrices (translation, rotation, *scale*) from
the scene roots: it shares no code with the module under test. Written files are also checked by
the Khronos glTF Validator (``tests/node``, skipped when node or the package is missing).
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from conftest import shared_gltf_files, shared_path

from stylegraft import kinematics, quat
from stylegraft.errors import FormatError
from stylegraft.io import load_motion, save_motion
from stylegraft.io.gltf import (
    animation_infos,
    list_animations,
    read_gltf,
    read_rest_pose,
    write_gltf,
)
from stylegraft.motion import Motion
from stylegraft.skeleton import Skeleton

DATA = Path(__file__).parent / "data" / "gltf"
NODE_DIR = Path(__file__).parent / "node"
CREATURES = shared_gltf_files()
CREATURE_IDS = [p.name for p in CREATURES]
_DTYPES = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
_NORM = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


# ---------------------------------------------------------------------------------------------
# Independent reference: pygltflib + own accessor decoding + 4x4 matrices
# ---------------------------------------------------------------------------------------------
def _rot_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q_xyzw, dtype=float) / np.linalg.norm(q_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _trs_matrix(t, r, s) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rot_matrix(r) @ np.diag(s)
    m[:3, 3] = t
    return m


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9999995:
        out = a + u * (b - a)
    else:
        th = np.arccos(d)
        out = (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)
    return out / np.linalg.norm(out)


class _Reference:
    """World node matrices of a glTF at given times, computed from scratch."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.g = pygltflib.GLTF2().load(str(path))
        self.buffers = []
        for i, b in enumerate(self.g.buffers):
            if b.uri is None:
                self.buffers.append(self.g.binary_blob())
            elif b.uri.startswith("data:"):
                self.buffers.append(self.g.decode_data_uri(b.uri))
            else:
                self.buffers.append((path.parent / b.uri).read_bytes())
        self.parent = {c: i for i, n in enumerate(self.g.nodes) for c in (n.children or [])}
        self.names = [n.name for n in self.g.nodes]
        self._cache: dict[int, np.ndarray] = {}

    def accessor(self, index: int) -> np.ndarray:
        if index not in self._cache:
            self._cache[index] = self._decode(index)
        return self._cache[index]

    def _decode(self, index: int) -> np.ndarray:
        a = self.g.accessors[index]
        v = self.g.bufferViews[a.bufferView]
        dt = np.dtype(_DTYPES[a.componentType])
        w = _WIDTH[a.type]
        stride = v.byteStride or dt.itemsize * w
        raw = self.buffers[v.buffer]
        start = (v.byteOffset or 0) + (a.byteOffset or 0)
        if stride == dt.itemsize * w:  # tightly packed: one read
            out = np.frombuffer(raw, dtype=dt, count=a.count * w, offset=start).astype(float)
        else:
            rows = [
                np.frombuffer(raw, dtype=dt, count=w, offset=start + r * stride)
                for r in range(a.count)
            ]
            out = np.array(rows, dtype=float)
        out = out.reshape(a.count, w)
        if a.normalized:
            out = np.maximum(out / _NORM[a.componentType], -1)
        return out

    def sample(self, anim_index: int, t: float) -> dict[int, dict[str, np.ndarray]]:
        """Per node, the animated TRS values at time t."""
        anim = self.g.animations[anim_index]
        out: dict[int, dict[str, np.ndarray]] = {}
        for ch in anim.channels:
            s = anim.samplers[ch.sampler]
            times = self.accessor(s.input)[:, 0]
            vals = self.accessor(s.output)
            out.setdefault(ch.target.node, {})[ch.target.path] = _evaluate(
                s.interpolation or "LINEAR", times, vals, t, ch.target.path == "rotation"
            )
        return out

    def world(self, anim_index: int | None, t: float) -> dict[str, np.ndarray]:
        """Node name -> world 4x4 matrix."""
        pose = self.sample(anim_index, t) if anim_index is not None else {}
        local = []
        for i, n in enumerate(self.g.nodes):
            if n.matrix is not None and i not in pose:
                local.append(np.array(n.matrix, dtype=float).reshape(4, 4).T)
                continue
            p = pose.get(i, {})
            tr = p.get("translation", n.translation or [0, 0, 0])
            ro = p.get("rotation", n.rotation or [0, 0, 0, 1])
            sc = p.get("scale", n.scale or [1, 1, 1])
            local.append(_trs_matrix(tr, ro, sc))
        world: dict[int, np.ndarray] = {}

        def get(i: int) -> np.ndarray:
            if i not in world:
                world[i] = (get(self.parent[i]) if i in self.parent else np.eye(4)) @ local[i]
            return world[i]

        return {self.names[i]: get(i) for i in range(len(self.g.nodes))}

    def animation_index(self, name: str) -> int:
        return [a.name for a in self.g.animations].index(name)


@functools.cache
def _original(path: Path) -> _Reference:
    """The reference of a read-only input file, loaded once per session (pygltflib is slow)."""
    return _Reference(path)


def _evaluate(
    interp: str, times: np.ndarray, vals: np.ndarray, t: float, is_rot: bool
) -> np.ndarray:
    if interp == "CUBICSPLINE":
        vals = vals.reshape(len(times), 3, -1)
    key = vals[:, 1] if interp == "CUBICSPLINE" else vals
    if t <= times[0] or len(times) == 1:
        return key[0]
    if t >= times[-1]:
        return key[-1]
    k = int(np.searchsorted(times, t, side="right") - 1)
    td = times[k + 1] - times[k]
    u = (t - times[k]) / td
    if interp == "STEP":
        return key[k]
    if interp == "CUBICSPLINE":
        p = (
            (2 * u**3 - 3 * u**2 + 1) * key[k]
            + (u**3 - 2 * u**2 + u) * td * vals[k, 2]
            + (-2 * u**3 + 3 * u**2) * key[k + 1]
            + (u**3 - u**2) * td * vals[k + 1, 0]
        )
        return p / np.linalg.norm(p) if is_rot else p
    if is_rot:
        return _slerp(key[k], key[k + 1], u)
    return (1 - u) * key[k] + u * key[k + 1]


def _max_fk_error(
    motion: Motion, ref: _Reference, anim_index: int | None, frames
) -> tuple[float, float]:
    """(max joint/end-site distance to the reference, character size) over ``frames``."""
    rot_w, pos_w = kinematics.forward(motion)
    ends = kinematics.end_site_positions(motion.skeleton, rot_w, pos_w)
    names = motion.skeleton.names
    worst, size = 0.0, 0.0
    for f in frames:
        world = ref.world(anim_index, float(motion.times[f] + _start(ref, anim_index)))
        expect = np.array([world[n][:3, 3] for n in names])
        size = max(size, float(np.ptp(expect, axis=0).max()))
        worst = max(worst, float(np.abs(pos_w[f] - expect).max()))
        for e, p in enumerate(motion.skeleton.end_site_parents):
            node = ref.names.index(names[p])
            kids = [
                ref.names[c] for c in ref.g.nodes[node].children or [] if ref.names[c] not in names
            ]
            worst = max(worst, min(float(np.abs(world[k][:3, 3] - ends[f, e]).max()) for k in kids))
    return worst, size


def _start(ref: _Reference, anim_index: int | None) -> float:
    if anim_index is None:
        return 0.0
    anim = ref.g.animations[anim_index]
    return min(float(ref.accessor(s.input)[0, 0]) for s in anim.samplers)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _creature_animations() -> list[tuple[Path, int]]:
    return [
        (p, i) for p in CREATURES for i in range(len(pygltflib.GLTF2().load(str(p)).animations))
    ]


# ---------------------------------------------------------------------------------------------
# Reading the real creatures
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "path,index", _creature_animations(), ids=[f"{p.name}-{i}" for p, i in _creature_animations()]
)
def test_creature_fk_matches_independent_reference(path: Path, index: int) -> None:
    """Every animation of every creature: our FK equals node-matrix composition within 1e-4 size."""
    motion = read_gltf(path, index)
    ref = _original(path)
    worst, size = _max_fk_error(motion, ref, index, range(motion.num_frames))
    assert worst <= 1e-4 * size, f"{path.name} #{index}: {worst:.3g} vs size {size:.3g}"


@pytest.mark.parametrize("path", CREATURES, ids=CREATURE_IDS)
def test_creature_rest_pose_matches_reference(path: Path, tmp_path: Path) -> None:
    """With animations stripped, allow_static gives the nodes' rest pose (rest rotations kept)."""
    g = pygltflib.GLTF2().load(str(path))
    g.animations = []
    static = tmp_path / f"static_{path.stem}.glb"
    g.save_binary(str(static))
    motion = read_gltf(static, allow_static=True)
    assert motion.num_frames == 1
    assert motion.skeleton.names == read_gltf(path).skeleton.names
    worst, size = _max_fk_error(motion, _Reference(static), None, [0])
    assert worst <= 1e-4 * size
    same = read_rest_pose(path)  # the same pose straight from the animated file
    assert np.abs(kinematics.positions(same) - kinematics.positions(motion)).max() <= 1e-9 * size


def test_fox_skeleton_and_clips() -> None:
    """Fox: 24 skin joints, identity 'root' node dropped, Survey/Walk/Run at 24 fps."""
    fox = shared_path("creatures", "fox", "Fox.glb")
    assert list_animations(fox) == ["Survey", "Walk", "Run"]
    walk = read_gltf(fox, "walk")
    assert walk.name == "Walk" and walk.fps == 24.0 and walk.num_frames == 18
    skel = walk.skeleton
    assert skel.num_joints == 24 and skel.names[0] == "_rootJoint"
    assert np.all(skel.parents[1:] < np.arange(1, 24))
    infos = animation_infos(fox)
    assert [round(i.duration_s, 4) for i in infos] == [3.4167, 0.7083, 1.1583]


def test_trex_keeps_armature_and_end_sites() -> None:
    """T-rex: the scaled, rotated 'Armature' becomes joint 0; '*_end' leaves become end sites."""
    trex = shared_path("creatures", "dinosaurs", "t-rex.glb")
    m = read_gltf(trex, "Walk")
    assert m.name == "Armature|TRex_Walk" and m.fps == 24.0
    assert m.skeleton.names[:2] == ("Armature", "root") and m.skeleton.num_joints == 30
    assert len(m.skeleton.end_site_parents) == 8
    # The Armature's scale of 300 is baked into its descendants' offsets.
    assert np.allclose(
        m.skeleton.offsets[1], 300 * np.array([0.0, -0.000112996101961471, 0.0]), atol=1e-9
    )


def test_animation_selection() -> None:
    """Select by exact name, case-insensitive suffix, index or digit string."""
    trex = shared_path("creatures", "dinosaurs", "t-rex.glb")
    assert read_gltf(trex, "Armature|TRex_Run").name == "Armature|TRex_Run"
    assert read_gltf(trex, "run").name == "Armature|TRex_Run"
    assert read_gltf(trex, 3).name == "Armature|TRex_Jump"
    assert read_gltf(trex, "-1").name == "Armature|TRex_Walk"
    assert read_gltf(trex).name == "Armature|TRex_Attack"


def test_unknown_animation_lists_available() -> None:
    """An unknown name raises FormatError naming the file and listing the animations."""
    fox = shared_path("creatures", "fox", "Fox.glb")
    with pytest.raises(FormatError, match=r"Fox\.glb.*'Wlk'.*Walk.*Survey"):
        read_gltf(fox, "Wlk")
    with pytest.raises(FormatError, match="out of range"):
        read_gltf(fox, 7)


def test_fps_override_resamples_same_clip() -> None:
    """fps=60 samples the same time span; frames at key times match the 24 fps reading."""
    fox = shared_path("creatures", "fox", "Fox.glb")
    m24, m60 = read_gltf(fox, "Run"), read_gltf(fox, "Run", fps=60)
    assert m60.fps == 60 and abs(m60.duration - m24.duration) < 1 / 24
    p24, p60 = kinematics.positions(m24), kinematics.positions(m60)
    assert np.abs(p24[::2][: len(p60[::5])] - p60[::5][: len(p24[::2])]).max() < 1e-4 * 100


@pytest.mark.parametrize("path", CREATURES, ids=CREATURE_IDS)
def test_read_is_fast_and_leaves_input_alone(path: Path) -> None:
    """Reading a creature does not modify the file."""
    before = _sha(path)
    read_gltf(path)
    assert _sha(path) == before


# ---------------------------------------------------------------------------------------------
# Fixtures: ancestors, scale, samplers, buffers
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["chain.gltf", "chain_external.gltf", "chain.glb"])
def test_chain_fk_matches_reference(name: str) -> None:
    """Matrix ancestors, uniform and non-uniform scale, STEP/CUBICSPLINE/LINEAR at 50 fps."""
    path = DATA / name
    motion = read_gltf(path, "Wave", fps=50)
    assert motion.skeleton.names == ("Scene", "Armature", "hip", "spine", "head", "tail")
    worst, size = _max_fk_error(motion, _Reference(path), 0, range(motion.num_frames))
    assert worst <= 1e-6 * size


def test_cubicspline_hermite_value() -> None:
    """Half-way between keys the spine rotation is the normalised Hermite blend of the spec."""
    motion = read_gltf(DATA / "chain.gltf", "Wave", fps=4)  # frame 1 is t = 0.25
    h = np.radians([0, 40]) / 2
    v0, v1 = (
        np.array([0, 0, np.sin(h[0]), np.cos(h[0])]),
        np.array([0, 0, np.sin(h[1]), np.cos(h[1])]),
    )
    b0, a1 = -np.array([0.1, 0.0, 0.3, 0.0]), np.array([0.4, 0.2, -0.3, 0.1])
    p = 0.5 * v0 + 0.125 * 0.5 * b0 + 0.5 * v1 - 0.125 * 0.5 * a1
    expect = quat.from_xyzw(p / np.linalg.norm(p))
    got = motion.rot_local[1, 3]
    assert min(np.abs(got - expect).max(), np.abs(got + expect).max()) < 1e-6


def test_step_translation_holds() -> None:
    """A STEP translation keeps the previous key until the next key time (in skeleton units)."""
    motion = read_gltf(DATA / "chain.gltf", "Wave", fps=8)
    hip = motion.skeleton.index("hip")
    assert motion.pos_local is not None and motion.skeleton.has_position_channels[hip]
    # Armature scale 2 is baked into hip's translation.
    assert np.allclose(motion.pos_local[1, hip], 2 * np.array([0.0, 1.0, 0.0]))
    assert np.allclose(motion.pos_local[2, hip], 2 * np.array([0.1, 1.05, 0.0]))


def test_trivial_scale_channel_is_silent_real_one_warns() -> None:
    """A scale channel of ones is read silently; a real scale animation warns and is ignored."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_gltf(DATA / "chain.gltf", "Wave")
    with pytest.warns(UserWarning, match="scale animation is ignored"):
        grow = read_gltf(DATA / "chain.gltf", "Grow", fps=4)
    tail = grow.skeleton.index("tail")  # 16-bit normalised quaternions are dequantised
    expect = quat.from_xyzw(np.array([np.sin(np.radians(60)), 0, 0, np.cos(np.radians(60))]))
    assert np.abs(grow.rot_local[-1, tail] - expect).max() < 1e-4


def test_no_animation_needs_allow_static() -> None:
    """A file without animations raises, unless allow_static gives the rest pose as one frame."""
    with pytest.raises(FormatError, match="has no animation.*allow_static"):
        read_gltf(DATA / "chain_static.gltf")
    motion = read_gltf(DATA / "chain_static.gltf", allow_static=True)
    assert motion.num_frames == 1
    worst, size = _max_fk_error(motion, _Reference(DATA / "chain_static.gltf"), None, [0])
    assert worst <= 1e-6 * size


# ---------------------------------------------------------------------------------------------
# Broken files
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name,pattern",
    [
        ("broken_garbage.glb", "not a binary glTF"),
        ("broken_truncated.glb", "truncated"),
        ("broken_syntax.gltf", r"broken_syntax\.gltf:\d+: invalid JSON"),
        ("broken_no_skin.gltf", "has no skin"),
        ("broken_accessor_range.gltf", "accessor 1 .* out of range"),
        ("broken_sampler_accessor.gltf", "refers to accessor 999, but the file has 9 accessors"),
    ],
)
def test_broken_file_raises_format_error(name: str, pattern: str) -> None:
    """Each kind of broken file raises one FormatError naming the file."""
    with pytest.raises(FormatError, match=pattern) as info:
        read_gltf(DATA / name)
    assert name in str(info.value)


def test_missing_external_buffer(tmp_path: Path) -> None:
    """A .gltf whose .bin is missing says which file to put where."""
    shutil.copy(DATA / "chain_external.gltf", tmp_path)
    with pytest.raises(FormatError, match="chain_external.bin.*missing"):
        read_gltf(tmp_path / "chain_external.gltf")


@pytest.mark.parametrize(
    "edit,pattern",
    [
        (lambda g: g["asset"].update(version="1.0"), "not supported; convert it to glTF 2.0"),
        (lambda g: g.pop("asset"), "not a glTF 2.0 file"),
        (lambda g: g["nodes"][2].update(children=[3, 5, 2]), "two parents"),
        (lambda g: g["skins"][0].update(joints=[2, 77]), "refers to node 77"),
        (lambda g: g["animations"][0]["samplers"][0].update(interpolation="BEZIER"), "BEZIER"),
        (lambda g: g["animations"][0]["channels"][0].update(sampler=12), "sampler 12"),
        (lambda g: g["bufferViews"][0].update(byteLength=10**6), "outside buffer 0"),
        (lambda g: g["nodes"].__setitem__(3, "spine"), "not a JSON object"),
        (lambda g: g["nodes"][3].update(rotation="up"), "malformed"),
    ],
)
def test_schema_violations_raise_format_error(tmp_path: Path, edit, pattern: str) -> None:
    """Schema violations raise FormatError, never a raw exception."""
    g = json.loads((DATA / "chain.gltf").read_text())
    edit(g)
    bad = tmp_path / "bad.gltf"
    bad.write_text(json.dumps(g))
    with pytest.raises(FormatError, match=pattern):
        read_gltf(bad)


def test_non_gltf_text_and_empty_file(tmp_path: Path) -> None:
    """Random text, an empty .glb and binary junk in a .gltf all raise FormatError."""
    cases = {"a.gltf": b"hello", "b.glb": b"", "c.gltf": bytes(range(256)), "d.gltf": b"[1, 2]"}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(FormatError):
            read_gltf(tmp_path / name)
    with pytest.raises(FormatError, match="no such file"):
        read_gltf(tmp_path / "nope.glb")


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------
def _stylized(motion: Motion) -> Motion:
    """The motion with a visible edit: every joint bent by a time-varying 10 degrees."""
    f, j = motion.num_frames, motion.skeleton.num_joints
    angle = np.radians(10) * np.sin(np.linspace(0, 2 * np.pi, f))[:, None].repeat(j, 1)
    bend = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), angle)
    root = motion.root_pos + np.linspace(0, 1, f)[:, None] * np.array([0.0, 0.0, 0.1])
    return motion.with_rotations(quat.mul(motion.rot_local, bend), root)


@pytest.mark.parametrize("path", CREATURES, ids=CREATURE_IDS)
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_write_with_template_round_trips(path: Path, suffix: str, tmp_path: Path) -> None:
    """A stylised clip written into a copy reads back equal; the original stays byte-identical."""
    before = _sha(path)
    motion = _stylized(read_gltf(path, "Walk"))
    out = tmp_path / f"styled{suffix}"
    write_gltf(motion, out, template=path, animation_name="Walk styled")
    assert _sha(path) == before
    back = read_gltf(out, "Walk styled")
    assert back.skeleton.names == motion.skeleton.names
    assert np.array_equal(back.skeleton.parents, motion.skeleton.parents)
    assert back.num_frames == motion.num_frames and back.fps == motion.fps
    p0, p1 = kinematics.positions(motion), kinematics.positions(back)
    size = np.ptp(p0[0], axis=0).max()
    assert np.abs(p0 - p1).max() <= 1e-4 * size
    ref = _Reference(out)
    worst, _ = _max_fk_error(back, ref, ref.animation_index("Walk styled"), range(back.num_frames))
    assert worst <= 1e-4 * size


@pytest.mark.parametrize("path", CREATURES, ids=CREATURE_IDS)
def test_template_content_untouched(path: Path, tmp_path: Path) -> None:
    """Meshes, skins, materials, textures, nodes and old animations are unchanged in the copy."""
    out = tmp_path / "copy.glb"
    write_gltf(_stylized(read_gltf(path, 1)), out, template=path)
    old, new = _original(path), _Reference(out)
    old_json, new_json = json.loads(old.g.to_json()), json.loads(new.g.to_json())
    for kind in (
        "meshes",
        "skins",
        "materials",
        "textures",
        "samplers",
        "nodes",
        "scenes",
        "asset",
    ):
        assert old_json.get(kind) == new_json.get(kind), kind
    assert len(new.g.animations) == len(old.g.animations) + 1
    for i, anim in enumerate(old.g.animations):
        assert new.g.animations[i].name == anim.name
        for s_old, s_new in zip(anim.samplers, new.g.animations[i].samplers):
            assert np.array_equal(old.accessor(s_old.output), new.accessor(s_new.output))
    for a_old, a_new in zip(old.g.accessors, new.g.accessors):  # mesh and skin data too
        if a_old.bufferView is not None:
            assert np.array_equal(
                old.accessor(old.g.accessors.index(a_old)),
                new.accessor(new.g.accessors.index(a_new)),
            )
    for im_old, im_new in zip(old.g.images, new.g.images):
        assert _image_bytes(old, im_old) == _image_bytes(new, im_new)


def _image_bytes(ref: _Reference, image) -> bytes:
    v = ref.g.bufferViews[image.bufferView]
    return ref.buffers[v.buffer][v.byteOffset or 0 : (v.byteOffset or 0) + v.byteLength]


def test_written_animation_equals_independent_reader(tmp_path: Path) -> None:
    """pygltflib + our test decoder see exactly the rotations and translations we wrote."""
    fox = shared_path("creatures", "fox", "Fox.glb")
    motion = _stylized(read_gltf(fox, "Survey"))
    out = tmp_path / "fox.glb"
    write_gltf(motion, out, template=fox)
    ref = _Reference(out)
    anim = ref.g.animations[-1]
    assert anim.name == "Survey_2"  # name taken from the motion, made unique
    node_to_joint = {ref.names.index(n): j for j, n in enumerate(motion.skeleton.names)}
    translations = motion.translations_local()
    seen = set()
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        assert np.allclose(ref.accessor(s.input)[:, 0], motion.times, atol=1e-6)
        values = ref.accessor(s.output)
        j = node_to_joint[ch.target.node]
        if ch.target.path == "rotation":
            expect = quat.to_xyzw(motion.rot_local[:, j])
            sign = np.sign(np.sum(values * expect, axis=1))[:, None]
            assert np.abs(values * sign - expect).max() < 1e-6
        else:
            assert np.abs(values - translations[:, j]).max() < 1e-4
        seen.add((j, ch.target.path))
    assert {(j, "rotation") for j in range(motion.skeleton.num_joints)} <= seen
    assert (0, "translation") in seen and (2, "translation") in seen  # root moved; hip animated


@pytest.mark.parametrize("template", ["chain.gltf", "chain_external.gltf", "chain.glb"])
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_write_from_each_buffer_layout(template: str, suffix: str, tmp_path: Path) -> None:
    """Embedded, external and GLB templates all give a self-contained .glb or .gltf."""
    motion = _stylized(read_gltf(DATA / template, "Wave", fps=30))
    out = tmp_path / "sub" / f"out{suffix}"
    write_gltf(motion, out, template=DATA / template)
    assert [p.name for p in out.parent.iterdir()] == [out.name]  # nothing else, no .part left
    back = read_gltf(out, -1)
    assert np.abs(kinematics.positions(back) - kinematics.positions(motion)).max() < 1e-5
    assert list_animations(out) == ["Wave", "Grow", "Wave_2"]


def _synthetic_motion(frames: int = 40) -> Motion:
    """A BVH-like quadruped: end sites, position channels on every joint (as in Bandai)."""
    names = ["Hips", "Spine", "Head", "LegL", "FootL", "LegR", "FootR", "Tail"]
    parents = [-1, 0, 1, 0, 3, 0, 5, 0]
    offsets = [
        [0, 90, 0],
        [0, 20, 10],
        [0, 15, 20],
        [10, -5, 0],
        [0, -40, 0],
        [-10, -5, 0],
        [0, -40, 0],
        [0, 0, -30],
    ]
    six = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    skel = Skeleton(
        names,
        parents,
        offsets,
        [six] * 8,
        [2, 4, 6, 7],
        [[0, 5, 10], [0, -5, 8], [0, -5, 8], [0, 0, -10]],
    )
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, frames)[:, None, None]
    rotvec = np.sin(2 * np.pi * t + rng.uniform(0, 6, (1, 8, 3))) * 0.4
    pos = np.broadcast_to(skel.offsets, (frames, 8, 3)).copy()
    pos[:, 4] += np.sin(2 * np.pi * t[:, 0]) * np.array([0, 3, 0])
    root = np.concatenate([t[:, 0] * 100, np.full((frames, 1), 90), np.zeros((frames, 1))], axis=1)
    return Motion(skel, 30, root, quat.from_rotvec(rotvec), pos, "synthetic walk")


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_write_without_template_round_trips(suffix: str, tmp_path: Path) -> None:
    """A BVH-like motion written without template reads back: names, tree, end sites, positions."""
    motion = _synthetic_motion()
    out = tmp_path / f"synthetic{suffix}"
    save_motion(motion, out)
    back = load_motion(out)
    assert back.name == "synthetic walk" and back.fps == 30
    assert back.skeleton.names == motion.skeleton.names
    assert np.array_equal(back.skeleton.parents, motion.skeleton.parents)
    assert np.allclose(back.skeleton.offsets, motion.skeleton.offsets)
    assert np.array_equal(back.skeleton.end_site_parents, motion.skeleton.end_site_parents)
    assert np.allclose(back.skeleton.end_site_offsets, motion.skeleton.end_site_offsets)
    assert back.skeleton.has_position_channels[4]  # the animated translation survives
    rw, pw = kinematics.forward(motion)
    rb, pb = kinematics.forward(back)
    size = motion.skeleton.height()
    assert np.abs(pw - pb).max() <= 1e-4 * size
    ends_w = kinematics.end_site_positions(motion.skeleton, rw, pw)
    ends_b = kinematics.end_site_positions(back.skeleton, rb, pb)
    assert np.abs(ends_w - ends_b).max() <= 1e-4 * size
    ref = _Reference(out)
    assert [ref.names[c] for c in ref.g.nodes[2].children] == ["Head_end"]
    worst, _ = _max_fk_error(back, ref, 0, range(0, motion.num_frames, 7))
    assert worst <= 1e-4 * size


def test_write_errors(tmp_path: Path) -> None:
    """Wrong suffix, a foreign template, or the template as output raise FormatError."""
    motion = _synthetic_motion(5)
    with pytest.raises(FormatError, match=r"\.gltf or \.glb"):
        write_gltf(motion, tmp_path / "x.fbx")
    with pytest.raises(FormatError, match="motion joint 'Hips' is not"):
        write_gltf(motion, tmp_path / "x.glb", template=DATA / "chain.glb")
    copy_of = tmp_path / "chain.glb"
    shutil.copy(DATA / "chain.glb", copy_of)
    with pytest.raises(FormatError, match="refusing to overwrite"):
        write_gltf(read_gltf(copy_of), copy_of, template=copy_of)
    with pytest.raises(FormatError, match="has no skin"):
        write_gltf(motion, tmp_path / "y.glb", template=DATA / "broken_no_skin.gltf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chain.glb"]  # nothing partial written


def test_uses_atomic_write(tmp_path: Path, monkeypatch) -> None:
    """A failure while writing leaves an existing output file as it was."""
    out = tmp_path / "keep.glb"
    out.write_bytes(b"old")
    import stylegraft.io.gltf as gltf_module

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(gltf_module, "_pack", boom)
    with pytest.raises(RuntimeError):
        write_gltf(_synthetic_motion(5), out)
    assert out.read_bytes() == b"old"


# ---------------------------------------------------------------------------------------------
# Khronos glTF Validator (node + npm package in tests/node)
# ---------------------------------------------------------------------------------------------
def _validate(path: Path) -> dict:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Khronos glTF Validator runs on node")
    if not (NODE_DIR / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("gltf-validator is missing: run `npm ci --prefix tests/node`")
    run = subprocess.run(
        [node, str(NODE_DIR / "validate.js"), str(path)],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.mark.parametrize("path", CREATURES, ids=CREATURE_IDS)
def test_validator_accepts_written_copy(path: Path, tmp_path: Path) -> None:
    """The Khronos validator finds 0 errors and no new warnings in a copy with our animation."""
    out = tmp_path / "styled.glb"
    write_gltf(_stylized(read_gltf(path, "Walk")), out, template=path, animation_name="styled")
    report, original = _validate(out), _validate(path)
    assert report["numErrors"] == 0, report["messages"]
    assert report["numWarnings"] <= original["numWarnings"], report["messages"]
    assert report["info"]["animationCount"] == original["info"]["animationCount"] + 1


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_validator_accepts_new_asset(suffix: str, tmp_path: Path) -> None:
    """A minimal asset written without template is valid glTF without errors or warnings."""
    out = tmp_path / f"synthetic{suffix}"
    write_gltf(_synthetic_motion(), out)
    report = _validate(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]


def test_validator_accepts_gltf_from_external_template(tmp_path: Path) -> None:
    """A .gltf written from an external-buffer template is valid."""
    out = tmp_path / "chain.gltf"
    write_gltf(
        _stylized(read_gltf(DATA / "chain_external.gltf", fps=30)),
        out,
        template=DATA / "chain_external.gltf",
    )
    assert _validate(out)["numErrors"] == 0


# ---------------------------------------------------------------------------------------------
# Less common layouts
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fps", [29.97, 120.0])
def test_fractional_and_high_fps_round_trip(fps: float, tmp_path: Path) -> None:
    """The motion's fps comes back exactly (keys plus the stored extras hint)."""
    from dataclasses import replace

    out = tmp_path / "m.glb"
    write_gltf(replace(_synthetic_motion(12), fps=fps), out)
    assert read_gltf(out).fps == fps


def test_images_are_embedded_or_kept(tmp_path: Path) -> None:
    """External textures: packed into .glb unchanged; .gltf keeps a still-valid relative uri."""
    src = tmp_path / "src"
    src.mkdir()
    g = json.loads((DATA / "chain.gltf").read_text())
    g["images"] = [{"uri": "skin%20tex.png"}]
    (src / "rig.gltf").write_text(json.dumps(g))
    png = b"\x89PNG\r\n\x1a\n" + bytes(range(200))
    (src / "skin tex.png").write_bytes(png)
    motion = read_gltf(src / "rig.gltf")
    write_gltf(motion, tmp_path / "packed.glb", template=src / "rig.gltf")
    ref = _Reference(tmp_path / "packed.glb")
    assert ref.g.images[0].mimeType == "image/png" and _image_bytes(ref, ref.g.images[0]) == png
    write_gltf(motion, src / "beside.gltf", template=src / "rig.gltf")
    assert json.loads((src / "beside.gltf").read_text())["images"] == [{"uri": "skin%20tex.png"}]
    write_gltf(motion, tmp_path / "elsewhere.gltf", template=src / "rig.gltf")
    uri = json.loads((tmp_path / "elsewhere.gltf").read_text())["images"][0]["uri"]
    assert uri.startswith("data:image/png;base64,")


def _two_tree_gltf(tmp_path: Path) -> Path:
    """A skin over two separate scene roots (no common ancestor) and a repeated node name."""
    g = json.loads((DATA / "chain.gltf").read_text())
    g["nodes"][5]["name"] = "spine"  # tail renamed: a duplicate name
    g["nodes"][2]["children"] = [3]
    g["scenes"][0]["nodes"] = [0, 5]
    path = tmp_path / "two_trees.gltf"
    path.write_text(json.dumps(g))
    return path


def test_skin_without_common_ancestor_gets_synthetic_root(tmp_path: Path) -> None:
    """Two root trees meet under '__root__'; repeated names become unique; FK still right."""
    path = _two_tree_gltf(tmp_path)
    with pytest.warns(UserWarning, match="scale animation is ignored"):
        motion = read_gltf(path, "Grow", fps=10)
    skel = motion.skeleton
    assert skel.names[0] == "__root__" and "spine.5" in skel.names
    ref = _Reference(path)
    _, pos = kinematics.forward(motion)
    for f in range(motion.num_frames):
        world = ref.world(1, float(motion.times[f]))
        assert np.abs(pos[f, skel.index("spine.5")] - world["spine"][:3, 3]).max() < 1e-6
    out = tmp_path / "again.glb"
    write_gltf(motion, out, template=path)
    back = read_gltf(out, "Grow_2")  # no scale channel written: no warning
    assert np.abs(kinematics.positions(back) - pos).max() < 1e-5


def test_ambiguous_suffix_is_an_error(tmp_path: Path) -> None:
    """A suffix that matches two animations raises and names both."""
    g = json.loads((DATA / "chain.gltf").read_text())
    g["animations"][0]["name"], g["animations"][1]["name"] = "A|Walk", "B|Walk"
    path = tmp_path / "two.gltf"
    path.write_text(json.dumps(g))
    with pytest.raises(FormatError, match="ambiguous.*'A|Walk'.*'B|Walk'"):
        read_gltf(path, "walk")
