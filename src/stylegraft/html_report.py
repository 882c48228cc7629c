"""One self-contained HTML file per transfer: setup, quality numbers, plots and a 3D player.

The file needs no server and fetches nothing: styles, the player (``assets/player.js``, plain
WebGL), the charts (inline SVG), the clips (quantised positions, base64) and the JSON report
itself are all inside it. Every number of the report is printed from the report dict with its
exact value in a ``data-value`` attribute and its key path in ``data-key`` (``overall.jitter_ratio``,
``groups.0.position.mean_rel``), so a test or a script can check the page against the JSON.

:func:`write_previews` is what ``stylegraft run`` and ``stylegraft demo`` call: the side-by-side
video and this report, written next to the run's outputs.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from . import __version__
from .errors import StylegraftError
from .motion import Motion
from .plots import chart_svg, project_run, run_charts
from .render import FOLLOW_SMOOTH_S, Clip, clip_for, figure_of, make_layout, write_video

e = html.escape


@dataclass(frozen=True)
class PreviewOptions:
    """How much to draw: the demo uses a cheaper setting than a single run."""

    views: tuple[str, ...] = ("side", "front")  # the paper's two camera angles
    fps: float | None = None  # video frame rate (default: the clips')
    panel_size: tuple[int, int] = (480, 360)
    max_seconds: float | None = None  # cut the video (and player) after this long
    player_fps: float = 30.0  # clips are decimated to about this rate in the HTML player
    video: bool = True
    report: bool = True
    preset: str = "superfast"  # x264 speed/size trade-off


FAST = PreviewOptions(
    fps=15.0, panel_size=(352, 256), max_seconds=10.0, player_fps=15.0, preset="ultrafast"
)


# -- the player's scene -----------------------------------------------------------------------
def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def _unit_colour(c: tuple[int, int, int] | None) -> list[float] | None:
    return None if c is None else [round(v / 255, 4) for v in c]


def scene_clips(
    clips: Sequence[Clip], player_fps: float = 30.0, max_seconds: float | None = None
) -> list[dict[str, Any]]:
    """The clips for the player: each character scaled to its size (largest extent 1; clips of
    one skeleton share the scale, so they stay comparable), facing +Z, floor at y = 0,
    positions quantised to int16 per axis, the followed root path as float32."""
    geoms = [_scene_geometry(c, player_fps, max_seconds) for c in clips]
    groups: dict[Any, list[int]] = {}
    for i, c in enumerate(clips):
        sk = c.motion.skeleton
        groups.setdefault((sk.names, np.round(sk.offsets, 6).tobytes()), []).append(i)
    out: list[dict[str, Any]] = [{}] * len(clips)
    for members in groups.values():
        lo_r = np.min([geoms[i]["lo_r"] for i in members], axis=0)
        hi_r = np.max([geoms[i]["hi_r"] for i in members], axis=0)
        scale = 1.0 / max(float((hi_r - lo_r).max()), 1e-9)
        for i in members:
            out[i] = _scene_pack(clips[i], geoms[i], scale, lo_r, hi_r)
    return out


def _scene_geometry(clip: Clip, player_fps: float, max_seconds: float | None) -> dict[str, Any]:
    fig = figure_of(clip)
    fps = clip.motion.fps
    step = max(1, int(round(fps / player_fps))) if fps > 1.25 * player_fps else 1
    follow = fig.root_path.copy()
    sigma = FOLLOW_SMOOTH_S * fps
    if len(follow) > 1 and sigma > 0.3:
        follow = gaussian_filter1d(follow, sigma, axis=0, mode="nearest")
    pts = fig.pos_world
    if max_seconds is not None:
        n = int(np.floor(max_seconds * fps + 1e-6)) + 1
        pts, follow = pts[:n], follow[:n]
    pts, follow = pts[::step], follow[::step]
    theta = math.atan2(fig.forward_world[0], fig.forward_world[2])
    c, s = math.cos(-theta), math.sin(-theta)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about Y: forward -> +Z
    origin = np.array([follow[0, 0], fig.floor, follow[0, 2]])
    p = (pts - origin) @ rot.T
    f = (follow - origin) @ rot.T
    rel = p - np.stack([f[:, 0], np.zeros(len(f)), f[:, 2]], axis=1)[:, None]
    return {
        "fig": fig,
        "fps": fps / step,
        "p": p,
        "f": f,
        "lo_r": rel.reshape(-1, 3).min(0),
        "hi_r": rel.reshape(-1, 3).max(0),
    }


def _scene_pack(
    clip: Clip, g: dict[str, Any], scale: float, lo_r: np.ndarray, hi_r: np.ndarray
) -> dict[str, Any]:
    fig = g["fig"]
    p, f = g["p"] * scale, g["f"] * scale
    lo, hi = p.reshape(-1, 3).min(0), p.reshape(-1, 3).max(0)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    q = np.round((p - lo) / span * 65534 - 32767).astype("<i2")
    centre = (lo_r + hi_r) / 2 * scale
    return {
        "title": clip.title,
        "fps": g["fps"],
        "frames": len(p),
        "points": int(p.shape[1]),
        "joints": int(fig.num_joints),
        "parents": [int(x) for x in fig.parents],
        "colour": [_unit_colour(x) for x in fig.colour],
        "bone": [_unit_colour(x) for x in fig.bone_colour],
        "positions": _b64(q),
        "lo": [float(x) for x in lo],
        "hi": [float(x) for x in lo + span],
        "follow": _b64(f[:, [0, 2]].astype("<f4")),
        "centre": [float(centre[0]), float(centre[1]), float(centre[2])],
        "radius": float(np.linalg.norm(hi_r - lo_r) / 2 * scale),
        "legend": [[name, f"#{col[0]:02x}{col[1]:02x}{col[2]:02x}"] for name, col in clip.legend],
    }


def _json_script(data: Any, element_id: str) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=True).replace("</", "<\\/")
    return f'<script type="application/json" id="{element_id}">{text}</script>'


def _asset(name: str) -> str:
    return resources.files("stylegraft").joinpath("assets", name).read_text(encoding="utf-8")


# -- numbers ----------------------------------------------------------------------------------
def _raw(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def _show(key: str, v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        leaf = key.rsplit(".", 1)[-1]
        if leaf.endswith("_rel"):
            return f"{v * 100:.3g} %"
        if leaf.endswith("_deg"):
            return f"{v:.2f}\u00b0"
        if leaf.endswith("_s") or leaf == "seconds" or key.startswith("stages_s."):
            return f"{v:.3f} s"
        return f"{v:.4g}"
    return e(str(v))


def num(key: str, v: Any) -> str:
    """A number cell: shown rounded, exact in ``data-value``."""
    return (
        f'<td class="num" data-key="{e(key)}" data-value="{e(_raw(v))}" title="{e(_raw(v))}">'
        f"{_show(key, v)}</td>"
    )


def _leaves(data: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Every number and boolean of a nested dict/list, with its dotted key path."""
    out: list[tuple[str, Any]] = []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _leaves(v, f"{prefix}{k}.")
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _leaves(v, f"{prefix}{i}.")
    elif isinstance(data, (int, float)) and not isinstance(data, str):
        out.append((prefix[:-1], data))
    return out


OVERALL_LABELS = {
    "positional_error_mean_rel": "positional error, mean (of the RV length)",
    "positional_error_max_rel": "positional error, max",
    "amplitude_ratio_error_rel": "amplitude ratio error",
    "bone_length_error_rel": "bone length error",
    "jitter_ratio": "jitter (output / input)",
    "foot_sliding_before": "foot sliding before (units/s)",
    "foot_sliding_after": "foot sliding after (units/s)",
    "unconstrained_deviation_mean_rel": "unconstrained joints moved, mean (of height)",
    "unconstrained_deviation_max_rel": "unconstrained joints moved, max",
    "converged": "all constraints reached",
    "levels": "B-spline levels",
}


def _quality_html(report: dict[str, Any]) -> str:
    rows = []
    for k, v in report.get("overall", {}).items():
        rows.append(f"<tr><th>{e(OVERALL_LABELS.get(k, k))}</th>{num(f'overall.{k}', v)}</tr>")
    parts = ['<h2 id="quality">Quality</h2>', '<table class="kv" id="overall">', *rows, "</table>"]
    pos_keys = [
        "mean_rel",
        "max_rel",
        "length_error_mean_rel",
        "angle_correlation",
        "posture_shift_source_deg",
        "posture_shift_target_deg",
    ]
    amp_keys = ["requested_ratio", "achieved_ratio", "ratio_error_rel"]
    labels = [
        "group",
        "pos err mean",
        "pos err max",
        "length err",
        "angle corr",
        "posture src",
        "posture tgt",
        "amp requested",
        "amp achieved",
        "amp err",
    ]
    head = "".join(f"<th>{e(k)}</th>" for k in labels)
    body = []
    for i, g in enumerate(report.get("groups", [])):
        cells = [f"<th>{e(g['source'])} \u2192 {e(g['target'])}</th>"]
        for sec, keys in (("position", pos_keys), ("amplitude", amp_keys)):
            d = g.get(sec) or {}
            cells += [num(f"groups.{i}.{sec}.{k}", d[k]) if k in d else "<td>-</td>" for k in keys]
        body.append("<tr>" + "".join(cells) + "</tr>")
    parts += [
        "<h3>Per group</h3>",
        f'<div class="scroll"><table class="grid" id="groups"><tr>{head}</tr>',
        *body,
        "</table></div>",
    ]
    unreached = report.get("unreached", [])
    if unreached:
        parts.append(
            '<h3>Constraints not reached</h3><table class="grid" id="unreached"><tr><th>constraint'
            "</th><th>mean</th><th>max</th><th>tolerance mean</th><th>tolerance max</th><th>missed by</th></tr>"
        )
        for i, u in enumerate(unreached):
            parts.append(
                f"<tr><th>{e(u['constraint'])}</th>"
                + "".join(
                    num(f"unreached.{i}.{k}", u[k])
                    for k in ("mean", "max", "tolerance_mean", "tolerance_max", "missed_by")
                )
                + "</tr>"
            )
        parts.append("</table>")
    else:
        parts.append(
            '<p class="ok" id="unreached">Every constraint was met within its tolerance.</p>'
        )
    leaves = _leaves(report)
    parts.append(
        f"<details><summary>All {len(leaves)} numbers of the JSON report</summary>"
        '<table class="kv" id="all-numbers">'
    )
    parts += [f"<tr><th>{e(k)}</th>{num(k, v)}</tr>" for k, v in leaves]
    parts.append("</table></details>")
    return "\n".join(parts)


# -- setup ------------------------------------------------------------------------------------
def _groups_table(groups: dict[str, Any], colours: dict[str, tuple[int, int, int]]) -> str:
    rows = ["<tr><th>group</th><th>joints</th><th>features</th><th>base \u2192 lead</th></tr>"]
    for name, g in groups.items():
        col = colours.get(name)
        sw = (
            f'<span class="swatch" style="background:#{"%02x%02x%02x" % col}"></span>'
            if col
            else ""
        )
        feats = ", ".join(getattr(g, "features", ()) or ())
        if getattr(g, "keep", False):
            feats = (feats + ", keep").strip(", ")
        rv = f"{g.base or 'auto'} \u2192 {g.lead or 'auto'}" if hasattr(g, "base") else "-"
        rows.append(
            f"<tr><th>{sw}{e(name)}</th><td>{e(', '.join(g.joints))}</td><td>{e(feats)}</td>"
            f"<td>{e(rv)}</td></tr>"
        )
    return '<table class="grid">' + "".join(rows) + "</table>"


def _setup_html(project: Any, style: Any = None) -> str:
    from .render import project_colours

    src_c, tgt_c, _ = project_colours(project)
    parts = ['<h2 id="setup">Setup</h2>']
    if project.source is not None:
        s = project.source
        parts.append(
            f"<p><b>Source</b>: neutral <code>{e(str(s.neutral))}</code>, stylized "
            f"<code>{e(str(s.styled))}</code></p>"
        )
        parts.append(_groups_table(s.groups, src_c))
    elif project.style is not None:
        parts.append(f"<p><b>Style file</b>: <code>{e(str(project.style))}</code></p>")
    t = project.target
    anim = f" (animation <code>{e(str(t.animation))}</code>)" if t.animation is not None else ""
    parts.append(
        f"<p><b>Target</b>: <code>{e(str(t.motion))}</code>{anim}; feet: {e(str(t.feet))}</p>"
    )
    parts.append(_groups_table(t.groups, tgt_c))
    rows = [
        "<tr><th>source</th><th>targets</th><th>mode</th><th>align</th><th>mirror</th>"
        "<th>phase (s)</th><th>weight</th></tr>"
    ]
    for m in project.mapping:
        rows.append(
            f"<tr><th>{e(m.source)}</th><td>{e(', '.join(m.target))}</td><td>{e(str(m.mode))}</td>"
            f"<td>{e(str(m.align))}</td><td>{e(str(m.mirror))}</td><td>{e(str(m.phase))}</td>"
            f"<td>{e(str(m.weight))}</td></tr>"
        )
    parts += ["<h3>Mapping</h3>", '<table class="grid" id="mapping">', *rows, "</table>"]
    for section in ("timing", "solve"):
        d = getattr(project, section).model_dump(mode="json")
        items = "".join(
            f"<tr><th>{e(k)}</th><td>{e(json.dumps(v))}</td></tr>" for k, v in d.items()
        )
        parts.append(f'<h3>{section.capitalize()}</h3><table class="kv">{items}</table>')
    parts.append(f"<p><b>Output</b>: <code>{e(str(project.output))}</code></p>")
    return "\n".join(parts)


CSS = """
body{font:14px/1.45 system-ui,-apple-system,'Segoe UI',sans-serif;margin:0;background:#f4f3ef;color:#28282e}
main{max-width:1320px;margin:0 auto;padding:18px 22px 60px}
h1{font-size:22px;margin:6px 0 2px}h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #d6d3ca}
h3{font-size:15px;margin:16px 0 6px}.sub{color:#666;margin:0 0 10px}
table{border-collapse:collapse;background:#fff;margin:4px 0 10px}
th,td{padding:3px 9px;border:1px solid #e2dfd7;text-align:left;vertical-align:top}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.kv th{font-weight:normal;color:#444}
code{font-size:12.5px;background:#ebe9e3;padding:1px 4px;border-radius:3px}
.swatch{display:inline-block;width:11px;height:11px;border-radius:2px;margin-right:6px;vertical-align:-1px}
#player{background:#fff;border:1px solid #d6d3ca;border-radius:6px;padding:8px}
#player-titles{display:flex}#player-titles>div{flex:1;padding:2px 8px;font-size:13px}
#player-titles .legend{color:#555;font-size:12px}
#player-canvas{width:100%;height:440px;display:block;touch-action:none;cursor:grab;background:#f7f6f2}
#player-controls{display:flex;gap:10px;align-items:center;margin-top:6px;flex-wrap:wrap}
#player-scrub{flex:1;min-width:200px}#player-time{font-variant-numeric:tabular-nums;min-width:120px}
button{font:inherit;padding:3px 12px}#player-status{color:#a33}
.charts{display:flex;flex-wrap:wrap;gap:10px}.scroll{overflow-x:auto}
.charts svg{background:#fff;border:1px solid #e2dfd7;width:calc(50% - 7px);min-width:320px;height:auto}
.ok{color:#276b35}.bad{color:#a33}
"""


def _player_html(clips: Sequence[Clip]) -> str:
    titles = []
    for c in clips:
        leg = " ".join(
            f'<span class="swatch" style="background:#{"%02x%02x%02x" % col}"></span>{e(n)}'
            for n, col in c.legend
        )
        titles.append(f'<div><b>{e(c.title)}</b><div class="legend">{leg}</div></div>')
    return f"""<h2 id="player-heading">Player</h2>
<div id="player">
<div id="player-titles">{"".join(titles)}</div>
<canvas id="player-canvas" aria-label="3D skeletons"></canvas>
<div id="player-controls">
<button id="player-play" type="button">Pause</button>
<input id="player-scrub" type="range" min="0" max="1" step="0.01" value="0" aria-label="time">
<span id="player-time">0.00 s</span>
<label>speed <select id="player-speed"><option>0.25</option><option>0.5</option>
<option selected>1</option><option>2</option></select></label>
<label><input id="player-follow" type="checkbox" checked> follow root</label>
<button id="player-side" type="button">side</button><button id="player-front" type="button">front</button>
<span id="player-status"></span>
</div>
<p class="sub">Drag to orbit, scroll to zoom, double-click to reset, space to play or pause.</p>
</div>"""


def report_html(
    project: Any,
    run: Any,
    clips: Sequence[Clip],
    title: str,
    player_fps: float = 30.0,
    max_seconds: float | None = None,
    joints: list[str] | None = None,
    video_name: str | None = None,
) -> str:
    """The whole report page as one string."""
    report = json.loads(json.dumps(run.report, default=float))  # exactly what the JSON file holds
    charts = run_charts(run, joints) if run.setup is not None else []
    conv = report.get("overall", {}).get("converged")
    badge = (
        '<span class="ok">converged</span>'
        if conv
        else '<span class="bad">not all constraints reached</span>'
    )
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    video = f" · video: <code>{e(video_name)}</code> (beside this file)" if video_name else ""
    t = report.get("target", {})
    scene = {"clips": scene_clips(clips, player_fps, max_seconds)}
    plots = (
        "\n".join(chart_svg(c) for c in charts)
        or "<p>No amplitude or positional groups to plot.</p>"
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{e(title)} · stylegraft report</title>
<style>{CSS}</style></head>
<body><main>
<h1>{e(title)}</h1>
<p class="sub">stylegraft {e(__version__)} · {e(now)} · target {t.get("joints", "?")} joints, {t.get("frames", "?")}
frames at {float(t.get("fps", 0)):.4g} fps · {badge}{video}</p>
{_player_html(clips)}
{_quality_html(report)}
<h2 id="plots">Plots</h2>
<p class="sub">Joint angles about each joint's dominant axis, relative to its mean neutral rotation; bands:
the source group's mean neutral and stylized ranges. RV angle from start: the representative vector's
angle to its first-frame direction.</p>
<div class="charts">{plots}</div>
{_setup_html(project, run.style)}
{_json_script(report, "report-json")}
{_json_script(scene, "scene-data")}
<script>{_asset("player.js")}</script>
</main></body></html>
"""


# -- files ------------------------------------------------------------------------------------
def preview_clips(project: Any, run: Any, source_styled: Motion | None = None) -> list[Clip]:
    """Source stylized | target neutral | target stylized, coloured by the project's groups."""
    from .pipeline import load_sources

    clips = []
    if source_styled is None and project.source is not None:
        source_styled = load_sources(project)[1]
    if source_styled is not None:
        clips.append(clip_for(source_styled, "source stylized", project, "source", run.style))
    neutral = run.setup.target.motion if run.setup is not None else None
    if neutral is not None:
        clips.append(clip_for(neutral, "target neutral", project, "target"))
    clips.append(clip_for(run.motion, "target stylized", project, "target"))
    return clips


def write_report(
    project: Any,
    run: Any,
    path: str | os.PathLike,
    clips: Sequence[Clip] | None = None,
    title: str | None = None,
    player_fps: float = 30.0,
    max_seconds: float | None = None,
    joints: list[str] | None = None,
    video_name: str | None = None,
) -> Path:
    """Write the report page (atomically)."""
    from .io import atomic_write

    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise StylegraftError(f"{path}: a report is an .html file")
    clips = list(clips) if clips is not None else preview_clips(project, run)
    title = title or project.output_path().stem
    text = report_html(project, run, clips, title, player_fps, max_seconds, joints, video_name)
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def preview_paths(project: Any) -> tuple[Path, Path]:
    """``(video, report)`` beside the run's outputs: ``<output>.mp4`` and ``<report>.html``."""
    return project.output_path().with_suffix(".mp4"), project.report_path().with_suffix(".html")


def write_previews(run: Any, project: Any, options: PreviewOptions | None = None) -> list[Path]:
    """The side-by-side video and the HTML report of a run, next to its outputs."""
    options = options or PreviewOptions()
    video_path, report_path = preview_paths(project)
    clips = preview_clips(project, run)
    written = []
    if options.video:
        layout = make_layout(
            clips, options.views, options.panel_size, options.fps, _video_seconds(clips, options)
        )
        written.append(write_video(layout, video_path, preset=options.preset))
    if options.report:
        written.append(
            write_report(
                project,
                run,
                report_path,
                clips,
                player_fps=options.player_fps,
                max_seconds=options.max_seconds,
                video_name=video_path.name if options.video else None,
            )
        )
    return written


def _video_seconds(clips: Sequence[Clip], options: PreviewOptions) -> float | None:
    if options.max_seconds is None:
        return None
    return min(options.max_seconds, max(c.motion.duration for c in clips))


def report_project(
    project_file: str | os.PathLike,
    output: str | os.PathLike,
    rerun: bool = False,
    player_fps: float = 30.0,
    joints: list[str] | None = None,
) -> Path:
    """``stylegraft report``: the project's report page (its run is reused when current)."""
    from .project import load_project

    output = Path(output)
    if output.suffix.lower() not in (".html", ".htm"):
        raise StylegraftError(f"{output}: a report is an .html file")
    project = load_project(project_file)
    run = project_run(project, project_file, rerun)
    return write_report(project, run, output, player_fps=player_fps, joints=joints)
