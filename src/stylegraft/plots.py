"""Joint-angle and representative-vector curves of a transfer: the graphs of the paper's §7.

Two kinds of chart, built from a run's problem (its constraints know each joint's reference
rotation and dominant axis) and written as SVG (inline in the HTML report) or PNG:

* **joint angle** of a target joint with an angle-amplitude constraint: the signed angle about
  its dominant axis, relative to its mean neutral rotation (:func:`features.joint_angle`), for the
  target's neutral and stylized motion and the requested curve, over bands showing the source
  group's mean neutral and stylized ranges (midpoint ± half range, §4.4);
* **RV angle from start** of each positional group: the angle between the representative vector
  and its first-frame direction (:func:`metrics.rv_angle_from_start`) for the source's stylized
  RV (at target frames, through the time map) against the target's neutral and stylized RVs; its
  correlation is the report's ``angle_correlation``.

Angles are in degrees here (this is an output format), time in seconds of the target clip.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics, quat
from .errors import StylegraftError
from .features import dominant_axis, joint_angle, mean_rotation

PLOT_SUFFIXES = (".svg", ".png")

NEUTRAL = (120, 124, 134)
STYLED = (214, 72, 36)
REQUESTED = (40, 40, 46)
SOURCE = (30, 120, 210)
BAND_NEUTRAL = (150, 155, 165)
BAND_STYLED = (240, 150, 120)
INK = (40, 40, 46)
FAINT = (225, 223, 216)
PAPER = (255, 255, 255)


class PlotError(StylegraftError):
    """A plot request that cannot be drawn (unknown joint, bad suffix)."""


@dataclass(frozen=True, eq=False)
class Series:
    x: np.ndarray
    y: np.ndarray
    colour: tuple[int, int, int]
    label: str
    dash: bool = False
    width: float = 1.6


@dataclass(frozen=True, eq=False)
class Band:
    """A horizontal band ``lo..hi`` across the whole chart."""

    lo: float
    hi: float
    colour: tuple[int, int, int]
    label: str
    opacity: float = 0.28


@dataclass(frozen=True, eq=False)
class Chart:
    title: str
    x_label: str
    y_label: str
    series: list[Series]
    bands: list[Band] = field(default_factory=list)
    note: str = ""
    kind: str = ""  # "joint_angle" or "rv_angle"
    key: str = ""  # what it shows, e.g. the joint or the group pair


# -- data -------------------------------------------------------------------------------------
def angle_charts(run: Any, joints: list[str] | None = None, limit: int = 6) -> list[Chart]:
    """Joint-angle charts of a run (``run.setup`` and ``run.style`` must be set).

    By default one chart per amplitude-mapped target group (its joint that swings most); with
    ``joints``, those joints (a joint outside every amplitude group is measured about its own
    dominant axis and drawn without source bands).
    """
    setup, style = run.setup, run.style
    tgt = setup.target
    sk = tgt.motion.skeleton
    times = tgt.motion.times
    by_joint: dict[int, tuple[Any, Any]] = {}
    chosen: list[int] = []
    for lk in setup.links:
        best, best_span = None, -1.0
        for c in lk.angles:
            by_joint.setdefault(c.joint, (lk, c))
            span = float(
                np.ptp(joint_angle(tgt.motion.rot_local[:, c.joint], c.ref_rot, c.axis_local))
            )
            if span > best_span:
                best, best_span = c.joint, span
        if best is not None and best not in chosen:
            chosen.append(best)
    if joints:
        chosen = [sk.index(n, where="--joints") for n in joints]
    charts = []
    for j in chosen[: max(limit, len(joints or []))]:
        name = sk.names[j]
        if j in by_joint:
            lk, c = by_joint[j]
            ref, axis = c.ref_rot, c.axis_local
        else:
            lk, c = None, None
            ref = mean_rotation(tgt.motion.rot_local[:, j])
            axis = dominant_axis(
                quat.to_rotvec(quat.mul(quat.inv(ref), tgt.motion.rot_local[:, j]))
            )
        neutral = np.degrees(joint_angle(tgt.motion.rot_local[:, j], ref, axis))
        styled = np.degrees(joint_angle(run.motion.rot_local[:, j], ref, axis))
        series = [
            Series(times, neutral, NEUTRAL, "target neutral"),
            Series(times, styled, STYLED, "target stylized", width=2.0),
        ]
        bands: list[Band] = []
        note = ""
        if c is not None:
            series.insert(
                1,
                Series(
                    times, np.degrees(c.target_rad), REQUESTED, "requested", dash=True, width=1.0
                ),
            )
            amp = style.groups[lk.source].amplitude
            d_n = float(np.mean([a.range_neutral_rad for a in amp.joints]))
            d_s = float(np.mean([a.range_styled_rad for a in amp.joints]))
            m_n = float(np.mean([a.mid_neutral_rad for a in amp.joints]))
            m_s = float(np.mean([a.mid_styled_rad for a in amp.joints]))
            bands = [
                Band(
                    np.degrees(m_n - d_n / 2),
                    np.degrees(m_n + d_n / 2),
                    BAND_NEUTRAL,
                    "source neutral range",
                ),
                Band(
                    np.degrees(m_s - d_s / 2),
                    np.degrees(m_s + d_s / 2),
                    BAND_STYLED,
                    "source stylized range",
                ),
            ]
            note = f"{lk.source} -> {lk.target}: amplitude ratio {amp.ratio:.3g}"
        charts.append(
            Chart(
                f"joint angle: {name}",
                "time (s)",
                "angle (deg)",
                series,
                bands,
                note,
                "joint_angle",
                name,
            )
        )
    return charts


def rv_charts(run: Any) -> list[Chart]:
    """RV angle-from-start charts, source stylized against target neutral and stylized."""
    from .transfer import Character

    setup = run.setup
    tgt = setup.target
    out = Character.of(run.motion)
    times = tgt.motion.times
    charts = []
    for lk in setup.links:
        if lk.position is None:
            continue
        g = lk.group
        src = metrics.rv_angle_from_start(lk.source_rv_styled)
        got = metrics.rv_angle_from_start(out.rv(g.base, g.lead))
        before = metrics.rv_angle_from_start(tgt.rv(g.base, g.lead))
        r = metrics.correlation(got, src)
        charts.append(
            Chart(
                f"RV angle from start: {lk.source} -> {lk.target}",
                "time (s)",
                "angle (deg)",
                [
                    Series(times, np.degrees(before), NEUTRAL, "target neutral"),
                    Series(times, np.degrees(src), SOURCE, "source stylized", dash=True, width=1.4),
                    Series(times, np.degrees(got), STYLED, "target stylized", width=2.0),
                ],
                note=f"correlation target stylized / source stylized: {r:.3f}",
                kind="rv_angle",
                key=f"{lk.source}->{lk.target}",
            )
        )
    return charts


def run_charts(run: Any, joints: list[str] | None = None) -> list[Chart]:
    """Every chart of a run: joint angles first, then RV angles."""
    return angle_charts(run, joints) + rv_charts(run)


# -- drawing ----------------------------------------------------------------------------------
WIDTH, HEIGHT = 640, 280
PAD_L, PAD_R, PAD_T, PAD_B = 58, 16, 44, 62


def _ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    span = max(hi - lo, 1e-9)
    raw = span / n
    p = 10 ** np.floor(np.log10(raw))
    step = min((1, 2, 2.5, 5, 10), key=lambda k: abs(k * p - raw)) * p
    return np.arange(np.ceil(lo / step) * step, hi + step * 1e-6, step)


def _fmt_tick(v: float) -> str:
    return f"{v:.10g}" if abs(v) >= 1e-9 else "0"


@dataclass
class _Frame:
    """Data -> pixel mapping of one chart."""

    x0: float
    x1: float
    y0: float
    y1: float

    def px(self, x: np.ndarray) -> np.ndarray:
        return PAD_L + (np.asarray(x) - self.x0) / max(self.x1 - self.x0, 1e-12) * (
            WIDTH - PAD_L - PAD_R
        )

    def py(self, y: np.ndarray) -> np.ndarray:
        return (
            HEIGHT
            - PAD_B
            - (np.asarray(y) - self.y0) / max(self.y1 - self.y0, 1e-12) * (HEIGHT - PAD_T - PAD_B)
        )


def _frame(chart: Chart) -> _Frame:
    xs = np.concatenate([s.x for s in chart.series])
    ys = [s.y[np.isfinite(s.y)] for s in chart.series] + [
        np.array([b.lo, b.hi]) for b in chart.bands
    ]
    yv = np.concatenate(ys) if ys else np.zeros(1)
    lo, hi = float(yv.min()), float(yv.max())
    pad = max(hi - lo, 1.0) * 0.06
    return _Frame(
        float(xs.min()),
        float(xs.max()) if xs.max() > xs.min() else float(xs.min()) + 1,
        lo - pad,
        hi + pad,
    )


def _decimate(x: np.ndarray, y: np.ndarray, max_points: int = 700) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, int(np.ceil(len(x) / max_points)))
    return x[::step], y[::step]


def _rgb(c: tuple[int, int, int]) -> str:
    return "#%02x%02x%02x" % c


def chart_svg(chart: Chart) -> str:
    """One chart as a standalone ``<svg>`` element (no external fonts or files)."""
    f = _frame(chart)
    e = html.escape
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" data-kind="{chart.kind}" '
        f'data-key="{e(chart.key)}" viewBox="0 0 {WIDTH} {HEIGHT}" width="{WIDTH}" height="{HEIGHT}" '
        f'font-family="sans-serif" font-size="11">',
        f'<rect width="{WIDTH}" height="{HEIGHT}" fill="{_rgb(PAPER)}"/>',
        f'<text x="{PAD_L}" y="18" font-size="13" font-weight="bold" fill="{_rgb(INK)}">{e(chart.title)}</text>',
    ]
    if chart.note:
        out.append(f'<text x="{PAD_L}" y="34" fill="#666">{e(chart.note)}</text>')
    left, right = PAD_L, WIDTH - PAD_R
    top, bottom = PAD_T, HEIGHT - PAD_B
    for b in chart.bands:
        ya, yb = f.py(b.hi), f.py(b.lo)
        out.append(
            f'<rect x="{left}" y="{ya:.1f}" width="{right - left}" height="{max(yb - ya, 0.5):.1f}" '
            f'fill="{_rgb(b.colour)}" fill-opacity="{b.opacity}"><title>{e(b.label)}: '
            f"{b.lo:.2f}..{b.hi:.2f} deg</title></rect>"
        )
    for t in _ticks(f.y0, f.y1):
        y = f.py(t)
        out.append(
            f'<line x1="{left}" x2="{right}" y1="{y:.1f}" y2="{y:.1f}" stroke="{_rgb(FAINT)}"/>'
        )
        out.append(
            f'<text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end" fill="#555">{_fmt_tick(t)}</text>'
        )
    for t in _ticks(f.x0, f.x1, 8):
        x = f.px(t)
        out.append(
            f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{bottom}" y2="{bottom + 4}" stroke="#888"/>'
        )
        out.append(
            f'<text x="{x:.1f}" y="{bottom + 16}" text-anchor="middle" fill="#555">{_fmt_tick(t)}</text>'
        )
    out.append(
        f'<rect x="{left}" y="{top}" width="{right - left}" height="{bottom - top}" fill="none" stroke="#999"/>'
    )
    for s in chart.series:
        x, y = _decimate(s.x, s.y)
        ok = np.isfinite(y)
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(f.px(x[ok]), f.py(y[ok])))
        dash = ' stroke-dasharray="5 3"' if s.dash else ""
        out.append(
            f'<polyline fill="none" stroke="{_rgb(s.colour)}" stroke-width="{s.width}"{dash} '
            f'stroke-linejoin="round" points="{pts}"><title>{e(s.label)}</title></polyline>'
        )
    out.append(
        f'<text x="{(left + right) / 2}" y="{bottom + 30}" text-anchor="middle" fill="#555">{e(chart.x_label)}</text>'
    )
    out.append(
        f'<text transform="translate(14 {(top + bottom) / 2}) rotate(-90)" text-anchor="middle" '
        f'fill="#555">{e(chart.y_label)}</text>'
    )
    x = left
    y = HEIGHT - 12
    for s in chart.series:
        dash = ' stroke-dasharray="5 3"' if s.dash else ""
        out.append(
            f'<line x1="{x}" x2="{x + 18}" y1="{y - 4}" y2="{y - 4}" stroke="{_rgb(s.colour)}" '
            f'stroke-width="{s.width}"{dash}/>'
        )
        out.append(f'<text x="{x + 22}" y="{y}" fill="{_rgb(INK)}">{e(s.label)}</text>')
        x += 30 + 6.2 * len(s.label)
    for b in chart.bands:
        out.append(
            f'<rect x="{x}" y="{y - 9}" width="14" height="9" fill="{_rgb(b.colour)}" fill-opacity="{b.opacity + 0.2}"/>'
        )
        out.append(f'<text x="{x + 18}" y="{y}" fill="{_rgb(INK)}">{e(b.label)}</text>')
        x += 26 + 6.0 * len(b.label)
    out.append("</svg>")
    return "\n".join(out)


def charts_svg(charts: list[Chart], columns: int = 2) -> str:
    """Several charts in one SVG document, in a grid."""
    rows = -(-len(charts) // columns) if charts else 1
    w, h = WIDTH * min(columns, max(len(charts), 1)), HEIGHT * rows
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}">'
    ]
    for i, c in enumerate(charts):
        x, y = (i % columns) * WIDTH, (i // columns) * HEIGHT
        parts.append(f'<g transform="translate({x} {y})">{chart_svg(c)}</g>')
    parts.append("</svg>")
    return "\n".join(parts)


def chart_png(chart: Chart, scale: int = 2):
    """One chart drawn with Pillow (a PIL image)."""
    from PIL import Image, ImageDraw, ImageFont

    f = _frame(chart)
    img = Image.new("RGB", (WIDTH * scale, HEIGHT * scale), PAPER)
    d = ImageDraw.Draw(img, "RGBA")
    font = ImageFont.load_default(11 * scale)
    bold = ImageFont.load_default(13 * scale)
    S = float(scale)
    left, right, top, bottom = PAD_L * S, (WIDTH - PAD_R) * S, PAD_T * S, (HEIGHT - PAD_B) * S
    d.text((left, 6 * S), chart.title, fill=INK, font=bold)
    if chart.note:
        d.text((left, 24 * S), chart.note, fill=(100, 100, 100), font=font)
    for b in chart.bands:
        ya, yb = f.py(b.hi) * S, f.py(b.lo) * S
        d.rectangle([left, ya, right, max(yb, ya + 1)], fill=b.colour + (int(255 * b.opacity),))
    for t in _ticks(f.y0, f.y1):
        y = f.py(t) * S
        d.line([(left, y), (right, y)], fill=FAINT, width=scale)
        d.text((left - 6 * S, y), _fmt_tick(t), fill=(85, 85, 85), font=font, anchor="rm")
    for t in _ticks(f.x0, f.x1, 8):
        x = f.px(t) * S
        d.line([(x, bottom), (x, bottom + 4 * S)], fill=(136, 136, 136), width=scale)
        d.text((x, bottom + 6 * S), _fmt_tick(t), fill=(85, 85, 85), font=font, anchor="mt")
    d.rectangle([left, top, right, bottom], outline=(153, 153, 153), width=scale)
    for s in chart.series:
        x, y = _decimate(s.x, s.y)
        ok = np.isfinite(y)
        pts = np.stack([f.px(x[ok]) * S, f.py(y[ok]) * S], axis=1)
        w = max(1, int(round(s.width * S)))
        if s.dash:
            for a, b in _dashes(pts, 5 * S, 3 * S):
                d.line([tuple(a), tuple(b)], fill=s.colour, width=w)
        else:
            d.line([tuple(p) for p in pts.tolist()], fill=s.colour, width=w, joint="curve")
    d.text(
        ((left + right) / 2, bottom + 22 * S),
        chart.x_label,
        fill=(85, 85, 85),
        font=font,
        anchor="mt",
    )
    x, y = left, (HEIGHT - 16) * S
    for s in chart.series:
        d.line([(x, y), (x + 18 * S, y)], fill=s.colour, width=max(1, int(round(s.width * S))))
        d.text((x + 22 * S, y), s.label, fill=INK, font=font, anchor="lm")
        x += 30 * S + d.textlength(s.label, font=font)
    for b in chart.bands:
        d.rectangle(
            [x, y - 5 * S, x + 14 * S, y + 4 * S], fill=b.colour + (int(255 * (b.opacity + 0.2)),)
        )
        d.text((x + 18 * S, y), b.label, fill=INK, font=font, anchor="lm")
        x += 26 * S + d.textlength(b.label, font=font)
    return img


def _dashes(pts: np.ndarray, on: float, off: float):
    """Segments of a dashed polyline."""
    seg = np.diff(pts, axis=0)
    length = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(length)])
    total, period = cum[-1], on + off
    s = 0.0
    while s < total:
        e = min(s + on, total)
        a = np.array([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
        b = np.array([np.interp(e, cum, pts[:, 0]), np.interp(e, cum, pts[:, 1])])
        yield a, b
        s += period


def write_plots(charts: list[Chart], path: str | os.PathLike, columns: int = 2) -> Path:
    """All charts in one ``.svg`` or ``.png`` file."""
    from .io import atomic_write

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in PLOT_SUFFIXES:
        raise PlotError(
            f"{path}: unknown plot format {suffix!r}; use one of {', '.join(PLOT_SUFFIXES)}"
        )
    if not charts:
        raise PlotError("nothing to plot: the project has no amplitude or positional groups")
    if suffix == ".svg":
        with atomic_write(path, "w", encoding="utf-8") as fh:
            fh.write(charts_svg(charts, columns))
        return path
    from PIL import Image

    images = [chart_png(c) for c in charts]
    w, h = images[0].size
    cols = min(columns, len(images))
    rows = -(-len(images) // cols)
    sheet = Image.new("RGB", (w * cols, h * rows), PAPER)
    for i, im in enumerate(images):
        sheet.paste(im, ((i % cols) * w, (i // cols) * h))
    with atomic_write(path, "wb") as fh:
        sheet.save(fh, format="PNG", optimize=True)
    return path


# -- a project's run, reused when its files are current ---------------------------------------
def _mtime(p: Path) -> float:
    return p.stat().st_mtime if p.exists() else float("inf")


def outputs_current(project: Any, project_file: str | os.PathLike | None = None) -> bool:
    """True when the project's output and JSON report exist and are newer than its inputs."""
    out, rep = project.output_path(), project.report_path()
    if not (out.is_file() and rep.is_file()):
        return False
    inputs = list(project.inputs().values()) + ([Path(project_file)] if project_file else [])
    newest_input = max((_mtime(p) for p in inputs if p.exists()), default=0.0)
    return min(_mtime(out), _mtime(rep)) >= newest_input


def output_animation(project: Any) -> str | int | None:
    """The animation of a glTF output that holds the stylized clip.

    The glTF writer adds the clip to a copy of the target asset as a new animation (its name
    suffixed ``_2`` when taken), so it is the output's animation that the target file lacks.
    """
    out = project.output_path()
    if out.suffix.lower() not in (".glb", ".gltf"):
        return None
    from .io.gltf import list_animations

    target = project.resolve(project.target.motion)
    known = set(list_animations(target)) if target.suffix.lower() in (".glb", ".gltf") else set()
    new = [n for n in list_animations(out) if n not in known]
    return new[-1] if new else project.target.animation


def project_run(
    project: Any,
    project_file: str | os.PathLike | None = None,
    rerun: bool = False,
    progress: Any = None,
) -> Any:
    """The project's :class:`~stylegraft.pipeline.RunResult` with its problem and style.

    When the output and its JSON report are current (see :func:`outputs_current`) they are read
    back and only the problem is rebuilt (no solve), so plots and reports show exactly the
    numbers on disk; otherwise (or with ``rerun``) the project is run and its files written.
    """
    import json

    from . import pipeline
    from .io import load_motion
    from .transfer import build_problem

    if rerun or not outputs_current(project, project_file):
        return pipeline.run_project(project, progress=progress)
    missing = project.missing_files()
    if missing:
        from .errors import ProjectError

        raise ProjectError(f"{project.base_dir}: missing input files: " + "; ".join(missing))
    style = pipeline.extract_project_style(project)
    target = load_motion(project.resolve(project.target.motion), animation=project.target.animation)
    setup = build_problem(
        style, target, project.target, project.mapping, project.timing, project.solve
    )
    out = project.output_path()
    motion = load_motion(out, animation=output_animation(project))
    if motion.skeleton.names != target.skeleton.names or motion.num_frames != target.num_frames:
        return pipeline.run_project(project, progress=progress)
    with open(project.report_path(), encoding="utf-8") as fh:
        report = json.load(fh)
    return pipeline.RunResult(
        motion, report, [out, project.report_path()], setup=setup, style=style
    )


def plot_project(
    project_file: str | os.PathLike,
    output: str | os.PathLike,
    joints: list[str] | None = None,
    rerun: bool = False,
) -> Path:
    """``stylegraft plot``: the charts of a project's run in one .svg or .png."""
    from .project import load_project

    output = Path(output)
    if output.suffix.lower() not in PLOT_SUFFIXES:
        raise PlotError(
            f"{output}: unknown plot format {output.suffix!r}; use one of {', '.join(PLOT_SUFFIXES)}"
        )
    project = load_project(project_file)
    run = project_run(project, project_file, rerun)
    return write_plots(run_charts(run, joints), output)
