"""Regenerate the glTF fixtures of tests/test_gltf.py: ``python tests/data/gltf/make_fixtures.py``.

Written by hand with json + struct (not with stylegraft's writer) so that they test the reader
independently. The rig, ``chain``:

    Scene (matrix: translate (1, 0, 0.5), 30 deg about Y)      non-joint ancestor, kept
      Armature (-90 deg about X, scale 2)                      non-joint ancestor, kept
        hip            (skin joint; translation animated, STEP)
          spine        (rotation CUBICSPLINE)
            head       (scale (1, 1.5, 0.5); rotation LINEAR)
              head_end (non-joint leaf: an end site)
          tail         (rotation, 16-bit normalised, in "Grow")

Animations: "Wave" (CUBICSPLINE, STEP, LINEAR, and a scale channel of ones) and "Grow" (a real
scale channel on hip, which stylegraft ignores with a warning).
"""

from __future__ import annotations

import base64
import copy
import json
import math
import struct
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _qx(deg: float) -> list[float]:
    h = math.radians(deg) / 2
    return [math.sin(h), 0.0, 0.0, math.cos(h)]


def _qz(deg: float) -> list[float]:
    h = math.radians(deg) / 2
    return [0.0, 0.0, math.sin(h), math.cos(h)]


class Blob:
    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(
        self, values, kind: str, ctype: int = 5126, normalized: bool = False, minmax: bool = False
    ) -> int:
        fmt = {5126: "<f4", 5122: "<i2"}[ctype]
        arr = np.asarray(values, dtype=fmt)
        self.data += b"\0" * (-len(self.data) % 4)
        self.views.append({"buffer": 0, "byteOffset": len(self.data), "byteLength": arr.nbytes})
        self.data += arr.tobytes()
        acc = {
            "bufferView": len(self.views) - 1,
            "componentType": ctype,
            "count": len(arr),
            "type": kind,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = arr.reshape(len(arr), -1).astype(float)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1


def chain() -> tuple[dict, bytes]:
    """The chain rig as (glTF JSON without buffer uri, buffer bytes)."""
    b = Blob()
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    scene_matrix = [c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, 1.0, 0.0, 0.5, 1]  # column-major
    nodes = [
        {"name": "Scene", "matrix": scene_matrix, "children": [1]},
        {"name": "Armature", "rotation": _qx(-90), "scale": [2.0, 2.0, 2.0], "children": [2]},
        {"name": "hip", "translation": [0.0, 1.0, 0.0], "children": [3, 5]},
        {"name": "spine", "translation": [0.0, 0.5, 0.0], "rotation": _qx(10), "children": [4]},
        {"name": "head", "translation": [0.0, 0.4, 0.0], "scale": [1.0, 1.5, 0.5], "children": [6]},
        {"name": "tail", "translation": [0.0, -0.2, -0.3], "rotation": _qx(150)},
        {"name": "head_end", "translation": [0.0, 0.2, 0.1]},
    ]
    # Wave: spine CUBICSPLINE rotation, hip STEP translation, head LINEAR rotation, hip scale ones.
    t3 = b.add([[0.0], [0.5], [1.0]], "SCALAR", minmax=True)
    spine = []
    for deg, tan in (
        (0, [0.1, 0.0, 0.3, 0.0]),
        (40, [0.4, 0.2, -0.3, 0.1]),
        (10, [0.0, -0.2, 0.0, 0.0]),
    ):
        spine += [tan, _qz(deg), [-x for x in tan]]  # in-tangent, value, out-tangent
    spine_out = b.add(spine, "VEC4")
    t5 = b.add([[0.0], [0.25], [0.5], [0.75], [1.0]], "SCALAR", minmax=True)
    hip_out = b.add(
        [[0, 1, 0], [0.1, 1.05, 0], [0.2, 1.0, 0.05], [0.3, 0.95, 0], [0.4, 1.0, 0]], "VEC3"
    )
    head_out = b.add([_qx(0), _qx(20), _qx(-15), _qz(25), _qx(0)], "VEC4")
    ones = b.add([[1.0, 1.0, 1.0]] * 5, "VEC3")
    wave = {
        "name": "Wave",
        "samplers": [
            {"input": t3, "output": spine_out, "interpolation": "CUBICSPLINE"},
            {"input": t5, "output": hip_out, "interpolation": "STEP"},
            {"input": t5, "output": head_out},
            {"input": t5, "output": ones},
        ],
        "channels": [
            {"sampler": 0, "target": {"node": 3, "path": "rotation"}},
            {"sampler": 1, "target": {"node": 2, "path": "translation"}},
            {"sampler": 2, "target": {"node": 4, "path": "rotation"}},
            {"sampler": 3, "target": {"node": 2, "path": "scale"}},
        ],
    }
    # Grow: hip scale 1 -> 2 (ignored with a warning), tail rotation as normalised int16.
    t2 = b.add([[0.0], [0.5]], "SCALAR", minmax=True)
    grow_out = b.add([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]], "VEC3")
    tail_q = np.round(np.array([_qx(150), _qx(120)]) * 32767).astype(int)
    tail_out = b.add(tail_q, "VEC4", ctype=5122, normalized=True)
    grow = {
        "name": "Grow",
        "samplers": [{"input": t2, "output": grow_out}, {"input": t2, "output": tail_out}],
        "channels": [
            {"sampler": 0, "target": {"node": 2, "path": "scale"}},
            {"sampler": 1, "target": {"node": 5, "path": "rotation"}},
        ],
    }
    data = bytes(b.data + b"\0" * (-len(b.data) % 4))
    gltf = {
        "asset": {"version": "2.0", "generator": "stylegraft tests/data/gltf/make_fixtures.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "skins": [{"joints": [2, 3, 4, 5], "skeleton": 2}],
        "animations": [wave, grow],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": len(data)}],
    }
    return gltf, data


def glb(gltf: dict, data: bytes) -> bytes:
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    body = (
        struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(data), 0x004E4942)
        + data
    )
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def write(name: str, gltf: dict) -> None:
    (HERE / name).write_text(json.dumps(gltf, indent=1) + "\n")


def main() -> None:
    gltf, data = chain()
    embedded = copy.deepcopy(gltf)
    embedded["buffers"][0]["uri"] = (
        "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    )
    write("chain.gltf", embedded)
    external = copy.deepcopy(gltf)
    external["buffers"][0]["uri"] = "chain_external.bin"
    write("chain_external.gltf", external)
    (HERE / "chain_external.bin").write_bytes(data)
    static = copy.deepcopy(embedded)
    del static["animations"]
    write("chain_static.gltf", static)
    no_skin = copy.deepcopy(embedded)
    del no_skin["skins"]
    write("broken_no_skin.gltf", no_skin)
    out_of_range = copy.deepcopy(embedded)
    out_of_range["accessors"][out_of_range["animations"][0]["samplers"][0]["output"]]["count"] = 900
    write("broken_accessor_range.gltf", out_of_range)
    missing = copy.deepcopy(embedded)
    missing["animations"][0]["samplers"][1]["output"] = 999
    write("broken_sampler_accessor.gltf", missing)
    text = json.dumps(embedded, indent=1)
    (HERE / "broken_syntax.gltf").write_text(text.replace('"nodes": [', '"nodes" [', 1))
    (HERE / "chain.glb").write_bytes(glb(gltf, data))
    (HERE / "broken_truncated.glb").write_bytes(glb(gltf, data)[:-200])
    rng = np.random.default_rng(7)
    (HERE / "broken_garbage.glb").write_bytes(rng.integers(0, 256, 512, dtype=np.uint8).tobytes())


if __name__ == "__main__":
    main()
