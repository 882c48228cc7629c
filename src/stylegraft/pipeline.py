"""The one place where the stages meet: the CLI and the studio are thin clients of this module."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .io import load_motion, save_motion
from .motion import Motion


def inspect_file(path: str | os.PathLike, animation: str | None = None) -> dict[str, Any]:
    """Everything ``stylegraft inspect`` reports about a motion file, as plain data."""
    path = Path(path)
    motion = load_motion(path, animation=_animation_key(animation))
    sk = motion.skeleton
    info: dict[str, Any] = {
        "file": str(path),
        "format": path.suffix.lower().lstrip("."),
        "name": motion.name,
        "joints": sk.num_joints,
        "joint_names": list(sk.names),
        "parents": sk.parents.tolist(),
        "end_sites": int(len(sk.end_site_parents)),
        "frames": motion.num_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "channels": [list(c) for c in sk.channels],
        "limb_chains": [[sk.names[j] for j in c] for c in sk.limb_chains()],
        "height": sk.height(),
    }
    if info["format"] in ("glb", "gltf"):
        from .io.gltf import list_animations

        info["animations"] = list_animations(path)
    return info


def convert_file(src: str | os.PathLike, dst: str | os.PathLike, animation: str | None = None) -> list[str]:
    """Convert between BVH and glTF; returns notes on what the output format cannot carry."""
    src, dst = Path(src), Path(dst)
    motion = load_motion(src, animation=_animation_key(animation))
    notes = []
    s_fmt, d_fmt = src.suffix.lower(), dst.suffix.lower()
    if s_fmt == ".bvh" and d_fmt in (".glb", ".gltf"):
        notes.append("glTF has no BVH channel layout or Euler order; end sites become leaf nodes")
        notes.append("no mesh: the glTF holds the skeleton (nodes + skin) and the animation only")
    if s_fmt in (".glb", ".gltf") and d_fmt == ".bvh":
        notes.append("BVH carries no mesh, skin, materials or other animations; only this clip")
        notes.append("rest rotations of glTF nodes are baked into the animated rotations")
    save_motion(motion, dst)
    return notes


def write_creature(name: str, path: str | os.PathLike, frames: int | None = None) -> Motion:
    """Build a test creature and write it as BVH or glTF."""
    from .creatures import make_creature

    motion = make_creature(name, frames=frames)
    save_motion(motion, path)
    return motion


def _animation_key(animation: str | None) -> str | int | None:
    return int(animation) if animation is not None and animation.isdigit() else animation
