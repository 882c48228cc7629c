"""The skinned-mesh reader (``stylegraft.io.gltf.read_skinned_mesh``) against glTF's own skinning.

The reference skins with the formula of the glTF spec, ``sum_k w_k M_j IBM_j v``, from node
matrices *with* scale and accessors decoded by ``tests/test_gltf.py``'s pygltflib reference; the
module under test skins with the scale-free skeleton ``read_gltf`` returns. They share no code.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from test_gltf import _original, _Reference, _start

from stylegraft import kinematics, quat
from stylegraft.errors import FormatError
from stylegraft.io.gltf import SkinnedMesh, read_gltf, read_rest_pose, read_skinned_mesh
from stylegraft.motion import Motion

BUNDLED = Path(__file__).resolve().parents[1] / "src" / "stylegraft" / "data" / "creatures"
RAPTOR = Path("/work/shared/data/creatures/dinosaurs/velociraptor.glb")
CREATURES = [
    BUNDLED / "Fox.glb",
    BUNDLED / "t-rex.glb",
    pytest.param(
        RAPTOR, marks=pytest.mark.skipif(not RAPTOR.is_file(), reason=f"{RAPTOR} is missing")
    ),
]
IDS = ["Fox", "t-rex", "velociraptor"]


def skin(mesh: SkinnedMesh, rot_world: np.ndarray, pos_world: np.ndarray) -> np.ndarray:
    """Linear-blend skinning ``[F, V, 3]`` with world joint transforms ``[F, J, 4]``, ``[F, J, 3]``."""
    j = mesh.joints
    rel = quat.mul(rot_world[:, j], quat.inv(mesh.bind_rot[j]))  # [F, V, 4, 4]
    moved = quat.rotate(rel, mesh.positions[:, None] - mesh.bind_pos[j]) + pos_world[:, j]
    return (mesh.weights[..., None] * moved).sum(axis=-2)


def _skinned_primitives(ref: _Reference) -> list[tuple[int, pygltflib.Primitive]]:
    """(skin, primitive) of every triangle primitive drawn with a skin, in node order."""
    out, seen = [], set()
    for node in ref.g.nodes:
        if node.skin is not None and node.mesh is not None and node.mesh not in seen:
            seen.add(node.mesh)
            out += [
                (node.skin, p) for p in ref.g.meshes[node.mesh].primitives if p.mode in (None, 4)
            ]
    return out


def _spec_skinning(ref: _Reference, anim: int | None, t: float) -> np.ndarray:
    """Vertices ``[V, 3]`` at time ``t``, skinned as the glTF spec says (node scale included)."""
    world = ref.world(anim, t)
    out = []
    for skin_index, prim in _skinned_primitives(ref):
        sk = ref.g.skins[skin_index]
        ibm = ref.accessor(sk.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        joint_mat = np.array([world[ref.names[n]] for n in sk.joints]) @ ibm
        pos = ref.accessor(prim.attributes.POSITION)
        slots = ref.accessor(prim.attributes.JOINTS_0).astype(int)
        w = ref.accessor(prim.attributes.WEIGHTS_0)
        w = w / w.sum(axis=1, keepdims=True)
        homo = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
        per_joint = np.einsum("vkab,vb->vka", joint_mat[slots], homo)[..., :3]
        out.append((w[..., None] * per_joint).sum(axis=1))
    return np.concatenate(out)


def _bind_motion(mesh: SkinnedMesh, motion: Motion) -> Motion:
    """One frame of the mesh's bind pose on the motion's skeleton (local rotations + offsets)."""
    skel = motion.skeleton
    rot_local = kinematics.local_from_world(skel, mesh.bind_rot[None])
    parents = skel.parents[1:]
    pos_local = np.zeros((1, len(skel), 3))
    pos_local[0, 1:] = quat.rotate(
        quat.inv(mesh.bind_rot[parents]), mesh.bind_pos[1:] - mesh.bind_pos[parents]
    )
    return Motion(skel, motion.fps, mesh.bind_pos[None, 0].copy(), rot_local, pos_local, "bind")


# -- the real creatures ---------------------------------------------------------------------------
@pytest.mark.parametrize("path", CREATURES, ids=IDS)
def test_counts_match_pygltflib(path: Path) -> None:
    """Vertex and triangle counts are pygltflib's; joints index the skeleton; weights sum to one."""
    ref = _original(path)
    mesh = read_skinned_mesh(path)
    prims = [p for _, p in _skinned_primitives(ref)]
    vertices = sum(ref.g.accessors[p.attributes.POSITION].count for p in prims)
    triangles = sum(
        (
            ref.g.accessors[p.indices].count
            if p.indices is not None
            else ref.g.accessors[p.attributes.POSITION].count
        )
        // 3
        for p in prims
    )
    skel = read_gltf(path).skeleton
    print(
        f"{path.name}: {mesh.num_vertices} vertices, {len(mesh.faces)} triangles, {len(skel)} joints"
    )
    assert mesh.positions.shape == (vertices, 3) and mesh.positions.dtype == np.float32
    assert mesh.faces.shape == (triangles, 3) and mesh.faces.max() < vertices
    assert mesh.joints.shape == mesh.weights.shape == (vertices, 4)
    assert mesh.joint_names == tuple(skel.names)
    assert mesh.joints.min() >= 0 and mesh.joints.max() < len(skel)
    np.testing.assert_allclose(mesh.weights.sum(axis=1), 1.0, atol=1e-6)
    assert mesh.bind_rot.shape == (len(skel), 4) and mesh.bind_pos.shape == (len(skel), 3)


@pytest.mark.parametrize("path", CREATURES, ids=IDS)
def test_skinning_matches_the_gltf_spec(path: Path) -> None:
    """At the rest pose and at animated frames, skinning with our skeleton's FK gives the
    vertices the spec's formula gives with scaled node matrices, within 1e-4 of the size."""
    ref = _original(path)
    mesh = read_skinned_mesh(path)
    rest = read_rest_pose(path)
    motion = read_gltf(path, 0)
    frames = np.linspace(0, motion.num_frames - 1, 4).astype(int)
    ours = skin(mesh, *kinematics.forward(rest))[0]
    expect = _spec_skinning(ref, None, 0.0)
    size = float(np.ptp(expect, axis=0).max())
    worst = [float(np.abs(ours - expect).max())]
    posed = skin(mesh, *(a[frames] for a in kinematics.forward(motion)))
    for k, f in enumerate(frames):
        expect = _spec_skinning(ref, 0, float(motion.times[f]) + _start(ref, 0))
        worst.append(float(np.abs(posed[k] - expect).max()))
    print(
        f"{path.name}: size {size:.3g}, max vertex error rest {worst[0]:.2e}, frames {max(worst[1:]):.2e}"
    )
    assert max(worst) <= 1e-4 * size
    assert np.abs(posed[1] - posed[0]).max() > 1e-3 * size  # the clip does move the mesh


@pytest.mark.parametrize("path", CREATURES, ids=IDS)
def test_bind_pose_skinning_is_the_identity(path: Path) -> None:
    """FK of the bind pose gives the bind transforms back, and skinning there returns the
    bind vertices; for the Fox the bind pose is the nodes' rest pose."""
    mesh = read_skinned_mesh(path)
    rest = read_rest_pose(path)
    rot_w, pos_w = kinematics.forward(_bind_motion(mesh, rest))
    size = float(np.ptp(mesh.positions, axis=0).max())
    np.testing.assert_allclose(pos_w[0], mesh.bind_pos, atol=1e-6 * size)
    vertex_error = float(np.abs(skin(mesh, rot_w, pos_w)[0] - mesh.positions).max())
    print(f"{path.name}: bind-pose skinning error {vertex_error:.2e} (size {size:.3g})")
    assert vertex_error <= 1e-5 * size
    if path.name == "Fox.glb":
        rest_pos = kinematics.forward(rest)[1][0]
        assert np.abs(rest_pos - mesh.bind_pos).max() <= 1e-6 * size


@pytest.mark.parametrize("path", CREATURES, ids=IDS)
def test_rigid_vertices_keep_their_distance_to_their_joint(path: Path) -> None:
    """A vertex bound to a single joint stays at a constant distance from it over the clip."""
    mesh = read_skinned_mesh(path)
    motion = read_gltf(path, 0)
    rot_w, pos_w = kinematics.forward(motion)
    rigid = np.nonzero(mesh.weights[:, 1] == 0)[0]
    assert len(rigid) > 0.05 * mesh.num_vertices
    moved = skin(mesh, rot_w, pos_w)[:, rigid]
    dist = np.linalg.norm(moved - pos_w[:, mesh.joints[rigid, 0]], axis=-1)  # [F, R]
    size = float(np.ptp(mesh.positions, axis=0).max())
    assert np.ptp(dist, axis=0).max() <= 1e-5 * size


# -- what the files may hold ----------------------------------------------------------------------
def _synthetic_gltf(path: Path) -> None:
    """A 3-joint chain scaled by 2 and two primitives: interleaved stride-16 POSITION + ubyte
    JOINTS, normalized ubyte weights, uint16 indices; then non-indexed with normalized ushort
    weights. The skin lists its joints as tip, root, mid (not in node or skeleton order)."""
    pos_a = np.array([[0, 0, 0], [1, 2, 0], [0, 4, 1]], np.float32)
    joints_a = np.array([[1, 2, 0, 0], [2, 1, 0, 0], [0, 2, 1, 0]], np.uint8)
    weights_a = np.array([[255, 0, 0, 0], [128, 127, 0, 0], [100, 50, 0, 0]], np.uint8)
    interleaved = np.zeros((3, 16), np.uint8)
    interleaved[:, :12] = pos_a.view(np.uint8).reshape(3, 12)
    interleaved[:, 12:] = joints_a
    pos_b = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1]], np.float32)
    joints_b = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [2, 1, 0, 0]], np.uint16)
    weights_b = np.array([[65535, 0, 0, 0], [65535, 0, 0, 0], [30000, 30000, 0, 0]], np.uint16)
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[:, :3, :3] /= 2.0  # the root's scale of 2
    ibm[:, :3, 3] = [[0, -2, 0], [0, 0, 0], [0, -1, 0]]  # tip at y=4, root at 0, mid at 2 (scaled)
    chunks = [
        interleaved.tobytes(),
        weights_a.tobytes(),
        np.array([2, 1, 0], np.uint16).tobytes(),
        pos_b.tobytes(),
        joints_b.tobytes(),
        weights_b.tobytes(),
        ibm.transpose(0, 2, 1).astype(np.float32).tobytes(),
    ]
    blob, views = b"", []
    for c in chunks:
        blob += b"\0" * (-len(blob) % 4)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(c)})
        blob += c
    views[0]["byteStride"] = 16

    def acc(view: int, ctype: int, kind: str, count: int = 3, **extra) -> dict:
        return {"bufferView": view, "componentType": ctype, "type": kind, "count": count, **extra}

    gltf = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "body", "mesh": 0, "skin": 0},
            {"name": "root", "scale": [2, 2, 2], "children": [2]},
            {"name": "mid", "translation": [0, 1, 0], "children": [3]},
            {"name": "tip", "translation": [0, 1, 0]},
        ],
        "skins": [{"joints": [3, 1, 2], "inverseBindMatrices": 7}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2}, "indices": 3},
                    {"attributes": {"POSITION": 4, "JOINTS_0": 5, "WEIGHTS_0": 6}},
                    {"attributes": {"POSITION": 4, "JOINTS_0": 5, "WEIGHTS_0": 6}, "mode": 1},
                ]
            }
        ],
        "accessors": [
            acc(0, 5126, "VEC3"),
            acc(0, 5121, "VEC4", byteOffset=12),
            acc(1, 5121, "VEC4", normalized=True),
            acc(2, 5123, "SCALAR"),
            acc(3, 5126, "VEC3"),
            acc(4, 5123, "VEC4"),
            acc(5, 5123, "VEC4", normalized=True),
            acc(6, 5126, "MAT4"),
        ],
        "bufferViews": views,
        "buffers": [
            {
                "byteLength": len(blob),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode(),
            }
        ],
    }
    path.write_text(json.dumps(gltf))


def test_strides_normalized_weights_and_joint_order(tmp_path: Path) -> None:
    """Strided and normalized accessors decode; skin slots map to skeleton joints; non-indexed
    triangles are read, lines skipped; node scale is baked into the bind pose as into the joints."""
    path = tmp_path / "chain.gltf"
    _synthetic_gltf(path)
    mesh = read_skinned_mesh(path)
    skel = read_gltf(path, allow_static=True).skeleton
    assert skel.names == ("root", "mid", "tip")
    root, mid, tip = 0, 1, 2
    np.testing.assert_allclose(mesh.positions[[1, 5]], [[1, 2, 0], [1, 1, 1]])
    np.testing.assert_array_equal(mesh.faces, [[2, 1, 0], [3, 4, 5]])
    np.testing.assert_array_equal(mesh.joints[:, 0], [root, mid, tip, tip, root, mid])
    np.testing.assert_array_equal(mesh.joints[1:3, 1], [root, mid])
    np.testing.assert_allclose(mesh.weights[1, :2], [128 / 255, 127 / 255], atol=1e-6)
    np.testing.assert_allclose(mesh.weights[2, :2], [2 / 3, 1 / 3], atol=1e-6)
    np.testing.assert_allclose(mesh.weights[5, :2], [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(mesh.bind_pos, [[0, 0, 0], [0, 2, 0], [0, 4, 0]], atol=1e-6)
    np.testing.assert_allclose(mesh.bind_rot, quat.identity((3,)), atol=1e-6)


def test_a_file_without_skinned_mesh_names_itself(tmp_path: Path) -> None:
    """A skin that no mesh node uses, or no skin at all: a FormatError naming the file."""
    g = pygltflib.GLTF2().load(str(BUNDLED / "Fox.glb"))
    g.nodes[1].skin = None
    g.save(str(tmp_path / "unskinned.glb"))
    with pytest.raises(FormatError, match=r"unskinned\.glb: has no skinned mesh"):
        read_skinned_mesh(tmp_path / "unskinned.glb")
    g.skins = []
    g.save(str(tmp_path / "skinless.glb"))
    with pytest.raises(FormatError, match=r"skinless\.glb: has no skin"):
        read_skinned_mesh(tmp_path / "skinless.glb")
