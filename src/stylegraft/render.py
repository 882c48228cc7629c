"""Side-by-side skeleton drawings: videos (.mp4, .gif) and contact sheets (.png) of motions.

Each clip gets one panel per view (``side``, ``front``): bones as lines, joints as dots, the
groups of body parts in the colours of the paper's Figure 6 (a target group takes the colour of
the source group that drives it), a ground grid fixed in the world, a camera that follows the
character's root, a title and a legend; a time bar runs under all panels.

Conventions: world positions ``pos_world [F, P, 3]`` are in the file's units with Y up; every
panel is scaled to its own character (a BVH in centimetres and a glTF in metres look the same
size). Pixel coordinates ``uv [F, P, 2]`` have the origin at the panel's top-left, v down.
Frames are drawn with Pillow and piped to the ffmpeg that ships with ``imageio-ffmpeg``.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from scipy.ndimage import gaussian_filter1d

from . import quat
from .errors import StylegraftError
from .groups import UP, body_root, forward_axis, heading_rotation
from .kinematics import end_site_positions, forward
from .motion import Motion

VIEWS = ("side", "front")
RENDER_SUFFIXES = (".mp4", ".gif", ".png")

BACKGROUND = (247, 246, 242)
GRID = (214, 211, 202)
GRID_AXIS = (190, 186, 175)
BONE = (70, 72, 80)
TEXT = (40, 40, 46)
BAR_BACK = (226, 224, 218)
BAR_FILL = (70, 110, 180)
# Group colours (Figure 6 style): distinct, saturated, none close to the grey bones or the grid.
PALETTE = (
    (230, 80, 40),  # vermilion
    (30, 130, 220),  # blue
    (40, 170, 80),  # green
    (200, 50, 170),  # magenta
    (240, 170, 0),  # amber
    (0, 170, 180),  # teal
    (140, 80, 210),  # violet
    (150, 100, 40),  # brown
    (250, 110, 140),  # pink
    (110, 140, 20),  # olive
)

ELEVATION_DEG = 14.0
FOLLOW_SMOOTH_S = 0.5  # the camera follows the root's horizontal path, low-passed by this much
DEPTH_FADE = 0.45  # the farthest bone is blended this far towards the background


class RenderError(StylegraftError):
    """A render request that cannot be carried out (bad suffix, view, size, clip)."""


# -- what to draw -----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Clip:
    """One motion to draw: its title and a colour per joint (``None`` rows are plain bones)."""

    motion: Motion
    title: str
    joint_colour: tuple[tuple[int, int, int] | None, ...] = ()
    legend: tuple[tuple[str, tuple[int, int, int]], ...] = ()

    def colours(self) -> list[tuple[int, int, int] | None]:
        j = self.motion.skeleton.num_joints
        return list(self.joint_colour) if self.joint_colour else [None] * j


def colour_groups(
    joint_names: Sequence[str],
    groups: dict[str, Sequence[str]],
    colour_of: dict[str, tuple[int, int, int]],
) -> tuple[tuple[int, int, int] | None, ...]:
    """A colour per joint from named groups of joint names; where groups overlap the smaller
    (more specific) group wins, as a head inside a torso stays the head's colour."""
    index = {n: i for i, n in enumerate(joint_names)}
    out: list[tuple[int, int, int] | None] = [None] * len(joint_names)
    for name in sorted(groups, key=lambda g: -len(groups[g])):
        for joint in groups[name]:
            if joint in index and name in colour_of:
                out[index[joint]] = colour_of[name]
    return tuple(out)


def project_colours(
    project: Any,
) -> tuple[dict[str, tuple[int, int, int]], dict[str, tuple[int, int, int]], dict[str, str]]:
    """``(source colours, target colours, target -> driving source)`` of a project's groups.

    Source groups are coloured in mapping order; a target group takes the colour of the first
    source group mapped onto it (two dragon wings driven by one source arm share a colour, as in
    Figure 6); unmapped groups get the next colours.
    """
    order: list[str] = []
    driver: dict[str, str] = {}
    for m in project.mapping:
        if m.source not in order:
            order.append(m.source)
        for t in m.target:
            driver.setdefault(t, m.source)
    if project.source is not None:
        order += [g for g in project.source.groups if g not in order]
    src = {g: PALETTE[i % len(PALETTE)] for i, g in enumerate(order)}
    tgt: dict[str, tuple[int, int, int]] = {}
    extra = len(order)
    for g in project.target.groups:
        if g in driver and driver[g] in src:
            tgt[g] = src[driver[g]]
        else:
            tgt[g] = PALETTE[extra % len(PALETTE)]
            extra += 1
    return src, tgt, driver


def source_group_joints(project: Any, style: Any = None) -> dict[str, list[str]]:
    """The source groups' joint names (from the project, or from its style file)."""
    if project.source is not None:
        return {n: list(g.joints) for n, g in project.source.groups.items()}
    if style is not None:
        return {n: list(g.joints) for n, g in style.groups.items()}
    return {}


def clip_for(
    motion: Motion, title: str, project: Any = None, side: str | None = None, style: Any = None
) -> Clip:
    """A clip coloured by the project's ``side`` (``"source"`` or ``"target"``) groups."""
    if project is None or side is None:
        return Clip(motion, title)
    src_c, tgt_c, driver = project_colours(project)
    if side == "source":
        groups = source_group_joints(project, style)
        colours, legend = src_c, tuple((g, src_c[g]) for g in groups if g in src_c)
    else:
        groups = {n: list(g.joints) for n, g in project.target.groups.items()}
        colours = tgt_c
        legend = tuple((f"{g} (from {driver[g]})" if g in driver else g, tgt_c[g]) for g in groups)
    return Clip(motion, title, colour_groups(motion.skeleton.names, groups, colours), legend)


def guess_side(project: Any, motion: Motion, path: Path | None = None) -> str | None:
    """Which of a project's group sets belongs to a clip: by file path, else by joint names."""
    if path is not None:
        p = os.path.normpath(Path(path).resolve())
        side_of = {
            os.path.normpath(project.resolve(project.target.motion)): "target",
            os.path.normpath(project.output_path()): "target",
        }
        if project.source is not None:
            side_of[os.path.normpath(project.resolve(project.source.neutral))] = "source"
            side_of[os.path.normpath(project.resolve(project.source.styled))] = "source"
        if p in side_of:
            return side_of[p]
    names = set(motion.skeleton.names)
    if all(set(g.joints) <= names for g in project.target.groups.values()):
        return "target"
    if project.source is not None and all(
        set(g.joints) <= names for g in project.source.groups.values()
    ):
        return "source"
    return None


def load_clips(
    paths: Sequence[str | os.PathLike],
    project: Any = None,
    animation: str | None = None,
    titles: Sequence[str] | None = None,
) -> list[Clip]:
    """Read motion files as clips, coloured by the project's groups where they fit."""
    from .io import load_motion

    clips = []
    for k, path in enumerate(paths):
        path = Path(path)
        anim: str | int | None = animation
        if path.suffix.lower() in (".glb", ".gltf") and anim is None and project is not None:
            from .plots import output_animation

            same = os.path.normpath(path.resolve()) == os.path.normpath(project.output_path())
            anim = output_animation(project) if same else project.target.animation
        if isinstance(anim, str) and anim.isdigit():
            anim = int(anim)
        motion = load_motion(
            path, animation=anim if path.suffix.lower() in (".glb", ".gltf") else None
        )
        title = titles[k] if titles and k < len(titles) else path.name
        side = guess_side(project, motion, path) if project is not None else None
        clips.append(clip_for(motion, title, project, side))
    return clips


# -- geometry ---------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Figure:
    """A clip's drawable points: joints then end sites, ``parents [P]`` (-1 for the root)."""

    pos_world: np.ndarray  # [F, P, 3]
    parents: np.ndarray  # [P]
    colour: list[tuple[int, int, int] | None]  # [P] joint colour
    bone_colour: list[tuple[int, int, int] | None]  # [P] colour of the bone into each point
    root_path: np.ndarray  # [F, 3] body root
    forward_world: np.ndarray  # [3] horizontal unit travel/facing direction
    floor: float
    num_joints: int  # points [0, num_joints) are joints, the rest end sites


_FIGURES: weakref.WeakKeyDictionary[Clip, Figure] = weakref.WeakKeyDictionary()


def figure_of(clip: Clip) -> Figure:
    """World positions of joints and end sites, their bone colours and the facing direction
    (computed once per clip)."""
    if clip not in _FIGURES:
        _FIGURES[clip] = _figure_of(clip)
    return _FIGURES[clip]


def _figure_of(clip: Clip) -> Figure:
    m = clip.motion
    sk = m.skeleton
    rot_world, pos_world = forward(m)
    root = body_root(m)
    # Static dummy joints above the body root (a reference node at the origin) are not drawn.
    body = sk.subtree(root)
    new_index = np.full(sk.num_joints, -1)
    new_index[body] = np.arange(len(body))
    ends = np.nonzero(new_index[sk.end_site_parents] >= 0)[0]
    end_pos = end_site_positions(sk, rot_world, pos_world)[:, ends]
    pts = np.concatenate([pos_world[:, body], end_pos], axis=1)
    parents = np.concatenate(
        [new_index[np.maximum(sk.parents[body], 0)], new_index[sk.end_site_parents[ends]]]
    )
    parents[0] = -1
    jc = clip.colours()
    colour = [jc[j] for j in body] + [jc[p] for p in sk.end_site_parents[ends]]
    nj = len(body)
    bone: list[tuple[int, int, int] | None] = [None] * len(parents)
    for i, p in enumerate(parents):
        if p < 0:
            continue
        if i >= nj:
            bone[i] = colour[p]
        elif colour[i] is not None and colour[i] == colour[p]:
            bone[i] = colour[i]
    heading = heading_rotation(rot_world[:, root])
    travel = pos_world[-1, root] - pos_world[0, root]
    travel[1] = 0.0
    extent = float(np.ptp(pts.reshape(-1, 3), axis=0).max()) or 1.0
    if np.linalg.norm(travel) > 0.25 * extent:
        fwd = travel
    else:
        fwd = _stance_direction(pts, pos_world[:, root])
        if fwd is None:
            fwd = quat.rotate(heading[len(heading) // 2], forward_axis(pos_world, heading, root))
        fwd[1] = 0.0
    n = np.linalg.norm(fwd)
    fwd = fwd / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    return Figure(pts, parents, colour, bone, pos_world[:, root], fwd, float(pts[..., 1].min()), nj)


def _stance_direction(pts: np.ndarray, root_path: np.ndarray) -> np.ndarray | None:
    """Facing of a character walking in place: points on the ground slide backwards relative to
    the root, so forward is against their mean horizontal velocity (``None`` if nothing does)."""
    h = pts[..., 1]
    span = float(np.ptp(h)) or 1.0
    low = h - h.min() < 0.05 * span
    both = low[1:] & low[:-1]
    if both.sum() < 4:
        return None
    vel = np.diff(pts - root_path[:, None], axis=0)[both]
    v = -vel.mean(axis=0)
    v[1] = 0.0
    if np.linalg.norm(v) < 1e-3 * span / max(len(pts), 1):
        return None
    return v


@dataclass(frozen=True, eq=False)
class Camera:
    """A perspective camera riding along with a character's root: fixed direction and zoom."""

    follow: np.ndarray  # [F, 3] point the camera rides with (horizontal root path, floor height)
    eye: np.ndarray  # [3] eye relative to ``follow``
    right: np.ndarray  # [3] world axes of the image
    up: np.ndarray
    back: np.ndarray
    focal_px: float
    centre_px: tuple[float, float]
    grid_step: float
    grid_radius: float

    def camera_coords(self, pos_world: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """[..., 3] (x right, y up, z depth in front) of ``pos_world [len(frames), P, 3]``."""
        rel = pos_world - self.follow[frames][:, None] - self.eye
        return np.stack([rel @ self.right, rel @ self.up, -(rel @ self.back)], axis=-1)

    def project(self, pos_world: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(uv [F, P, 2] pixels, depth [F, P])``."""
        c = self.camera_coords(pos_world, frames)
        z = np.maximum(c[..., 2], 1e-9)
        u = self.centre_px[0] + self.focal_px * c[..., 0] / z
        v = self.centre_px[1] - self.focal_px * c[..., 1] / z
        return np.stack([u, v], axis=-1), c[..., 2]


def _nice_step(x: float) -> float:
    """1, 2 or 5 times a power of ten, near ``x``."""
    p = 10 ** np.floor(np.log10(x))
    return float(min((1, 2, 5, 10), key=lambda k: abs(np.log(k * p / x))) * p)


def _follow_path(fig: Figure, fps: float) -> np.ndarray:
    """[F, 3] the root's horizontal path, low-passed, at floor height."""
    sigma = FOLLOW_SMOOTH_S * fps
    follow = fig.root_path.copy()
    if len(follow) > 1 and sigma > 0.3:
        follow = gaussian_filter1d(follow, sigma, axis=0, mode="nearest")
    follow[:, 1] = fig.floor
    return follow


def make_cameras(
    figs: Sequence[Figure],
    fps: Sequence[float],
    view: str,
    width: int,
    height: int,
    top_px: int,
    margin_px: int,
) -> list[Camera]:
    """Cameras for panels of one character (one skeleton), placed from the side or the front,
    each riding with its own clip's root but all with one distance and zoom, so that every frame
    of every clip fits inside ``(margin, top) .. (width - margin, height - margin)`` and the
    clips stay comparable in size."""
    if view not in VIEWS:
        raise RenderError(f"unknown view {view!r}; use one of {', '.join(VIEWS)}")
    follows = [_follow_path(f, r) for f, r in zip(figs, fps)]
    rel = np.concatenate(
        [(f.pos_world - fo[:, None]).reshape(-1, 3) for f, fo in zip(figs, follows)]
    )
    lo, hi = rel.min(0), rel.max(0)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2 or 1.0
    lateral = np.cross(UP, figs[0].forward_world)
    horizontal = -lateral if view == "side" else figs[0].forward_world
    el = np.radians(ELEVATION_DEG)
    back = np.cos(el) * horizontal + np.sin(el) * UP
    right = np.cross(UP, back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    eye = centre + 3.2 * radius * back
    step, grid_r = _nice_step(radius / 2.5), 1.8 * radius
    xs, ys = [], []
    for f, fo in zip(figs, follows):
        cam = Camera(fo, eye, right, up, back, 1.0, (0.0, 0.0), step, grid_r)
        c = cam.camera_coords(f.pos_world, np.arange(len(fo))).reshape(-1, 3)
        xs.append(c[:, 0] / c[:, 2])
        ys.append(c[:, 1] / c[:, 2])
    x, y = np.concatenate(xs), np.concatenate(ys)
    avail_w, avail_h = width - 2 * margin_px, height - top_px - margin_px
    focal = min(avail_w / max(np.ptp(x), 1e-9), avail_h / max(np.ptp(y), 1e-9))
    cu = margin_px + avail_w / 2 - focal * (x.min() + x.max()) / 2
    cv = top_px + avail_h / 2 + focal * (y.min() + y.max()) / 2
    return [
        Camera(fo, eye, right, up, back, float(focal), (float(cu), float(cv)), step, grid_r)
        for fo in follows
    ]


def make_camera(
    fig: Figure, view: str, width: int, height: int, top_px: int, margin_px: int, fps: float
) -> Camera:
    """A camera for one panel (see :func:`make_cameras`)."""
    return make_cameras([fig], [fps], view, width, height, top_px, margin_px)[0]


def grid_segments(cam: Camera, frame: int, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """World-fixed grid lines on the floor inside a disk around the camera's follow point:
    ``(segments [L, 2, 3], is_axis [L])``."""
    c = cam.follow[frame]
    s, r = cam.grid_step, cam.grid_radius
    segs, axis = [], []
    for dim in (0, 2):
        other = 2 - dim
        k0, k1 = int(np.ceil((c[dim] - r) / s)), int(np.floor((c[dim] + r) / s))
        for k in range(k0, k1 + 1):
            x = k * s
            half = np.sqrt(max(r * r - (x - c[dim]) ** 2, 0.0))
            a, b = np.zeros(3), np.zeros(3)
            a[dim] = b[dim] = x
            a[other], b[other] = c[other] - half, c[other] + half
            a[1] = b[1] = floor
            segs.append((a, b))
            axis.append(k == 0)
    if not segs:
        return np.zeros((0, 2, 3)), np.zeros(0, bool)
    return np.array(segs), np.array(axis)


# -- drawing ----------------------------------------------------------------------------------
@lru_cache(maxsize=16)
def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size)


@dataclass(eq=False)
class Panel:
    """One clip in one view: its camera and the projections of every frame, computed once."""

    clip: Clip
    fig: Figure
    view: str
    cam: Camera
    uv: np.ndarray  # [F, P, 2]
    depth: np.ndarray  # [F, P]
    width: int
    height: int
    line_px: int
    dot_px: int
    cache: dict[Any, Any] = field(default_factory=dict)  # per-panel drawing caches

    @property
    def num_frames(self) -> int:
        return len(self.uv)


def _top_px(clip: Clip, height: int) -> int:
    scale = height / 400
    return min(int(round((34 + 14 * len(clip.legend)) * scale)), height // 3)


def make_panels(clips: Sequence[Clip], view: str, width: int, height: int) -> list[Panel]:
    """One panel per clip in one view; clips of the same character share distance and zoom."""
    figs = [figure_of(c) for c in clips]
    scale = height / 400
    margin = int(round(12 * scale))
    top = max(_top_px(c, height) for c in clips)
    groups: dict[Any, list[int]] = {}
    for i, c in enumerate(clips):
        sk = c.motion.skeleton
        groups.setdefault((sk.names, np.round(sk.offsets, 6).tobytes()), []).append(i)
    cams: list[Camera | None] = [None] * len(clips)
    for members in groups.values():
        found = make_cameras(
            [figs[i] for i in members],
            [clips[i].motion.fps for i in members],
            view,
            width,
            height,
            top,
            margin,
        )
        for i, cam in zip(members, found):
            cams[i] = cam
    panels = []
    for clip, fig, cam in zip(clips, figs, cams):
        assert cam is not None
        uv, depth = cam.project(fig.pos_world, np.arange(clip.motion.num_frames))
        panels.append(
            Panel(
                clip,
                fig,
                view,
                cam,
                uv,
                depth,
                width,
                height,
                max(2, int(round(3 * scale))),
                max(2, int(round(3.2 * scale))),
            )
        )
    return panels


def make_panel(clip: Clip, view: str, width: int, height: int) -> Panel:
    """One panel on its own."""
    return make_panels([clip], view, width, height)[0]


def draw_panel(panel: Panel, frame: int, scale: int = 1) -> Image.Image:
    """One frame of one panel; ``scale`` > 1 draws larger (downsample it for anti-aliasing)."""
    w, h = panel.width * scale, panel.height * scale
    img = Image.new("RGB", (w, h), BACKGROUND)
    d = ImageDraw.Draw(img)
    cam, fig = panel.cam, panel.fig
    segs, axis = grid_segments(cam, frame, fig.floor)
    if len(segs):
        guv, _ = cam.project(segs.reshape(1, -1, 3), np.array([frame]))
        guv = guv.reshape(-1, 2, 2) * scale
        for (a, b), is_axis in zip(guv.tolist(), axis.tolist()):
            d.line([tuple(a), tuple(b)], fill=GRID_AXIS if is_axis else GRID, width=scale)
    st = _style(panel)
    pts = (panel.uv[frame] * scale).tolist()
    depth = panel.depth[frame]
    dmin, dmax = float(depth.min()), float(depth.max())
    t = (depth - dmin) / max(dmax - dmin, 1e-9) * DEPTH_FADE
    child, parent = st.bones, fig.parents[st.bones]
    order = np.argsort(-(depth[child] + depth[parent]))
    tb = (t[child] + t[parent])[order] / 2
    cols = (st.bone_rgb[order] + (_BG - st.bone_rgb[order]) * tb[:, None]).astype(int).tolist()
    widths = (st.bone_width[order] * scale).tolist()
    for i, p, col, lw in zip(child[order].tolist(), parent[order].tolist(), cols, widths):
        d.line([tuple(pts[p]), tuple(pts[i])], fill=tuple(col), width=lw)
    nj = fig.num_joints
    order = np.argsort(-depth[:nj])
    tj = t[:nj][order]
    cols = (st.joint_rgb[order] + (_BG - st.joint_rgb[order]) * tj[:, None]).astype(int).tolist()
    radii = (st.joint_radius[order] * scale).tolist()
    for i, col, rr in zip(order.tolist(), cols, radii):
        x, y = pts[i]
        d.ellipse([x - rr, y - rr, x + rr, y + rr], fill=tuple(col))
    label = _labels(panel, scale)
    img.paste(label, (0, 0), label)
    return img


_BG = np.asarray(BACKGROUND, float)


@dataclass(frozen=True, eq=False)
class _PanelStyle:
    bones: np.ndarray  # [B] points with a parent
    bone_rgb: np.ndarray  # [B, 3]
    bone_width: np.ndarray  # [B] px at scale 1
    joint_rgb: np.ndarray  # [J, 3]
    joint_radius: np.ndarray  # [J]


def _style(panel: Panel) -> _PanelStyle:
    key = ("style",)
    if key not in panel.cache:
        fig = panel.fig
        bones = np.nonzero(fig.parents >= 0)[0]
        rgb = np.array([fig.bone_colour[i] or BONE for i in bones], float).reshape(-1, 3)
        width = np.array(
            [panel.line_px if fig.bone_colour[i] else max(1, panel.line_px - 1) for i in bones]
        )
        nj = fig.num_joints
        jrgb = np.array([fig.colour[i] or BONE for i in range(nj)], float).reshape(-1, 3)
        rad = np.array(
            [panel.dot_px if fig.colour[i] else max(1, panel.dot_px - 1) for i in range(nj)], float
        )
        panel.cache[key] = _PanelStyle(bones, rgb, width, jrgb, rad)
    return panel.cache[key]


def _labels(panel: Panel, scale: int) -> Image.Image:
    """The panel's title and legend, drawn once into a transparent image."""
    key = ("labels", scale)
    if key not in panel.cache:
        s = panel.height / 400 * scale
        h = int(round((40 + 14 * len(panel.clip.legend)) * s))
        img = Image.new("RGBA", (panel.width * scale, min(h, panel.height * scale)), (0, 0, 0, 0))
        _draw_labels(ImageDraw.Draw(img), panel, scale)
        box = img.getbbox() or (0, 0, 1, 1)
        panel.cache[key] = img.crop((0, 0, box[2], box[3]))
    return panel.cache[key]


def _draw_labels(d: ImageDraw.ImageDraw, panel: Panel, scale: int) -> None:
    s = panel.height / 400 * scale
    font, small = _font(max(8, int(round(17 * s)))), _font(max(7, int(round(12 * s))))
    x0 = int(round(10 * s))
    d.text((x0, int(round(8 * s))), f"{panel.clip.title} \u00b7 {panel.view}", fill=TEXT, font=font)
    y = int(round(32 * s))
    for name, colour in panel.clip.legend:
        sw = int(round(10 * s))
        d.rectangle([x0, y + 1, x0 + sw, y + 1 + sw], fill=colour)
        d.text((x0 + sw + int(round(6 * s)), y), name, fill=TEXT, font=small)
        y += int(round(14 * s))


@dataclass(eq=False)
class Layout:
    """Panels in a grid (rows: views, columns: clips) over a time bar."""

    panels: list[list[Panel]]  # [view][clip]
    fps: float
    num_frames: int
    bar_px: int

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    @property
    def size(self) -> tuple[int, int]:
        p = self.panels[0][0]
        return p.width * len(self.panels[0]), p.height * len(self.panels) + self.bar_px

    def clip_frame(self, panel: Panel, k: int) -> int:
        """The frame of ``panel``'s clip shown at output frame ``k`` (shorter clips loop)."""
        return int(round(k / self.fps * panel.clip.motion.fps)) % panel.num_frames


def make_layout(
    clips: Sequence[Clip],
    views: Sequence[str] = ("side",),
    panel_size: tuple[int, int] = (560, 420),
    fps: float | None = None,
    duration_s: float | None = None,
) -> Layout:
    """Prepare every panel; the output lasts as long as the longest clip (or ``duration_s``)."""
    if not clips:
        raise RenderError("nothing to render: give at least one clip")
    views = list(views) or ["side"]
    for v in views:
        if v not in VIEWS:
            raise RenderError(f"unknown view {v!r}; use one of {', '.join(VIEWS)}")
    w, h = panel_size
    if w < 64 or h < 64:
        raise RenderError(f"panel size {w}x{h} is too small; use at least 64x64")
    fps = float(fps) if fps else max(c.motion.fps for c in clips)
    if not fps > 0:
        raise RenderError(f"fps must be positive, got {fps}")
    dur = max(c.motion.duration for c in clips) if duration_s is None else float(duration_s)
    n = int(np.floor(max(dur, 0.0) * fps + 1e-6)) + 1
    w -= w % 16  # video encoders want sizes in whole macroblocks
    bar = max(16, int(round(h / 400 * 26)))
    bar += (-(h * len(views) + bar)) % 16
    panels = [make_panels(clips, v, w, h) for v in views]
    return Layout(panels, fps, n, bar)


def draw_frame(layout: Layout, k: int, scale: int = 1) -> Image.Image:
    """Output frame ``k``: all panels and the time bar, as one RGB image."""
    W, H = layout.size
    img = Image.new("RGB", (W * scale, H * scale), BACKGROUND)
    for r, row in enumerate(layout.panels):
        for c, p in enumerate(row):
            img.paste(
                draw_panel(p, layout.clip_frame(p, k), scale),
                (c * p.width * scale, r * p.height * scale),
            )
    d = ImageDraw.Draw(img)
    p0 = layout.panels[0][0]
    for c in range(1, len(layout.panels[0])):
        x = c * p0.width * scale
        d.line([(x, 0), (x, p0.height * len(layout.panels) * scale)], fill=GRID, width=scale)
    _draw_time_bar(d, layout, k, scale)
    if scale > 1:
        img = img.resize((W, H), Image.Resampling.BOX)
    return img


def _draw_time_bar(d: ImageDraw.ImageDraw, layout: Layout, k: int, scale: int) -> None:
    W, H = layout.size
    y0 = (H - layout.bar_px) * scale
    bh = layout.bar_px * scale
    font = _font(max(8, int(bh * 0.5)))
    t = k / layout.fps
    label = f"{t:6.2f} s / {layout.duration:.2f} s"
    tw = int(d.textlength(label, font=font)) + 16 * scale
    x0, x1 = 8 * scale, W * scale - tw
    ym = y0 + bh // 2
    d.rectangle([x0, ym - bh // 6, x1, ym + bh // 6], fill=BAR_BACK)
    frac = k / max(layout.num_frames - 1, 1)
    d.rectangle([x0, ym - bh // 6, x0 + int(frac * (x1 - x0)), ym + bh // 6], fill=BAR_FILL)
    d.text((x1 + 8 * scale, ym), label, fill=TEXT, font=font, anchor="lm")


def frames(layout: Layout, scale: int = 1) -> Iterator[np.ndarray]:
    """Every output frame as ``[H, W, 3] uint8``."""
    for k in range(layout.num_frames):
        yield np.asarray(draw_frame(layout, k, scale))


# -- writers ----------------------------------------------------------------------------------
def write_video(
    layout: Layout,
    path: str | os.PathLike,
    scale: int = 1,
    crf: int = 23,
    preset: str = "superfast",
) -> Path:
    """MP4 (H.264, yuv420p: plays in browsers and standard players) or GIF, through ffmpeg."""
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    W, H = layout.size
    tmp = path.with_name(f".{path.stem}.part{path.suffix}")
    if path.suffix.lower() == ".gif":
        params = [
            "-filter_complex",
            "split[a][b];[a]palettegen=max_colors=64:stats_mode=diff[p];"
            "[b][p]paletteuse=dither=none",
            "-loop",
            "0",
        ]
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            (W, H),
            fps=layout.fps,
            codec="gif",
            pix_fmt_out="rgb24",
            macro_block_size=1,
            output_params=params,
            ffmpeg_log_level="error",
        )
    else:
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            (W, H),
            fps=layout.fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            macro_block_size=16,
            quality=None,
            output_params=["-preset", preset, "-crf", str(crf), "-movflags", "+faststart"],
            ffmpeg_log_level="error",
        )
    try:
        writer.send(None)
        for f in frames(layout, scale):
            writer.send(np.ascontiguousarray(f))
        writer.close()
        os.replace(tmp, path)
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    return path


def contact_sheet(
    layout: Layout,
    count: int = 6,
    scale: int = 2,
    columns: int | None = None,
    at_s: Sequence[float] | None = None,
) -> Image.Image:
    """``count`` evenly spaced frames (one: the middle), or the frames at times ``at_s``, in a
    grid, each a full side-by-side frame."""
    if at_s:
        ks = [min(max(int(round(t * layout.fps)), 0), layout.num_frames - 1) for t in at_s]
    else:
        if count < 1:
            raise RenderError(f"a contact sheet needs at least one frame, got {count}")
        n = min(count, layout.num_frames)
        ks = (
            np.linspace(0, layout.num_frames - 1, n).round().astype(int).tolist()
            if n > 1
            else [layout.num_frames // 2]
        )
    count = len(ks)
    W, H = layout.size
    if columns is None:
        columns = max(1, int(round(np.sqrt(count * H / W * 1.3))))
    columns = min(columns, count)
    rows = -(-count // columns)
    sheet = Image.new("RGB", (W * columns, H * rows), BACKGROUND)
    for i, k in enumerate(ks):
        sheet.paste(draw_frame(layout, int(k), scale), ((i % columns) * W, (i // columns) * H))
    return sheet


def render(
    clips: Sequence[Clip],
    path: str | os.PathLike,
    views: Sequence[str] = ("side",),
    fps: float | None = None,
    panel_size: tuple[int, int] = (560, 420),
    duration_s: float | None = None,
    sheet_frames: int = 6,
    scale: int | None = None,
    at_s: Sequence[float] | None = None,
) -> Path:
    """Write ``path`` by its suffix: ``.mp4``/``.gif`` video or ``.png`` contact sheet (of
    ``sheet_frames`` frames, or of the frames at the times ``at_s``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in RENDER_SUFFIXES:
        raise RenderError(
            f"{path}: unknown output format {suffix!r}; use one of {', '.join(RENDER_SUFFIXES)}"
        )
    layout = make_layout(clips, views, panel_size, fps, duration_s)
    if suffix == ".png":
        path.parent.mkdir(parents=True, exist_ok=True)
        contact_sheet(layout, sheet_frames, scale or 2, at_s=at_s).save(path, optimize=True)
        return path
    return write_video(layout, path, scale or 1)


def parse_views(text: str) -> list[str]:
    """``"side,front"`` -> ``["side", "front"]`` (unknown names raise, listing the valid ones)."""
    views = [v.strip().lower() for v in text.split(",") if v.strip()]
    for v in views:
        if v not in VIEWS:
            raise RenderError(f"unknown view {v!r}; use one of {', '.join(VIEWS)}")
    return views or ["side"]


def parse_size(text: str) -> tuple[int, int]:
    """``"560x420"`` -> ``(560, 420)``."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise RenderError(f"size {text!r} is not WIDTHxHEIGHT, e.g. 560x420") from None
    if w < 64 or h < 64 or w > 4096 or h > 4096:
        raise RenderError(f"panel size {text!r} must be between 64x64 and 4096x4096")
    return w, h


def render_files(
    paths: Sequence[str | os.PathLike],
    output: str | os.PathLike,
    views: str | Sequence[str] = "side",
    project_file: str | os.PathLike | None = None,
    fps: float | None = None,
    size: str | tuple[int, int] = (560, 420),
    duration_s: float | None = None,
    sheet_frames: int = 6,
    titles: str | Sequence[str] | None = None,
    animation: str | None = None,
    at: str | Sequence[float] | None = None,
) -> Path:
    """``stylegraft render``: motion files side by side, coloured by a project's groups."""
    output = Path(output)
    if output.suffix.lower() not in RENDER_SUFFIXES:
        raise RenderError(
            f"{output}: unknown output format {output.suffix!r}; use one of {', '.join(RENDER_SUFFIXES)}"
        )
    view_list = parse_views(views) if isinstance(views, str) else list(views)
    panel = parse_size(size) if isinstance(size, str) else tuple(size)
    title_list = [t.strip() for t in titles.split(",")] if isinstance(titles, str) else titles
    project = None
    if project_file is not None:
        from .project import load_project

        project = load_project(project_file)
    clips = load_clips(paths, project, animation, title_list)
    at_s = parse_times(at) if isinstance(at, str) else at
    return render(clips, output, view_list, fps, panel, duration_s, sheet_frames, at_s=at_s)


def parse_times(text: str) -> list[float]:
    """``"1.5,3"`` -> ``[1.5, 3.0]`` seconds."""
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise RenderError(
            f"times {text!r} are not seconds separated by commas, e.g. 1.5,3"
        ) from None
