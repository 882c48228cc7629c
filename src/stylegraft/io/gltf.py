"""glTF 2.0 (.gltf and .glb) in and out: a skin read as a :class:`Skeleton`, an animation as a
:class:`Motion`, and a motion written back as a new animation of the original asset.

The file is parsed as plain JSON plus its binary buffers (no glTF object model in between), so a
written copy keeps every mesh, skin, material, texture, extension and other animation exactly as
it was; only ``animations``, ``accessors``, ``bufferViews`` and ``buffers`` grow.

**Skeleton.** The joints of the file's skin (the one with the most joints when there are several),
plus every node on the paths that join them into one tree, plus the ancestors above that tree up
to the highest one that has a non-identity transform or is animated (e.g. an ``Armature`` node
carrying a -90 degree X rotation and a scale of 300): such ancestors become joints so that world
transforms are right. Identity ancestors above them are dropped. Joints are ordered depth first
from the root (parents before children); a skin whose joints have no common ancestor gets a
synthetic identity root named ``__root__`` (it has no node in the file). Joint names are node
names; unnamed nodes are called ``node<i>`` and a repeated name gets ``.<i>`` appended. Leaf
nodes below a joint that are not joints and carry no mesh (Blender's ``*_end`` bones) become the
skeleton's end sites.

**Rest pose and scale.** ``offsets`` are the nodes' rest translations; a node's rest rotation is
kept as the rotation of every frame where that node is not animated. The skeleton model has no
scale, so static node scale is baked into translations: every translation (rest offset, animated
translation, end-site offset) is multiplied, axis by axis, by the product of its ancestors'
scales. For uniform scale this is exact for every pose. What cannot be represented:

- non-uniform scale is exact only for the node's children; deeper descendants get the axis-wise
  product, which is exact only when the rotations in between are axis-aligned (a warning says so);
- negative scale (mirroring) places joints correctly when uniform, but world rotations are those
  of the unmirrored rig;
- a node ``matrix`` with shear is reduced to its closest rotation and the column lengths as scale;
- **scale animation** is ignored: channels equal to the rest scale lose nothing, others raise a
  ``UserWarning`` and keep the rest scale. Morph-target weights are not read.

**Skinned mesh.** :func:`read_skinned_mesh` returns the triangles drawn with that skin, their
joints as indices of the skeleton above (not node ids) and the skeleton's bind pose, in the same
scale-free world frame: glTF skins with scaled joint matrices ``M_j = G_j S_j``, so the reader
folds each joint's world scale ``S_j`` into its inverse bind matrix and takes vertices into the
world with the mesh node's matrix (any matrix common to all joints cancels out). The bind pose
need not be the rest pose (the dinosaurs' translated joints differ); the Fox's is.

**Sampling.** Each animation is sampled at a uniform ``fps`` from its first key time (frame ``i``
is at ``t_first + i / fps``) until a frame reaches its last key time; when the clip's length is
not a whole number of frames (Fox ``Run``: 27.8 frames at 24 fps) that last frame lies up to one
frame past the end and holds the final pose. By default fps is inferred from the key spacing
(the smallest gap between keys, refined over the longest sampler, snapped to an integer when
within 1e-4): 24 for ``Fox.glb``, ``t-rex.glb`` and ``velociraptor.glb``. An animation written
here also stores its fps in ``extras.stylegraft_fps``, used when it agrees with the keys.
LINEAR (slerp / lerp), STEP and CUBICSPLINE (Hermite with the in/out tangents, quaternions
renormalised) samplers are supported; before the first key and after the last the end values
hold.

**Writing.** With ``template`` (the asset the motion was read from) the motion is added as one new
animation whose LINEAR samplers, keyed at the motion's fps, target the template's own nodes
(matched by joint name, same parents required):

- a rotation channel for every skin joint, and for added ancestors whose rotation moves;
- a translation channel for the root when it moves, for joints whose translation is animated
  (``Skeleton.has_position_channels``) and for any joint whose translation differs from the
  template's (divided back by the baked ancestor scale);
- an animated node given by a ``matrix`` is rewritten as the same translation, rotation and
  scale, as glTF requires (a sheared one raises).

Without a template a minimal asset is written: one node per joint with its offset, the end sites
as extra leaf nodes named ``<parent>_end``, a skin with inverse bind matrices for the rest pose
(identity rotations), a tiny mesh of one triangle per bone so viewers show it, and the
animation. BVH channel layouts, Euler orders and end-site names cannot be carried by glTF: a file
written here reads back with ZXY rotation channels, position channels on the root and on the
joints with animated translation, and end sites from the ``_end`` nodes.

``.glb`` output packs every buffer and image into the BIN chunk; ``.gltf`` output embeds all
buffers as one base64 data URI (an image given by a relative path stays external when that path
still resolves from the output folder, else it is embedded too). The output is written through
:func:`stylegraft.io.atomic_write`; inputs are only read.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import struct
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple
from urllib.parse import unquote

import numpy as np

from .. import quat
from ..errors import FormatError, SkeletonError, unknown_name
from ..kinematics import forward_arrays
from ..motion import Motion
from ..skeleton import POSITION_CHANNELS, Skeleton
from . import atomic_write

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_COMPONENT = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_NORM_MAX = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_ROT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
_SYNTHETIC_ROOT = "__root__"
_FLOAT, _USHORT = 5126, 5123
_FIX = "re-export the asset, or check it with the Khronos glTF Validator"


class AnimationInfo(NamedTuple):
    """One animation of a file: its index, name, key time span and inferred frame rate."""

    index: int
    name: str
    duration_s: float
    num_keys: int
    fps: float


# ---------------------------------------------------------------------------------------------
# Container: JSON + buffers
# ---------------------------------------------------------------------------------------------
@dataclass
class _Doc:
    """A parsed glTF: the JSON tree and the bytes of each buffer (index-aligned)."""

    path: Path
    gltf: dict[str, Any]
    buffers: list[bytes] = field(default_factory=list)

    def items(self, kind: str) -> list[Any]:
        value = self.gltf.get(kind, [])
        if not isinstance(value, list):
            raise FormatError(self.path, f"'{kind}' must be a JSON array; {_FIX}")
        return value

    def item(self, kind: str, index: Any, what: str) -> dict[str, Any]:
        """``gltf[kind][index]``, or a FormatError naming who refers to the missing entry."""
        items = self.items(kind)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            raise FormatError(
                self.path,
                f"{what} refers to {kind[:-1]} {index!r}, but the file has {len(items)} "
                f"{kind}; {_FIX}",
            )
        entry = items[index]
        if not isinstance(entry, dict):
            raise FormatError(self.path, f"{kind}[{index}] is not a JSON object; {_FIX}")
        return entry


@contextlib.contextmanager
def _guard(path: Path) -> Iterator[None]:
    """Turn schema violations that slipped past the explicit checks into one FormatError."""
    try:
        yield
    except SkeletonError as exc:
        raise FormatError(path, f"the skin does not form a valid skeleton: {exc}") from None
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, struct.error) as exc:
        raise FormatError(
            path,
            f"malformed glTF ({type(exc).__name__}: {exc}); the file does not follow the "
            f"glTF 2.0 schema: {_FIX}",
        ) from None


def _load(path: str | os.PathLike) -> _Doc:
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "no such file")
    data = path.read_bytes()
    if data[:4] == _GLB_MAGIC:
        gltf, bin_chunk = _parse_glb(path, data)
    elif path.suffix.lower() == ".glb" and data.lstrip(b"\xef\xbb\xbf \t\r\n")[:1] != b"{":
        raise FormatError(
            path,
            f"not a binary glTF: a .glb file starts with the bytes 'glTF', this one with "
            f"{data[:4]!r}; is it the right file?",
        )
    else:
        gltf, bin_chunk = _parse_json(path, data), None
    _check_asset(path, gltf)
    doc = _Doc(path, gltf)
    doc.buffers = _load_buffers(doc, bin_chunk)
    return doc


def _parse_glb(path: Path, data: bytes) -> tuple[dict[str, Any], bytes | None]:
    """The JSON and BIN chunks of a GLB container (header, then length-prefixed chunks)."""
    truncated = "the file is truncated (incomplete download or copy?); fetch or export it again"
    if len(data) < 20:
        raise FormatError(path, f"{truncated}: only {len(data)} bytes")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != 2:
        raise FormatError(path, f"GLB container version {version}; only glTF 2.0 is supported")
    if length > len(data):
        raise FormatError(
            path, f"{truncated}: the header announces {length} bytes, found {len(data)}"
        )
    json_chunk, bin_chunk, offset = None, None, 12
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        start, offset = offset + 8, offset + 8 + size
        if offset > length:
            raise FormatError(path, f"{truncated}: a chunk of {size} bytes runs past the end")
        if json_chunk is None:
            if kind != _CHUNK_JSON:
                raise FormatError(path, f"the first GLB chunk must be JSON; {_FIX}")
            json_chunk = data[start:offset]
        elif kind == _CHUNK_BIN and bin_chunk is None:
            bin_chunk = data[start:offset]
    if json_chunk is None:
        raise FormatError(path, f"{truncated}: no JSON chunk")
    return _parse_json(path, json_chunk), bin_chunk


def _parse_json(path: Path, data: bytes) -> dict[str, Any]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise FormatError(path, "not a glTF file: neither a GLB container nor UTF-8 JSON") from None
    try:
        gltf = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            path,
            f"invalid JSON (column {exc.colno}: {exc.msg}); fix the syntax or re-export",
            line=exc.lineno,
        ) from None
    if not isinstance(gltf, dict):
        raise FormatError(path, "not a glTF file: the JSON is not an object")
    return gltf


def _check_asset(path: Path, gltf: dict[str, Any]) -> None:
    asset = gltf.get("asset")
    if not isinstance(asset, dict) or "version" not in asset:
        raise FormatError(path, "not a glTF 2.0 file: no 'asset.version'")
    if not str(asset["version"]).startswith("2."):
        raise FormatError(
            path,
            f"glTF version {asset['version']!r} is not supported; convert it to glTF 2.0 "
            "(e.g. with Blender or gltf-transform)",
        )
    if "EXT_meshopt_compression" in gltf.get("extensionsUsed", []):
        raise FormatError(
            path,
            "buffers are compressed with EXT_meshopt_compression, which is not supported; "
            "decompress first (gltf-transform copy in.glb out.glb, or gltfpack without -c)",
        )


def _load_buffers(doc: _Doc, bin_chunk: bytes | None) -> list[bytes]:
    out = []
    for i, buf in enumerate(doc.items("buffers")):
        uri = buf.get("uri")
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise FormatError(doc.path, f"buffer {i} has no 'uri' and no GLB BIN chunk; {_FIX}")
            data = bin_chunk
        else:
            data = _read_uri(doc.path, uri, f"buffer {i}")
        declared = buf.get("byteLength", len(data))
        if len(data) < declared:
            raise FormatError(
                doc.path,
                f"buffer {i} holds {len(data)} bytes but declares {declared}: the data "
                "is truncated; fetch or export the asset again",
            )
        out.append(data)
    return out


def _read_uri(path: Path, uri: str, what: str) -> bytes:
    """Bytes of a data URI or of a file relative to the glTF."""
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        try:
            return (
                base64.b64decode(payload, validate=True)
                if head.endswith(";base64")
                else unquote(payload).encode()
            )
        except ValueError:
            raise FormatError(path, f"{what} has a broken base64 data URI; {_FIX}") from None
    target = path.parent / unquote(uri)
    if not target.is_file():
        raise FormatError(
            path,
            f"{what} refers to the external file {uri!r}, which is missing (looked for "
            f"{target}); copy it next to the .gltf",
        )
    return target.read_bytes()


# ---------------------------------------------------------------------------------------------
# Accessors
# ---------------------------------------------------------------------------------------------
def _accessor(doc: _Doc, index: Any, what: str) -> np.ndarray:
    """Accessor ``index`` as float64 ``[count, width]`` (dequantised, sparse values applied)."""
    acc = doc.item("accessors", index, what)
    where = f"accessor {index} ({what})"
    ctype, kind, count = acc.get("componentType"), acc.get("type"), acc.get("count")
    if ctype not in _COMPONENT or kind not in _WIDTH:
        raise FormatError(doc.path, f"{where} has componentType {ctype!r} / type {kind!r}; {_FIX}")
    if not isinstance(count, int) or count < 0:
        raise FormatError(doc.path, f"{where} has an invalid count {count!r}; {_FIX}")
    if kind in ("MAT2", "MAT3") and ctype not in (5125, 5126):
        raise FormatError(
            doc.path, f"{where}: padded {kind} of 8/16-bit components is not supported"
        )
    width = _WIDTH[kind]
    if "bufferView" in acc:
        values = _strided(doc, acc, where, np.dtype(_COMPONENT[ctype]), width, count)
    else:
        values = np.zeros((count, width), dtype=_COMPONENT[ctype])
    if "sparse" in acc:
        values = _apply_sparse(doc, acc["sparse"], values, where)
    out = values.astype(np.float64)
    if acc.get("normalized") and ctype in _NORM_MAX:
        out = np.maximum(out / _NORM_MAX[ctype], -1.0)
    if not np.all(np.isfinite(out)):
        raise FormatError(doc.path, f"{where} contains NaN or infinite numbers; {_FIX}")
    return out


def _view_bytes(doc: _Doc, view_index: Any, where: str) -> tuple[bytes, int, int, int | None]:
    """(buffer bytes, view start, view length, byteStride) of a checked bufferView."""
    view = doc.item("bufferViews", view_index, where)
    buf_index = view.get("buffer")
    doc.item("buffers", buf_index, f"bufferView {view_index}")
    buf = doc.buffers[buf_index]
    start, length = view.get("byteOffset", 0), view.get("byteLength")
    if (
        not isinstance(length, int)
        or not isinstance(start, int)
        or start < 0
        or start + length > len(buf)
    ):
        raise FormatError(
            doc.path,
            f"bufferView {view_index} ({where}) spans bytes {start}..{start}+{length}, "
            f"outside buffer {buf_index} of {len(buf)} bytes; {_FIX}",
        )
    return buf, start, length, view.get("byteStride")


def _strided(
    doc: _Doc, acc: dict, where: str, dtype: np.dtype, width: int, count: int
) -> np.ndarray:
    buf, start, length, stride = _view_bytes(doc, acc["bufferView"], where)
    elem = dtype.itemsize * width
    stride = stride or elem
    offset = acc.get("byteOffset", 0)
    need = offset + stride * (count - 1) + elem if count else 0
    if not isinstance(offset, int) or offset < 0 or need > length:
        raise FormatError(
            doc.path,
            f"{where} is out of range: it needs {need} bytes of bufferView "
            f"{acc['bufferView']}, which holds {length}; {_FIX}",
        )
    if count == 0:
        return np.zeros((0, width), dtype=dtype)
    return np.ndarray(
        (count, width),
        dtype=dtype,
        buffer=buf,
        offset=start + offset,
        strides=(stride, dtype.itemsize),
    ).copy()


def _apply_sparse(doc: _Doc, sparse: dict, values: np.ndarray, where: str) -> np.ndarray:
    n, width = sparse["count"], values.shape[1]
    idx_info, val_info = sparse["indices"], sparse["values"]
    idx_dtype = np.dtype(_COMPONENT[idx_info["componentType"]])
    fake = {"bufferView": idx_info["bufferView"], "byteOffset": idx_info.get("byteOffset", 0)}
    indices = _strided(doc, fake, f"{where} sparse indices", idx_dtype, 1, n)[:, 0].astype(np.int64)
    fake = {"bufferView": val_info["bufferView"], "byteOffset": val_info.get("byteOffset", 0)}
    new = _strided(doc, fake, f"{where} sparse values", values.dtype, width, n)
    if np.any((indices < 0) | (indices >= len(values))):
        raise FormatError(doc.path, f"{where} has sparse indices out of range; {_FIX}")
    values = values.copy()
    values[indices] = new
    return values


# ---------------------------------------------------------------------------------------------
# Skeleton (the rig)
# ---------------------------------------------------------------------------------------------
@dataclass
class _Rig:
    """A skeleton with, per joint, its node index (-1: synthetic root) and the node's rest TRS."""

    skeleton: Skeleton
    nodes: np.ndarray  # (J,) node index of each joint
    rest_rot: np.ndarray  # (J, 4) node rest rotation, w x y z
    rest_trans: np.ndarray  # (J, 3) node rest translation (unscaled, node units)
    rest_scale: np.ndarray  # (J, 3) node rest scale
    trans_scale: np.ndarray  # (J, 3) ancestors' scale product: skeleton units = node units * this
    is_skin_joint: np.ndarray  # (J,) bool

    def joint_of_node(self) -> dict[int, int]:
        return {int(n): j for j, n in enumerate(self.nodes) if n >= 0}


def _node_names(doc: _Doc) -> list[str]:
    """A unique name per node: its own, ``node<i>`` when unnamed, ``name.<i>`` when repeated."""
    names, seen = [], set()
    for i, node in enumerate(doc.items("nodes")):
        name = (
            node.get("name")
            if isinstance(node.get("name"), str) and node.get("name")
            else f"node{i}"
        )
        if name in seen:
            name = f"{name}.{i}"
        seen.add(name)
        names.append(name)
    return names


def _node_trs(doc: _Doc, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest translation, rotation (w x y z) and scale of a node (a ``matrix`` is decomposed)."""
    node = doc.items("nodes")[index]
    if "matrix" in node:
        m = np.asarray(node["matrix"], dtype=np.float64)
        if m.shape != (16,):
            raise FormatError(
                doc.path, f"node {index} has a matrix of {m.size} numbers, not 16; {_FIX}"
            )
        m = m.reshape(4, 4).T  # column-major in the file
        scale = np.linalg.norm(m[:3, :3], axis=0)
        if np.linalg.det(m[:3, :3]) < 0:
            scale[0] = -scale[0]
        if np.any(scale == 0):
            raise FormatError(doc.path, f"node {index} has a singular matrix; {_FIX}")
        u, _, vt = np.linalg.svd(m[:3, :3] / scale)
        return m[:3, 3].copy(), quat.from_matrix(u @ vt), scale
    t = np.asarray(node.get("translation", [0.0, 0.0, 0.0]), dtype=np.float64)
    r = np.asarray(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), dtype=np.float64)
    s = np.asarray(node.get("scale", [1.0, 1.0, 1.0]), dtype=np.float64)
    if t.shape != (3,) or r.shape != (4,) or s.shape != (3,) or not np.isfinite([*t, *r, *s]).all():
        raise FormatError(
            doc.path, f"node {index} has a malformed translation/rotation/scale; {_FIX}"
        )
    if np.linalg.norm(r) < 1e-6:
        raise FormatError(doc.path, f"node {index} has a zero rotation quaternion; {_FIX}")
    return t, quat.normalize(quat.from_xyzw(r)), s


def _parent_of(doc: _Doc) -> np.ndarray:
    """(N,) parent node of each node, -1 for roots; rejects shared children and cycles."""
    nodes = doc.items("nodes")
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, node in enumerate(nodes):
        for c in node.get("children", []):
            doc.item("nodes", c, f"node {i} ({node.get('name', '')!r}) children")
            if parent[c] >= 0 or c == i:
                raise FormatError(
                    doc.path, f"node {c} has two parents (nodes {parent[c]} and {i}); {_FIX}"
                )
            parent[c] = i
    for i in range(len(nodes)):
        j, steps = i, 0
        while j >= 0:
            j, steps = parent[j], steps + 1
            if steps > len(nodes):
                raise FormatError(
                    doc.path, f"the node hierarchy has a cycle through node {i}; {_FIX}"
                )
    return parent


def _chain_up(parent: np.ndarray, node: int) -> list[int]:
    chain = [node]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    return chain


def _pick_skin(doc: _Doc) -> tuple[int, list[int]]:
    skins = doc.items("skins")
    if not skins:
        raise FormatError(
            doc.path,
            "has no skin, so there is no skeleton to read; export the character with "
            "its armature and skinning (Blender: glTF export with Data > Skinning on)",
        )
    best = max(range(len(skins)), key=lambda i: len(doc.item("skins", i, "file").get("joints", [])))
    joints = skins[best].get("joints", [])
    if not joints:
        raise FormatError(doc.path, f"skin {best} has no joints; {_FIX}")
    for j in joints:
        doc.item("nodes", j, f"skin {best} joints")
    return best, [int(j) for j in joints]


def _animated_nodes(doc: _Doc) -> set[int]:
    out = set()
    for anim in doc.items("animations"):
        for ch in anim.get("channels", []):
            node = ch.get("target", {}).get("node")
            if isinstance(node, int) and ch["target"].get("path") in (
                "rotation",
                "translation",
                "scale",
            ):
                out.add(node)
    return out


def _is_identity(doc: _Doc, node: int) -> bool:
    t, r, s = _node_trs(doc, node)
    return bool(
        np.allclose(t, 0, atol=1e-12)
        and abs(abs(r[0]) - 1) < 1e-12
        and np.allclose(s, 1, atol=1e-12)
    )


def _joint_nodes(doc: _Doc, joints: list[int], parent: np.ndarray) -> tuple[set[int], list[int]]:
    """The nodes that become joints, and the tops of their trees (one unless synthetic root)."""
    chains = [_chain_up(parent, j)[::-1] for j in joints]  # scene root first
    common = []
    for level in zip(*chains):
        if len(set(level)) > 1:
            break
        common.append(level[0])
    if not common:  # no common ancestor: every chain in full, under a synthetic root
        included = {n for chain in chains for n in chain}
        return included, sorted({chain[0] for chain in chains})
    lca = common[-1]
    included = set()
    for chain in chains:
        included.update(chain[chain.index(lca) :])
    keep, animated = lca, _animated_nodes(doc)
    for node in _chain_up(parent, lca)[1:]:
        if node in animated or not _is_identity(doc, node):
            keep = node
    top_chain = _chain_up(parent, lca)
    included.update(top_chain[: top_chain.index(keep) + 1])
    return included, [keep]


def _depth_first(doc: _Doc, tops: list[int], included: set[int]) -> list[int]:
    order: list[int] = []
    stack = list(reversed(tops))
    nodes = doc.items("nodes")
    while stack:
        n = stack.pop()
        order.append(n)
        kids = [c for c in nodes[n].get("children", []) if c in included]
        stack.extend(reversed(kids))
    return order


def _build_rig(doc: _Doc) -> _Rig:
    parent = _parent_of(doc)
    _, joints = _pick_skin(doc)
    included, tops = _joint_nodes(doc, joints, parent)
    synthetic = len(tops) > 1
    nodes = np.array(([-1] if synthetic else []) + _depth_first(doc, tops, included))
    index = {int(n): j for j, n in enumerate(nodes)}
    parents = np.array([index.get(int(parent[n]), 0) if n >= 0 else -1 for n in nodes])
    parents[0] = -1
    rest_trans, rest_rot, rest_scale = _rest_transforms(doc, nodes)
    world_scale = rest_scale.copy()
    for j in range(1, len(nodes)):  # a loop over joints, parents first
        world_scale[j] = world_scale[parents[j]] * rest_scale[j]
    trans_scale = np.ones_like(world_scale)
    trans_scale[1:] = world_scale[parents[1:]]
    _warn_nonuniform(doc, nodes, parents, rest_scale)
    names = _node_names(doc)
    root_name = _unique(_SYNTHETIC_ROOT, set(names))
    joint_names = [names[n] if n >= 0 else root_name for n in nodes]
    channels = [POSITION_CHANNELS + _ROT_CHANNELS] + [_ROT_CHANNELS] * (len(nodes) - 1)
    ends = _end_sites(doc, nodes, included, world_scale)
    skeleton = Skeleton(joint_names, parents, rest_trans * trans_scale, channels, *ends)
    is_skin = np.isin(nodes, joints)
    return _Rig(skeleton, nodes, rest_rot, rest_trans, rest_scale, trans_scale, is_skin)


def _rest_transforms(doc: _Doc, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest translations [J, 3], rotations [J, 4] and scales [J, 3]; -1 is an identity node."""
    identity = (np.zeros(3), quat.identity(), np.ones(3))
    trs = [_node_trs(doc, int(n)) if n >= 0 else identity for n in nodes]
    trans, rot, scale = (np.array([x[k] for x in trs]) for k in range(3))
    if np.any(scale == 0):
        bad = int(np.nonzero(np.any(scale == 0, axis=1))[0][0])
        raise FormatError(doc.path, f"node {nodes[bad]} has a zero scale: no skeleton can be read")
    return trans, rot, scale


def _warn_nonuniform(doc: _Doc, nodes: np.ndarray, parents: np.ndarray, scale: np.ndarray) -> None:
    spread = np.ptp(np.abs(scale), axis=1) / np.max(np.abs(scale), axis=1)
    grandparents = set(parents[parents[parents >= 0]].tolist()) - {-1}
    for j in np.nonzero(spread > 1e-3)[0]:
        if int(j) in grandparents:
            warnings.warn(
                f"{doc.path}: node {nodes[j]} has a non-uniform scale {scale[j].tolist()}; joints "
                "below its children are placed only approximately (the skeleton has no scale)",
                stacklevel=4,
            )


def _end_sites(
    doc: _Doc, nodes: np.ndarray, included: set[int], world_scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mesh-less leaf nodes hanging below joints, as (parent joint, offset in joint units)."""
    parents, offsets, all_nodes = [], [], doc.items("nodes")
    for j, n in enumerate(nodes):
        if n < 0:
            continue
        for c in all_nodes[n].get("children", []):
            child = all_nodes[c]
            if c not in included and not child.get("children") and "mesh" not in child:
                parents.append(j)
                offsets.append(_node_trs(doc, c)[0] * world_scale[j])
    return np.array(parents, dtype=np.int64), np.array(offsets, dtype=np.float64).reshape(-1, 3)


# ---------------------------------------------------------------------------------------------
# Animations
# ---------------------------------------------------------------------------------------------
def _animation_names(doc: _Doc) -> list[str]:
    names = []
    for i, anim in enumerate(doc.items("animations")):
        name = anim.get("name") if isinstance(anim, dict) else None
        names.append(name if isinstance(name, str) and name else f"animation{i}")
    return names


def _select_animation(doc: _Doc, animation: str | int | None) -> int:
    names = _animation_names(doc)
    if not names:
        raise FormatError(
            doc.path, "has no animation; pass allow_static=True to read the rest pose as one frame"
        )
    listing = ", ".join(repr(n) for n in names)
    if animation is None:
        return 0
    if isinstance(animation, (int, np.integer)) and not isinstance(animation, bool):
        if -len(names) <= animation < len(names):
            return int(animation) % len(names)
        raise FormatError(
            doc.path,
            f"animation index {animation} is out of range: {len(names)} animations ({listing})",
        )
    key = str(animation)
    for match in (
        lambda n: n == key,
        lambda n: n.lower() == key.lower(),
        lambda n: _suffix(n, key),
    ):
        hits = [i for i, n in enumerate(names) if match(n)]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise FormatError(
                doc.path,
                f"animation {key!r} is ambiguous: it matches "
                f"{', '.join(repr(names[i]) for i in hits)}; use the full name or index",
            )
    if key.lstrip("-").isdigit():
        return _select_animation(doc, int(key))
    raise FormatError(doc.path, unknown_name("animation", key, names, "the file"))


def _suffix(name: str, key: str) -> bool:
    """``key`` ends ``name`` at a word boundary, ignoring case: "walk" ends "Armature|TRex_Walk"."""
    n, k = name.lower(), key.lower()
    return len(k) > 0 and n.endswith(k) and (len(n) == len(k) or not n[-len(k) - 1].isalnum())


@dataclass
class _Track:
    """One decoded channel: node, path, interpolation, key times ``[K]`` and values."""

    node: int
    path: str
    interpolation: str
    times: np.ndarray
    values: np.ndarray  # [K, C], or [K, 3, C] for CUBICSPLINE (in-tangent, value, out-tangent)


def _tracks(doc: _Doc, anim_index: int) -> list[_Track]:
    anim = doc.item("animations", anim_index, "file")
    name = _animation_names(doc)[anim_index]
    samplers, tracks = anim.get("samplers", []), []
    for c, ch in enumerate(anim.get("channels", [])):
        target = ch.get("target", {})
        path, node = target.get("path"), target.get("node")
        if path not in ("rotation", "translation", "scale") or node is None:
            continue  # morph weights, KHR_animation_pointer...
        doc.item("nodes", node, f"animation {name!r} channel {c} target")
        s_index = ch.get("sampler")
        if (
            isinstance(s_index, bool)
            or not isinstance(s_index, int)
            or not 0 <= s_index < len(samplers)
        ):
            raise FormatError(
                doc.path,
                f"animation {name!r} channel {c} refers to sampler {s_index!r}, "
                f"but the animation has {len(samplers)} samplers; {_FIX}",
            )
        tracks.append(_decode_sampler(doc, samplers[s_index], name, s_index, node, path))
    return tracks


def _decode_sampler(doc: _Doc, sampler: dict, name: str, s: int, node: int, path: str) -> _Track:
    what = f"animation {name!r} sampler {s}"
    interp = sampler.get("interpolation", "LINEAR")
    if interp not in ("LINEAR", "STEP", "CUBICSPLINE"):
        raise FormatError(
            doc.path, f"{what} has interpolation {interp!r}; glTF allows LINEAR, STEP, CUBICSPLINE"
        )
    times = _accessor(doc, sampler.get("input"), f"{what} input")[:, 0]
    values = _accessor(doc, sampler.get("output"), f"{what} output")
    width = 4 if path == "rotation" else 3
    per_key = 3 if interp == "CUBICSPLINE" else 1
    if values.shape[1] != width or len(values) != per_key * len(times) or len(times) == 0:
        raise FormatError(
            doc.path,
            f"{what} ({path}) has {len(times)} key times but {len(values)} "
            f"values of width {values.shape[1]}; {_FIX}",
        )
    if np.any(np.diff(times) < 0):
        raise FormatError(doc.path, f"{what} key times are not increasing; {_FIX}")
    if per_key == 3:
        values = values.reshape(len(times), 3, width)
    if path == "rotation":  # file order x y z w -> w x y z
        values = quat.from_xyzw(values)
    return _Track(node, path, interp, times, values)


def _fps_hint(doc: _Doc, anim_index: int) -> float | None:
    """The fps stylegraft stored in ``extras`` of an animation it wrote, if any."""
    extras = doc.items("animations")[anim_index].get("extras")
    hint = extras.get("stylegraft_fps") if isinstance(extras, dict) else None
    return float(hint) if isinstance(hint, (int, float)) and hint > 0 else None


def _infer_fps(tracks: list[_Track], hint: float | None = None) -> float:
    """Frame rate of the key spacing: smallest gap, refined over the longest sampler.

    ``hint`` (the rate stored by our writer) wins when it agrees with the keys or when a clip of
    single keys has no spacing at all.
    """
    gaps = np.concatenate([np.diff(t.times) for t in tracks] + [np.zeros(0)])
    gaps = gaps[gaps > 1e-3]
    if len(gaps) == 0:
        return hint or 24.0
    step = float(gaps.min())
    longest = max(tracks, key=lambda t: len(t.times)).times
    span = float(longest[-1] - longest[0])
    steps = (longest - longest[0]) / step
    if span > 0 and np.allclose(steps, np.round(steps), atol=0.01):
        step = span / round(span / step)
    fps = 1.0 / step
    if hint is not None and abs(fps - hint) < 1e-4 * hint:
        return hint
    if abs(fps - round(fps)) < 1e-4 * fps:
        fps = float(round(fps))
    return float(min(max(fps, 1.0), 240.0))


def _interpolate(track: _Track, t: np.ndarray) -> np.ndarray:
    """Values ``[F, C]`` of one track at times ``t [F]``, vectorised over frames."""
    key_t, v = track.times, track.values
    cubic = track.interpolation == "CUBICSPLINE"
    vals = v[:, 1] if cubic else v
    if len(key_t) == 1:
        out = np.broadcast_to(vals[0], (len(t), vals.shape[-1])).copy()
        return quat.normalize(out) if track.path == "rotation" else out
    i = np.clip(np.searchsorted(key_t, t, side="right") - 1, 0, len(key_t) - 2)
    dt = key_t[i + 1] - key_t[i]
    s = np.clip((t - key_t[i]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)[:, None]
    a, b = vals[i], vals[i + 1]
    if track.interpolation == "STEP":
        out = np.where(s >= 1.0, b, a)
    elif cubic:
        s2, s3, d = s * s, s * s * s, dt[:, None]
        out = (
            (2 * s3 - 3 * s2 + 1) * a
            + (s3 - 2 * s2 + s) * d * v[i, 2]
            + (-2 * s3 + 3 * s2) * b
            + (s3 - s2) * d * v[i + 1, 0]
        )
    elif track.path == "rotation":
        return quat.slerp(quat.normalize(a), quat.normalize(b), s[:, 0])
    else:
        out = (1 - s) * a + s * b
    return quat.normalize(out) if track.path == "rotation" else out


def _frame_times(tracks: list[_Track], fps: float) -> np.ndarray:
    start = min(float(t.times[0]) for t in tracks)
    end = max(float(t.times[-1]) for t in tracks)
    n = math.ceil((end - start) * fps - 1e-3) + 1  # the last key pose is always a frame
    return start + np.arange(n) / fps


def _pose_motion(
    rig: _Rig, tracks: list[_Track], times: np.ndarray, fps: float, name: str, path: Path
) -> Motion:
    joint_of = rig.joint_of_node()
    f, j = len(times), len(rig.nodes)
    rot = np.broadcast_to(rig.rest_rot, (f, j, 4)).copy()
    trans = np.broadcast_to(rig.rest_trans, (f, j, 3)).copy()
    moved = np.zeros(j, dtype=bool)
    for track in tracks:
        k = joint_of.get(track.node)
        if k is None:
            continue
        values = _interpolate(track, times)
        if track.path == "rotation":
            rot[:, k] = values
        elif track.path == "translation":
            trans[:, k] = values
            moved[k] = True
        elif not np.allclose(values, rig.rest_scale[k], rtol=1e-4, atol=1e-6):
            warnings.warn(
                f"{path}: animation {name!r} scales node {track.node} "
                f"({rig.skeleton.names[k]!r}); scale animation is ignored",
                stacklevel=3,
            )
    trans *= rig.trans_scale
    channels = list(rig.skeleton.channels)
    for k in np.nonzero(moved[1:])[0] + 1:
        channels[k] = POSITION_CHANNELS + _ROT_CHANNELS
    skel = Skeleton(
        rig.skeleton.names,
        rig.skeleton.parents,
        rig.skeleton.offsets,
        channels,
        rig.skeleton.end_site_parents,
        rig.skeleton.end_site_offsets,
    )
    pos_local = trans if moved[1:].any() else None
    return Motion(skel, fps, trans[:, 0].copy(), quat.make_continuous(rot), pos_local, name)


# ---------------------------------------------------------------------------------------------
# Public reading API
# ---------------------------------------------------------------------------------------------
def read_gltf(
    path: str | os.PathLike,
    animation: str | int | None = None,
    fps: float | None = None,
    *,
    allow_static: bool = False,
) -> Motion:
    """Read one animation of a .gltf/.glb character as a :class:`Motion` on its skin's skeleton.

    ``animation``: name (exact, case-insensitive, or a suffix such as ``"Walk"`` for
    ``"Armature|TRex_Walk"``) or index; default the first. ``fps``: sampling rate (default:
    inferred from the keys). A file without animations raises :class:`FormatError` unless
    ``allow_static``, which gives one frame of the rest pose. See the module docstring for how
    ancestors, scale and end sites are handled.
    """
    path = Path(path)
    if fps is not None and not fps > 0:
        raise FormatError(path, f"fps must be a positive number, got {fps!r}")
    with _guard(path):
        doc = _load(path)
        rig = _build_rig(doc)
        if allow_static and not doc.items("animations"):
            return _pose_motion(rig, [], np.zeros(1), fps or 24.0, path.stem, path)
        index = _select_animation(doc, animation)
        name = _animation_names(doc)[index]
        tracks = _tracks(doc, index)
        if not tracks:
            raise FormatError(path, f"animation {name!r} animates no node rotation or translation")
        rate = float(fps) if fps else _infer_fps(tracks, _fps_hint(doc, index))
        return _pose_motion(rig, tracks, _frame_times(tracks, rate), rate, name, path)


def read_rest_pose(path: str | os.PathLike, fps: float = 24.0) -> Motion:
    """One frame of the nodes' rest transforms (the bind-time pose), animated or not.

    Unlike :func:`stylegraft.kinematics.rest_positions` (identity rotations) this keeps each
    node's rest rotation, so it is the pose the asset shows without animation.
    """
    path = Path(path)
    with _guard(path):
        return _pose_motion(_build_rig(_load(path)), [], np.zeros(1), fps, path.stem, path)


def list_animations(path: str | os.PathLike) -> list[str]:
    """Names of the file's animations, in file order (unnamed ones are ``animation<i>``)."""
    path = Path(path)
    with _guard(path):
        return _animation_names(_load(path))


def animation_infos(path: str | os.PathLike) -> list[AnimationInfo]:
    """Each animation's index, name, duration in seconds, key count and inferred fps."""
    path = Path(path)
    with _guard(path):
        doc = _load(path)
        out = []
        for i, name in enumerate(_animation_names(doc)):
            tracks = _tracks(doc, i)
            if not tracks:
                out.append(AnimationInfo(i, name, 0.0, 0, 24.0))
                continue
            start = min(float(t.times[0]) for t in tracks)
            end = max(float(t.times[-1]) for t in tracks)
            keys = max(len(t.times) for t in tracks)
            out.append(
                AnimationInfo(i, name, end - start, keys, _infer_fps(tracks, _fps_hint(doc, i)))
            )
        return out


# ---------------------------------------------------------------------------------------------
# Skinned mesh
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SkinnedMesh:
    """The mesh drawn with the file's skin, bound to the skeleton :func:`read_gltf` returns.

    Linear-blend skinning with that skeleton's world transforms ``(R_j, p_j)`` of any frame::

        v = sum_k weights[:, k] * (R_j R_bind_j^-1 (positions - bind_pos_j) + p_j),  j = joints[:, k]

    gives the posed vertices in the skeleton's world frame and units (node scale baked in, as
    for the joints). At the bind pose (normally the nodes' rest pose, :func:`read_rest_pose`)
    that is ``positions`` again.
    """

    positions: np.ndarray  # [V, 3] float32, bind-time vertices, skeleton world frame and units
    faces: np.ndarray  # [T, 3] int64 vertex indices, counter-clockwise
    joints: np.ndarray  # [V, 4] int64 skeleton joint indices (not glTF node indices)
    weights: np.ndarray  # [V, 4] float32, each row sums to 1, largest first
    bind_rot: np.ndarray  # [J, 4] w x y z world rotation of every skeleton joint at bind time
    bind_pos: np.ndarray  # [J, 3] world position of every skeleton joint at bind time
    joint_names: tuple[str, ...]  # the skeleton's joint names, to check a motion fits

    @property
    def num_vertices(self) -> int:
        return len(self.positions)


class _Part(NamedTuple):
    """One primitive's triangles: vertices [V, 3], faces [T, 3], skin slots and weights [V, 4k]."""

    positions: np.ndarray
    faces: np.ndarray
    slots: np.ndarray
    weights: np.ndarray


def _world_matrix(doc: _Doc, parent: np.ndarray, node: int) -> np.ndarray:
    """[4, 4] world matrix of a node at rest, scale included (a loop over its ancestors)."""
    out = np.eye(4)
    for n in _chain_up(parent, node):
        t, r, s = _node_trs(doc, n)
        local = np.eye(4)
        local[:3, :3] = quat.to_matrix(r) * s
        local[:3, 3] = t
        out = local @ out
    return out


def _triangles(indices: np.ndarray, mode: int) -> np.ndarray:
    """[T, 3] faces of a TRIANGLES (4), TRIANGLE_STRIP (5) or TRIANGLE_FAN (6) index list."""
    if mode == 4:
        return indices[: len(indices) // 3 * 3].reshape(-1, 3)
    i = np.arange(max(len(indices) - 2, 0))
    if mode == 5:  # every other strip triangle is flipped to keep the winding
        return np.stack([indices[i], indices[i + 1 + i % 2], indices[i + 2 - i % 2]], axis=1)
    return np.stack([indices[i + 1], indices[i + 2], np.full_like(i, indices[0])], axis=1)


def _influences(doc: _Doc, attrs: dict, count: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Skin slots and weights ``[V, 4k]`` from every JOINTS_k / WEIGHTS_k pair."""
    if "JOINTS_0" not in attrs or "WEIGHTS_0" not in attrs:
        raise FormatError(doc.path, f"{where} is drawn with a skin but has no JOINTS_0/WEIGHTS_0")
    slots, weights, k = [], [], 0
    while f"JOINTS_{k}" in attrs and f"WEIGHTS_{k}" in attrs:
        slots.append(_accessor(doc, attrs[f"JOINTS_{k}"], f"{where} JOINTS_{k}"))
        weights.append(_accessor(doc, attrs[f"WEIGHTS_{k}"], f"{where} WEIGHTS_{k}"))
        k += 1
    slot, weight = np.hstack(slots), np.hstack(weights)
    if slot.shape != (count, 4 * k) or weight.shape != slot.shape:
        raise FormatError(
            doc.path, f"{where}: JOINTS/WEIGHTS must be VEC4 with one entry per vertex; {_FIX}"
        )
    if np.any(slot != np.round(slot)) or np.any(slot < 0) or np.any(weight < 0):
        raise FormatError(doc.path, f"{where} has non-integer joints or negative weights; {_FIX}")
    return slot.astype(np.int64), weight


def _primitive(doc: _Doc, prim: dict, where: str) -> _Part | None:
    """One primitive as triangles with skin influences; None for points and lines."""
    if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}):
        raise FormatError(
            doc.path,
            f"{where} is Draco-compressed, which is not supported; decompress it first "
            "(gltf-transform copy in.glb out.glb)",
        )
    mode = prim.get("mode", 4)
    if mode not in (4, 5, 6):
        return None
    attrs = prim.get("attributes") or {}
    if "POSITION" not in attrs:
        raise FormatError(doc.path, f"{where} has no POSITION attribute; {_FIX}")
    pos = _accessor(doc, attrs["POSITION"], f"{where} POSITION")
    if pos.shape[1] != 3:
        raise FormatError(doc.path, f"{where} POSITION is not VEC3; {_FIX}")
    slots, weights = _influences(doc, attrs, len(pos), where)
    if "indices" in prim:
        indices = _accessor(doc, prim["indices"], f"{where} indices")[:, 0].astype(np.int64)
    else:
        indices = np.arange(len(pos))
    if np.any(indices >= len(pos)):
        raise FormatError(
            doc.path, f"{where} has vertex indices past its {len(pos)} vertices; {_FIX}"
        )
    return _Part(pos, _triangles(indices, mode), slots, weights)


def _mesh_parts(doc: _Doc, meshes: list[int]) -> list[_Part]:
    parts = []
    for m in meshes:
        mesh = doc.item("meshes", m, "a skinned node")
        for p, prim in enumerate(mesh.get("primitives", [])):
            part = _primitive(doc, prim, f"mesh {m} ({mesh.get('name', '')!r}) primitive {p}")
            if part is not None:
                parts.append(part)
    if not parts:
        raise FormatError(doc.path, f"the skinned meshes {meshes} have no triangles")
    return parts


def _concatenate(parts: list[_Part]) -> _Part:
    """All primitives as one: faces renumbered, influence columns zero-padded to the widest."""
    first = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    width = max(p.slots.shape[1] for p in parts)
    pad = [((0, 0), (0, width - p.slots.shape[1])) for p in parts]
    return _Part(
        np.concatenate([p.positions for p in parts]),
        np.concatenate([p.faces + f for p, f in zip(parts, first)]),
        np.concatenate([np.pad(p.slots, w) for p, w in zip(parts, pad)]),
        np.concatenate([np.pad(p.weights, w) for p, w in zip(parts, pad)]),
    )


def _top_four(
    slots: np.ndarray, weights: np.ndarray, joint_of_slot: np.ndarray, path: Path
) -> tuple[np.ndarray, np.ndarray]:
    """The four largest influences per vertex as skeleton joints, weights summing to one.

    A vertex with no weight at all follows the skeleton root.
    """
    order = np.argsort(-weights, axis=1, kind="stable")[:, :4]
    slots = np.take_along_axis(slots, order, axis=1)
    weights = np.take_along_axis(weights, order, axis=1)
    bad = (slots >= len(joint_of_slot)) & (weights > 0)
    if bad.any():
        raise FormatError(
            path,
            f"a vertex is bound to joint slot {int(slots[bad].max())}, but the skin has "
            f"{len(joint_of_slot)} joints; {_FIX}",
        )
    joints = np.where(weights > 0, joint_of_slot[np.minimum(slots, len(joint_of_slot) - 1)], 0)
    total = weights.sum(axis=1, keepdims=True)
    unbound = total[:, 0] <= 0
    weights[unbound, 0], total[unbound] = 1.0, 1.0
    return joints, weights / total


def _bind_pose(
    doc: _Doc, rig: _Rig, skin: dict, joints: list[int], mesh_world: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations [J, 4] and positions [J, 3] of the skeleton's joints at bind time.

    glTF skins with ``M_j @ IBM_j``, ``M_j`` the joint's world matrix *with* scale; the
    skeleton's transform ``G_j`` has none, so ``M_j = G_j @ S_j``. Vertices are taken into the
    world by ``mesh_world`` (any matrix common to all joints cancels out), which makes the
    bind transform ``G_bind_j = mesh_world @ inv(S_j @ IBM_j)``: rigid for any sensibly
    exported asset. Joints outside the skin keep their rest transform.
    """
    rot, pos = forward_arrays(rig.skeleton, rig.rest_rot[None], rig.skeleton.offsets[None].copy())
    rot, pos = rot[0].copy(), pos[0].copy()
    if "inverseBindMatrices" in skin:
        ibm = _accessor(doc, skin["inverseBindMatrices"], "skin inverseBindMatrices")
        if ibm.shape != (len(joints), 16):
            raise FormatError(
                doc.path,
                f"the skin has {len(joints)} joints but {len(ibm)} inverse bind matrices; {_FIX}",
            )
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major in the file
    else:
        ibm = np.tile(np.eye(4), (len(joints), 1, 1))
    k = np.array([rig.joint_of_node()[n] for n in joints])
    scale = np.concatenate([rig.trans_scale[k] * rig.rest_scale[k], np.ones((len(k), 1))], axis=1)
    bind = mesh_world @ np.linalg.inv(scale[:, :, None] * ibm)
    linear = bind[:, :3, :3]
    off = np.abs(linear.transpose(0, 2, 1) @ linear - np.eye(3)).max(axis=(1, 2))
    if np.any(off > 1e-3) or np.any(np.linalg.det(linear) < 0):
        bad = rig.skeleton.names[k[int(np.argmax(off))]]
        raise FormatError(
            doc.path,
            f"the inverse bind matrix of joint {bad!r} does not match its node's "
            "scale (a bind pose with scale or mirroring is not supported); re-export the rig "
            "with applied scale",
        )
    rot[k], pos[k] = quat.from_matrix(linear), bind[:, :3, 3]
    return rot, pos


def read_skinned_mesh(path: str | os.PathLike) -> SkinnedMesh:
    """The triangles of every mesh drawn with the skin :func:`read_gltf` reads, as one mesh.

    Primitives of all meshes using that skin are concatenated (points and lines are skipped);
    strips and fans become triangles; up to eight influences (``JOINTS_1``) are cut to the four
    largest. Morph targets are not applied. A file without a skinned mesh raises
    :class:`FormatError`.
    """
    path = Path(path)
    with _guard(path):
        doc = _load(path)
        rig = _build_rig(doc)
        skin_index, joints = _pick_skin(doc)
        nodes = doc.items("nodes")
        users = [i for i, n in enumerate(nodes) if n.get("skin") == skin_index and "mesh" in n]
        if not users:
            raise FormatError(
                path,
                f"has no skinned mesh: no node draws a mesh with skin {skin_index} "
                f"({len(joints)} joints); export the character with its mesh parented to the "
                "armature",
            )
        parts = _mesh_parts(doc, list(dict.fromkeys(nodes[u]["mesh"] for u in users)))
        local, faces, slots, weights = _concatenate(parts)
        joint_of_slot = np.array([rig.joint_of_node()[n] for n in joints])
        joint_idx, weights = _top_four(slots, weights, joint_of_slot, path)
        mesh_world = _world_matrix(doc, _parent_of(doc), users[0])
        pos = local @ mesh_world[:3, :3].T + mesh_world[:3, 3]
        bind_rot, bind_pos = _bind_pose(doc, rig, doc.gltf["skins"][skin_index], joints, mesh_world)
        return SkinnedMesh(
            pos.astype(np.float32),
            faces,
            joint_idx,
            weights.astype(np.float32),
            bind_rot,
            bind_pos,
            tuple(rig.skeleton.names),
        )


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------
class _Builder:
    """Appends typed arrays as new accessors, all in one new buffer of the document."""

    def __init__(self, doc: _Doc) -> None:
        self.doc = doc
        self.blob = bytearray()
        self.buffer = len(doc.buffers)

    def add(
        self,
        array: np.ndarray,
        kind: str,
        ctype: int = _FLOAT,
        *,
        minmax: bool = False,
        target: int | None = None,
    ) -> int:
        data = np.ascontiguousarray(array, dtype=_COMPONENT[ctype])
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view: dict[str, Any] = {
            "buffer": self.buffer,
            "byteOffset": len(self.blob),
            "byteLength": data.nbytes,
        }
        if target is not None:
            view["target"] = target
        self.blob.extend(data.tobytes())
        views = self.doc.gltf.setdefault("bufferViews", [])
        views.append(view)
        flat = data.reshape(len(data), -1)
        acc: dict[str, Any] = {
            "bufferView": len(views) - 1,
            "componentType": ctype,
            "count": len(data),
            "type": kind,
        }
        if minmax:
            acc["min"] = [_json_num(x) for x in flat.min(axis=0)]
            acc["max"] = [_json_num(x) for x in flat.max(axis=0)]
        accessors = self.doc.gltf.setdefault("accessors", [])
        accessors.append(acc)
        return len(accessors) - 1

    def finish(self) -> None:
        self.doc.buffers.append(bytes(self.blob))
        self.doc.gltf.setdefault("buffers", []).append({"byteLength": len(self.blob)})


def _json_num(x: Any) -> float | int:
    return int(x) if isinstance(x, (np.integer, int)) else float(x)


def _unique(name: str, taken: set[str] | list[str]) -> str:
    if name not in taken:
        return name
    k = 2
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"


def _add_channels(
    builder: _Builder, anim: dict, node: int, path: str, values: np.ndarray, input_acc: int
) -> None:
    _matrix_to_trs(builder.doc, node)
    kind = "VEC4" if path == "rotation" else "VEC3"
    output = builder.add(values, kind)
    anim["samplers"].append({"input": input_acc, "output": output, "interpolation": "LINEAR"})
    anim["channels"].append(
        {"sampler": len(anim["samplers"]) - 1, "target": {"node": node, "path": path}}
    )


def _matrix_to_trs(doc: _Doc, index: int) -> None:
    """Animated nodes may not use ``matrix``: rewrite it as the same translation/rotation/scale."""
    node = doc.items("nodes")[index]
    if "matrix" not in node:
        return
    t, r, s = _node_trs(doc, index)
    m = np.eye(4)
    m[:3, :3] = quat.to_matrix(r) * s
    m[:3, 3] = t
    given = np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    if np.abs(m - given).max() > 1e-6 * max(1.0, np.abs(given).max()):
        raise FormatError(
            doc.path,
            f"node {index} has a sheared matrix, which cannot be animated; "
            "apply its transform in the authoring tool and export again",
        )
    del node["matrix"]
    node.update(translation=t.tolist(), rotation=quat.to_xyzw(r).tolist(), scale=s.tolist())


def _to_file_rotation(rot: np.ndarray) -> np.ndarray:
    """[F, 4] w x y z -> x y z w, unit and sign-continuous over time."""
    return quat.to_xyzw(quat.make_continuous(quat.normalize(rot)))


def _match_template(motion: Motion, rig: _Rig, template: Path) -> np.ndarray:
    """Template joint index of each motion joint; raises when names or hierarchy differ."""
    names = rig.skeleton.names
    index = {n: j for j, n in enumerate(names)}
    where = "the template's skeleton"
    out = np.empty(motion.skeleton.num_joints, dtype=np.int64)
    for m, name in enumerate(motion.skeleton.names):
        if name not in index:
            raise FormatError(
                template,
                unknown_name("motion joint", name, names, where)
                + "; write without a template or use the asset the motion was read from",
            )
        out[m] = index[name]
        pm, pr = motion.skeleton.parents[m], rig.skeleton.parents[out[m]]
        if (pm < 0) != (pr < 0) or (pm >= 0 and motion.skeleton.names[pm] != names[pr]):
            raise FormatError(
                template,
                f"joint {name!r} has a different parent in the motion than in "
                "the template; the motion belongs to another skeleton",
            )
    return out


_Plan = list[tuple[int, int, bool, bool, np.ndarray]]  # motion joint, node, rot?, trans?, scale


def _write_animation(doc: _Doc, motion: Motion, name: str, plan: _Plan) -> None:
    """Append one animation: LINEAR samplers at the motion's frame times, as ``plan`` says."""
    builder = _Builder(doc)
    times = builder.add(motion.times.astype(np.float32)[:, None], "SCALAR", minmax=True)
    anim: dict[str, Any] = {"name": name, "channels": [], "samplers": []}
    anim["extras"] = {"stylegraft_fps": motion.fps}
    trans = motion.translations_local()
    for m, node, with_rot, with_trans, scale in plan:
        if with_rot:
            rot = _to_file_rotation(motion.rot_local[:, m])
            _add_channels(builder, anim, node, "rotation", rot, times)
        if with_trans:
            _add_channels(builder, anim, node, "translation", trans[:, m] / scale, times)
    builder.finish()
    doc.gltf.setdefault("animations", []).append(anim)


def _template_plan(doc: _Doc, rig: _Rig, motion: Motion) -> _Plan:
    """Which template nodes get rotation / translation channels (see the module docstring)."""
    mapping = _match_template(motion, rig, doc.path)
    trans = motion.translations_local()
    tol = 1e-7 * motion.skeleton.height()
    plan = []
    for m, r in enumerate(mapping):
        dots = np.abs(np.sum(motion.rot_local[:, m] * rig.rest_rot[r], axis=-1))
        at_rest = bool(np.all(dots > 1 - 1e-12))
        differs = bool(np.abs(trans[:, m] - rig.skeleton.offsets[r]).max() > tol)
        if rig.nodes[r] < 0:
            if not at_rest or differs:
                name = motion.skeleton.names[m]
                raise FormatError(doc.path, f"the motion moves {name!r}, which has no node")
            continue
        with_rot = bool(rig.is_skin_joint[r]) or not at_rest
        with_trans = differs or (m > 0 and bool(motion.skeleton.has_position_channels[m]))
        plan.append((m, int(rig.nodes[r]), with_rot, with_trans, rig.trans_scale[r]))
    return plan


def _new_plan(motion: Motion) -> _Plan:
    """Without template: every rotation; the root's, animated and changed translations."""
    skel, trans = motion.skeleton, motion.translations_local()
    tol = 1e-7 * skel.height()
    differs = np.abs(trans - skel.offsets).max(axis=(0, 2)) > tol
    animated = skel.has_position_channels & (motion.pos_local is not None)
    with_trans = differs | animated
    with_trans[0] = True
    return [(j, j, True, bool(with_trans[j]), np.ones(3)) for j in range(len(skel))]


def _new_document(motion: Motion, name: str) -> _Doc:
    """A minimal asset: joint nodes, end-site nodes, a skin, a bone mesh and the animation."""
    skel = motion.skeleton
    doc = _Doc(Path("."), {"asset": {"version": "2.0", "generator": "stylegraft"}})
    nodes = _skeleton_nodes(skel)
    doc.gltf["nodes"] = nodes
    builder = _Builder(doc)
    rest = forward_arrays(skel, quat.identity((1, len(skel))), skel.offsets[None].copy())[1][0]
    ibm = np.tile(np.eye(4), (len(skel), 1, 1))
    ibm[:, 3, :3] = -rest  # column-major: the translation is the last column
    skin = {"joints": list(range(len(skel))), "skeleton": 0}
    skin["inverseBindMatrices"] = builder.add(ibm.reshape(-1, 16), "MAT4")
    doc.gltf["skins"] = [skin]
    roots = [0]
    mesh = _bone_mesh(builder, skel, rest)
    if mesh is not None:
        doc.gltf["meshes"] = [mesh]
        nodes.append({"name": f"{name}_mesh", "mesh": 0, "skin": 0})
        roots.append(len(nodes) - 1)
    builder.finish()
    doc.gltf["scenes"] = [{"nodes": roots}]
    doc.gltf["scene"] = 0
    _write_animation(doc, motion, name, _new_plan(motion))
    return doc


def _skeleton_nodes(skel: Skeleton) -> list[dict[str, Any]]:
    """One node per joint (index = joint index), then one ``<parent>_end`` node per end site."""
    nodes: list[dict[str, Any]] = [{"name": n} for n in skel.names]
    for j, offset in enumerate(skel.offsets):
        if np.any(offset != 0):
            nodes[j]["translation"] = [float(x) for x in offset]
        if j > 0:
            nodes[skel.parents[j]].setdefault("children", []).append(j)
    taken = set(skel.names)
    for p, offset in zip(skel.end_site_parents, skel.end_site_offsets):
        end_name = _unique(f"{skel.names[p]}_end", taken)
        taken.add(end_name)
        nodes[p].setdefault("children", []).append(len(nodes))
        nodes.append({"name": end_name, "translation": [float(x) for x in offset]})
    return nodes


def _bone_mesh(builder: _Builder, skel: Skeleton, rest: np.ndarray) -> dict | None:
    """One thin triangle per bone, bound rigidly to the bone's parent joint."""
    child = np.arange(1, len(skel))
    parent = skel.parents[child]
    bone = rest[child] - rest[parent]
    length = np.linalg.norm(bone, axis=1)
    ok = length > 1e-6 * skel.height()
    if not ok.any():
        return None
    child, parent, bone, length = child[ok], parent[ok], bone[ok], length[ok]
    axis = np.eye(3)[np.argmin(np.abs(bone), axis=1)]
    side = quat.cross(bone, axis)
    side *= (0.1 * length / np.linalg.norm(side, axis=1))[:, None]
    pos = np.stack([rest[parent], rest[child], rest[parent] + side], axis=1).reshape(-1, 3)
    joints = np.zeros((len(pos), 4), dtype=np.uint16)
    joints[:, 0] = np.repeat(parent, 3)
    weights = np.zeros((len(pos), 4))
    weights[:, 0] = 1.0
    attributes = {
        "POSITION": builder.add(pos, "VEC3", minmax=True, target=34962),
        "JOINTS_0": builder.add(joints, "VEC4", _USHORT, target=34962),
        "WEIGHTS_0": builder.add(weights, "VEC4", target=34962),
    }
    return {"name": "bones", "primitives": [{"attributes": attributes, "mode": 4}]}


def _pack(doc: _Doc, out: Path, binary: bool) -> bytes:
    """Merge every buffer (and, for .glb, every image) into one, then serialise."""
    gltf, blob, bases = doc.gltf, bytearray(), []
    for data in doc.buffers:
        blob.extend(b"\0" * (-len(blob) % 4))
        bases.append(len(blob))
        blob.extend(data)
    for view in gltf.get("bufferViews", []):
        view["byteOffset"] = view.get("byteOffset", 0) + bases[view["buffer"]]
        view["buffer"] = 0
    for i, image in enumerate(gltf.get("images", [])):
        _relocate_image(doc, i, image, out, binary, blob)
    blob.extend(b"\0" * (-len(blob) % 4))
    if blob:
        gltf["buffers"] = [{"byteLength": len(blob)}]
    else:
        gltf.pop("buffers", None)
    if not binary:
        if blob:
            gltf["buffers"][0]["uri"] = (
                "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
            )
        return json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text = json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), _CHUNK_JSON) + text
    if blob:
        chunks += struct.pack("<II", len(blob), _CHUNK_BIN) + bytes(blob)
    return struct.pack("<4sII", _GLB_MAGIC, 2, 12 + len(chunks)) + chunks


def _relocate_image(
    doc: _Doc, i: int, image: dict, out: Path, binary: bool, blob: bytearray
) -> None:
    """Embed an image given by URI (always for .glb; for .gltf when its relative path breaks)."""
    uri = image.get("uri")
    if uri is None or (not binary and uri.startswith("data:")):
        return
    if (
        not binary
        and (out.parent / unquote(uri)).resolve() == (doc.path.parent / unquote(uri)).resolve()
    ):
        return
    data = _read_uri(doc.path, uri, f"image {i}")
    mime = image.get("mimeType") or _mime(uri)
    if not binary:
        image["uri"] = f"data:{mime};base64," + base64.b64encode(data).decode()
        return
    blob.extend(b"\0" * (-len(blob) % 4))
    views = doc.gltf.setdefault("bufferViews", [])
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
    blob.extend(data)
    del image["uri"]
    image["bufferView"], image["mimeType"] = len(views) - 1, mime


def _mime(uri: str) -> str:
    if uri.startswith("data:"):
        return uri[5:].split(";")[0].split(",")[0] or "application/octet-stream"
    ext = uri.rsplit(".", 1)[-1].lower()
    return {
        "jpg": "image/jpeg",
        "jpeg": "image/jpeg",
        "png": "image/png",
        "webp": "image/webp",
        "ktx2": "image/ktx2",
    }.get(ext, "application/octet-stream")


def write_gltf(
    motion: Motion,
    path: str | os.PathLike,
    template: str | os.PathLike | None = None,
    animation_name: str | None = None,
) -> None:
    """Write ``motion`` as a .glb or .gltf (by suffix), atomically.

    With ``template`` (the asset the motion was read from) a copy of it gets one new animation,
    everything else untouched; without, a minimal skinned asset is written. The animation is
    named ``animation_name`` or ``motion.name`` or ``"stylegraft"``, with ``_2``, ``_3``...
    appended when the template already has an animation of that name.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gltf", ".glb"):
        raise FormatError(path, f"a glTF file must end in .gltf or .glb, not {suffix!r}")
    name = animation_name or motion.name or "stylegraft"
    if template is None:
        doc = _new_document(motion, name)
    else:
        template = Path(template)
        if path.resolve() == template.resolve():
            raise FormatError(path, "refusing to overwrite the template; write to another file")
        with _guard(template):
            doc = _load(template)
            rig = _build_rig(doc)
            plan = _template_plan(doc, rig, motion)
            _write_animation(doc, motion, _unique(name, _animation_names(doc)), plan)
    with _guard(template or path):
        data = _pack(doc, path, binary=suffix == ".glb")
    with atomic_write(path, "wb") as fh:
        fh.write(data)
