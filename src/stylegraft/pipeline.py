"""The one place where the stages meet: the CLI and the studio are thin clients of this module."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import __version__
from .errors import ProjectError, unknown_name
from .features import Style
from .io import atomic_write, file_sha256, load_motion, save_motion
from .motion import Motion
from .project import Project
from .report import quality_report
from .style_file import load_style
from .transfer import build_problem, extract_style, problem_changes, retransfer, transfer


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
        "end_sites": len(sk.end_site_parents),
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


# -- the style-transfer pipeline ---------------------------------------------------------------
@dataclass
class RunResult:
    """What one transfer produced: the stylized motion, its quality report and written files."""

    motion: Motion
    report: dict[str, Any]
    outputs: list[Path] = field(default_factory=list)
    setup: Any = None  # the built problem (transfer.Setup), for plots and previews
    style: Style | None = None
    solved: Any = None  # the solver's result (solve.SolveResult), for the edit loop


def load_sources(project: Project) -> tuple[Motion, Motion]:
    src = project.source
    neutral = load_motion(project.resolve(src.neutral), animation=src.neutral_animation)
    styled = load_motion(project.resolve(src.styled), animation=src.styled_animation)
    return neutral, styled


def extract_project_style(project: Project) -> Style:
    """§4 on a project's source clips and groups (or its saved style file)."""
    if project.style is not None:
        return load_style(project.resolve(project.style))
    neutral, styled = load_sources(project)
    src = project.source
    provenance = {
        "stylegraft": __version__,
        "neutral": {"file": str(src.neutral), "sha256": file_sha256(project.resolve(src.neutral))},
        "styled": {"file": str(src.styled), "sha256": file_sha256(project.resolve(src.styled))},
        "timing_neutral": project.timing.neutral,
        "feature_smoothing_s": project.solve.feature_smoothing_s,
    }
    return extract_style(neutral, styled, src.groups, project.timing, project.solve.feature_smoothing_s,
                         provenance)


def transfer_style(style: Style, target: Motion, project: Project,
                   progress: Callable[[int, int], None] | None = None,
                   previous: RunResult | None = None) -> RunResult:
    """§5 on an in-memory target: build the constraints, solve, measure.

    ``previous``: the run of an earlier edit on the same ``target`` object (the studio's edit
    loop). Where the edit only changed stiffness, keep groups or constraint targets and weights,
    only the blocks it touched are solved again (:func:`~stylegraft.transfer.retransfer`); the
    motion is the same as a full solve's.
    """
    t0 = time.perf_counter()
    setup = build_problem(style, target, project.target, project.mapping, project.timing, project.solve)
    t1 = time.perf_counter()
    changes = problem_changes(previous.setup.problem, setup.problem) \
        if previous is not None and previous.solved is not None else None
    if changes is None:
        result = transfer(setup, project.solve, progress=progress)
    else:
        result = retransfer(setup, project.solve, previous.solved, *changes, progress=progress)  # type: ignore[union-attr]
    t2 = time.perf_counter()
    report = quality_report(setup, result, {})
    report["stages_s"] = {"constraints": t1 - t0, "solve": t2 - t1,
                          "report": time.perf_counter() - t2}
    return RunResult(result.motion, report, setup=setup, style=style, solved=result)


def run_project(project: Project, progress: Callable[[int, int], None] | None = None,
                write: bool = True, preview: Any = False) -> RunResult:
    """The whole job of ``stylegraft run``: extract, transfer, write the output and report;
    with ``preview`` (True or :class:`~stylegraft.html_report.PreviewOptions`) also the
    side-by-side video and the HTML report beside them."""
    t0 = time.perf_counter()
    _check_inputs(project)
    style = extract_project_style(project)
    t1 = time.perf_counter()
    target_path = project.resolve(project.target.motion)
    target = load_motion(target_path, animation=project.target.animation)
    t2 = time.perf_counter()
    run = transfer_style(style, target, project, progress)
    run.report["stages_s"] = {"extract": t1 - t0, "load_target": t2 - t1, **run.report["stages_s"]}
    if write:
        run.outputs = write_outputs(run, project, target_path)
    if write and preview:
        from .html_report import write_previews

        run.outputs += write_previews(run, project, None if preview is True else preview)
    return run


def write_outputs(run: RunResult, project: Project, target_path: Path) -> list[Path]:
    out = project.resolve(project.output)
    inputs = {p.resolve() for p in project.inputs().values()} | {Path(target_path).resolve()}
    if out.resolve() in inputs:
        raise ProjectError(f"output: {out} is one of the inputs; inputs are never overwritten, "
                           "choose another output path")
    template = target_path if target_path.suffix.lower() in (".glb", ".gltf") else None
    if template is not None and out.suffix.lower() not in (".glb", ".gltf"):
        template = None
    save_motion(run.motion, out, template=template)
    report_path = project.report_path()
    with atomic_write(report_path, "w", encoding="utf-8") as fh:
        json.dump(run.report, fh, indent=2, default=float)
    return [out, report_path]


def _check_inputs(project: Project) -> None:
    missing = project.missing_files()
    if missing:
        raise ProjectError(f"{project.base_dir}: missing input files: " + "; ".join(missing))


def transfer_files(style_path: str | os.PathLike, target_path: str | os.PathLike, project: Project,
                   output: str | os.PathLike, animation: str | None = None,
                   progress: Callable[[int, int], None] | None = None) -> RunResult:
    """``stylegraft transfer``: a saved style onto one target, with the project's mapping."""
    style = load_style(style_path)
    target_path = Path(target_path)
    project = project.model_copy(update={"output": Path(output).resolve(), "report": None})
    target = load_motion(target_path, animation=_animation_key(animation or project.target.animation))
    run = transfer_style(style, target, project, progress)
    run.outputs = write_outputs(run, project, target_path)
    return run


def extract_to_file(project: Project, output: str | os.PathLike) -> Style:
    """``stylegraft extract``: the project's source features written as a style file."""
    from .style_file import save_style

    _check_inputs(project)
    style = extract_project_style(project)
    save_style(style, output)
    return style


def demo_row(name: str, run: RunResult, seconds: float) -> dict[str, Any]:
    """One line of the demo table: the paper's Table 1 columns plus the quality numbers."""
    t, o = run.report["target"], run.report["overall"]
    return {"example": name, "joints": t["joints"], "frames": t["frames"], "groups": t["groups"],
            "group_joints": t["group_joints"], "seconds": seconds,
            "mean_error": o["positional_error_mean_rel"], "max_error": o["positional_error_max_rel"],
            "amplitude_error": o["amplitude_ratio_error_rel"], "jitter_ratio": o["jitter_ratio"],
            "foot_sliding_before": o["foot_sliding_before"], "foot_sliding_after": o["foot_sliding_after"],
            "unreached": [u["constraint"] for u in run.report["unreached"]],
            "outputs": [str(p) for p in run.outputs]}


def run_demo(folder: str | os.PathLike, names: list[str] | None = None,
             on_example: Callable[[str], None] | None = None, preview: bool = False) -> list[dict[str, Any]]:
    """``stylegraft demo``: every example of the paper on bundled data, written to ``folder``
    (with ``preview``, each with a quick video and HTML report; not counted in its seconds)."""
    from .demo import EXAMPLES, example_projects

    known = [e.name for e in EXAMPLES]
    for n in names or []:
        if n not in known:
            raise ProjectError(unknown_name("demo example", n, known))
    rows = []
    for ex, project in example_projects(Path(folder), names):
        if on_example:
            on_example(ex.name)
        t0 = time.perf_counter()
        run = run_project(project)
        seconds = time.perf_counter() - t0
        if preview:
            from .html_report import FAST, write_previews

            run.outputs += write_previews(run, project, FAST)
        rows.append(demo_row(ex.name, run, seconds))
    return rows


def suggest_file(neutral: str | os.PathLike, styled: str | os.PathLike, target: str | os.PathLike,
                 output: str | os.PathLike, animation: str | None = None) -> tuple[Project, list[str]]:
    """``stylegraft suggest``: groups and mapping proposed from names and topology, saved as a
    project file the user edits. Paths in it are relative to the project file's folder."""
    from .project import save_project
    from .suggest import suggest, suggest_project

    source = load_motion(neutral)
    target_motion = load_motion(target, animation=_animation_key(animation))
    output = Path(output).resolve()
    target = Path(target).resolve()
    suffix = target.suffix.lower() if target.suffix.lower() in (".glb", ".gltf") else ".bvh"
    styled_out = output.parent / f"{target.stem}_styled{suffix}"  # beside the project, not the input
    project = suggest_project(Path(neutral).resolve(), Path(styled).resolve(), target,
                              source.skeleton, target_motion.skeleton, target_motion,
                              output_path=styled_out, source_motion=source, base_dir=output.parent)
    if animation:
        project = project.model_copy(update={"target": project.target.model_copy(update={"animation": animation})})
    save_project(project, output)
    notes = suggest(source.skeleton, target_motion.skeleton, source, target_motion).notes
    return project, notes
