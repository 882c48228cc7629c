"""Style files: extracted features saved once and reused on any target (the paper's third
contribution). One JSON document: format version, provenance (input file hashes, parameters),
the source groups with their representative vectors, and the feature arrays as nested lists —
readable anywhere, no pickle.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ProjectError
from .features import AmplitudeFeature, GroupStyle, JointAmplitude, PositionalFeature, Style
from .io import atomic_write

FORMAT = "stylegraft-style"
VERSION = 1


def _arr(x: np.ndarray) -> list:
    return np.round(np.asarray(x, dtype=float), 9).tolist()


def style_to_dict(style: Style) -> dict[str, Any]:
    groups = {}
    for name, g in style.groups.items():
        d: dict[str, Any] = {"joints": list(g.joints), "features": list(g.features), "base": g.base,
                             "lead": g.lead, "window_s": list(g.window_s) if g.window_s else None}
        if g.position is not None:
            p = g.position
            d["position"] = {k: _arr(getattr(p, k)) for k in
                             ("direction", "length_ratio", "neutral_direction", "mean_neutral",
                              "mean_styled", "rest_direction")}
        if g.amplitude is not None:
            a = g.amplitude
            d["amplitude"] = {
                "ratio": a.ratio, "offset_rad": a.offset_rad, "offset_relative": a.offset_relative,
                "axis_heading": _arr(a.axis_heading),
                "joints": [{"joint": j.joint, "axis_local": _arr(j.axis_local), "ref_rot": _arr(j.ref_rot),
                            "range_neutral_rad": j.range_neutral_rad, "range_styled_rad": j.range_styled_rad,
                            "mid_neutral_rad": j.mid_neutral_rad, "mid_styled_rad": j.mid_styled_rad}
                           for j in a.joints]}
        groups[name] = d
    return {"format": FORMAT, "version": VERSION, "provenance": style.provenance, "fps": style.fps,
            "num_frames": style.num_frames, "cyclic": style.cyclic,
            "lateral_axis": _arr(style.lateral_axis), "timing_curve": _arr(style.timing_curve),
            "groups": groups}


def style_from_dict(d: dict[str, Any], where: str = "style") -> Style:
    if d.get("format") != FORMAT:
        raise ProjectError(f"{where}: not a stylegraft style file (format {d.get('format')!r})")
    if d.get("version") != VERSION:
        raise ProjectError(f"{where}: style format version {d.get('version')} is not supported "
                           f"(this stylegraft reads version {VERSION}); extract the style again")
    try:
        groups = {n: _group_from(n, g) for n, g in d["groups"].items()}
        fps, num_frames = float(d["fps"]), int(d["num_frames"])
        if not (np.isfinite(fps) and fps > 0 and num_frames > 0):
            raise ValueError(f"fps {fps} and num_frames {num_frames} must be positive")
        return Style(groups, fps, num_frames, bool(d["cyclic"]),
                     _array(d["lateral_axis"], (3,), "lateral_axis"),
                     _array(d["timing_curve"], (None, 2), "timing_curve"),
                     dict(d.get("provenance", {})))
    except (KeyError, TypeError, ValueError) as exc:
        raise ProjectError(f"{where}: style file is damaged ({exc!r}); extract the style again") from None


_POSITION_SHAPES = {"direction": (None, 3), "length_ratio": (None,), "neutral_direction": (None, 3),
                    "mean_neutral": (3,), "mean_styled": (3,), "rest_direction": (3,)}


def _array(value: Any, shape: tuple[int | None, ...], what: str) -> np.ndarray:
    """A finite float array of the given shape (None: any length); ValueError names ``what``."""
    a = np.array(value, dtype=float)
    if a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape)) \
            or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: expected finite numbers of shape {list(shape)}, got shape {list(a.shape)}")
    return a


def _group_from(name: str, g: dict[str, Any]) -> GroupStyle:
    pos = amp = None
    if g.get("position"):
        at = f"groups.{name}.position"
        pos = PositionalFeature(**{k: _array(v, _POSITION_SHAPES[k], f"{at}.{k}") if k in _POSITION_SHAPES
                                   else v for k, v in g["position"].items()})
        if not len(pos.direction) == len(pos.length_ratio) == len(pos.neutral_direction) > 0:
            raise ValueError(f"{at}: direction, length_ratio and neutral_direction need the same frames")
    if g.get("amplitude"):
        a, at = g["amplitude"], f"groups.{name}.amplitude"
        joints = tuple(JointAmplitude(j["joint"], _array(j["axis_local"], (3,), f"{at}.axis_local"),
                                      _array(j["ref_rot"], (4,), f"{at}.ref_rot"),
                                      float(j["range_neutral_rad"]), float(j["range_styled_rad"]),
                                      float(j["mid_neutral_rad"]), float(j["mid_styled_rad"])) for j in a["joints"])
        amp = AmplitudeFeature(float(a["ratio"]), float(a["offset_rad"]), float(a["offset_relative"]),
                               _array(a["axis_heading"], (3,), f"{at}.axis_heading"), joints)
    window = tuple(g["window_s"]) if g.get("window_s") else None
    return GroupStyle(name, tuple(g["joints"]), tuple(g["features"]), g.get("base"), g.get("lead"),
                      window, pos, amp)


def save_style(style: Style, path: str | os.PathLike) -> None:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        json.dump(style_to_dict(style), fh, separators=(",", ":"))


def load_style(path: str | os.PathLike) -> Style:
    path = Path(path)
    if not path.is_file():
        raise ProjectError(f"{path}: no such style file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProjectError(f"{path}: not a JSON style file ({exc})") from None
    if not isinstance(data, dict):
        raise ProjectError(f"{path}: not a stylegraft style file")
    return style_from_dict(data, where=str(path))
