"""The ``stylegraft`` command: a thin typed layer over :mod:`stylegraft.pipeline`.

Every command checks its paths before work, prints rich tables for people and ``--json`` for
scripts, and turns a :class:`~stylegraft.errors.StylegraftError` into one line on stderr and exit
code 2 — never a traceback.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.tree import Tree

from .errors import StylegraftError

app = typer.Typer(
    help="Graft the style of one character's motion onto a character with a different body.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)

JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON instead of tables.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")]


def _pipeline():
    """The pipeline, imported on first use: ``stylegraft --help`` and ``inspect`` stay fast."""
    from . import pipeline

    return pipeline


def load_project(path: Path):
    from .project import load_project as load

    return load(path)


def _existing(path: Path, what: str = "file") -> Path:
    if not path.exists():
        raise StylegraftError(f"{path}: no such {what}")
    return path


def _print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, default=float) + "\n")


@app.command()
def inspect(
    file: Annotated[Path, typer.Argument(help="A .bvh, .gltf or .glb file.")],
    animation: Annotated[str | None, typer.Option(help="glTF animation name or index.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Show a file's joint tree, joint count, end sites, frames, fps, channels and limb chains."""
    info = _pipeline().inspect_file(_existing(file), animation=animation)
    if as_json:
        _print_json(info)
        return
    tree = Tree(f"[bold]{file.name}[/]  {info['joints']} joints, {info['end_sites']} end sites")
    nodes: list[Tree] = []
    for name, parent, ch in zip(info["joint_names"], info["parents"], info["channels"]):
        label = f"{name} [dim]{' '.join(ch)}[/]" if ch else name
        nodes.append((tree if parent < 0 else nodes[parent]).add(label))
    out.print(tree)
    out.print(
        f"frames {info['frames']}  fps {info['fps']:g}  duration {info['duration_s']:.3f} s  "
        f"height {info['height']:.4g}"
    )
    if info.get("animations"):
        out.print("animations: " + ", ".join(info["animations"]))
    table = Table("limb chain", "joints", title="limb chains")
    for chain in info["limb_chains"]:
        table.add_row(chain[-1], " > ".join(chain))
    out.print(table)


@app.command()
def convert(
    src: Annotated[Path, typer.Argument(help="Input .bvh, .gltf or .glb.")],
    dst: Annotated[Path, typer.Argument(help="Output .bvh, .gltf or .glb.")],
    animation: Annotated[str | None, typer.Option(help="glTF animation to convert.")] = None,
    quiet: QuietOpt = False,
) -> None:
    """Convert BVH <-> glTF; prints what the target format cannot carry."""
    notes = _pipeline().convert_file(_existing(src), dst, animation=animation)
    if not quiet:
        for note in notes:
            err.print(f"[yellow]note:[/] {note}")
        out.print(f"wrote {dst}")


@app.command()
def creature(
    name: Annotated[str, typer.Argument(help="dragon, trex, three-headed, snake, human or spider.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output .bvh, .gltf or .glb.")],
    frames: Annotated[int | None, typer.Option(help="Frame count (default: the paper's Table 1).")] = None,
    quiet: QuietOpt = False,
) -> None:
    """Write one of the test creatures with its own neutral motion."""
    motion = _pipeline().write_creature(name, output, frames=frames)
    if not quiet:
        out.print(f"wrote {output}: {motion.skeleton.num_joints} joints, {motion.num_frames} frames")


@contextmanager
def _progress(quiet: bool, label: str) -> Iterator[Callable[[int, int], None] | None]:
    """A rich progress bar fed by the solver's level callback (nothing when quiet or not a terminal:
    a transient bar on a pipe or log leaves a stray blank line on stderr)."""
    if quiet or not err.is_terminal:
        yield None
        return
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err, transient=True) as bar:
        task = bar.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def _print_report(report: dict[str, Any], title: str) -> None:
    o = report["overall"]
    table = Table("group", "pos err mean", "pos err max", "corr", "posture src/tgt °",
                  "amp ratio req/got", title=title)
    for g in report["groups"]:
        p, a = g.get("position"), g.get("amplitude")
        table.add_row(
            f"{g['source']} → {g['target']}",
            f"{p['mean_rel']:.2%}" if p else "-", f"{p['max_rel']:.2%}" if p else "-",
            f"{p['angle_correlation']:.2f}" if p else "-",
            f"{p['posture_shift_source_deg']:.1f} / {p['posture_shift_target_deg']:.1f}" if p else "-",
            f"{a['requested_ratio']:.2f} / {a['achieved_ratio']:.2f}" if a and a["achieved_ratio"] else "-",
        )
    out.print(table)
    out.print(
        f"bone length err {o['bone_length_error_rel']:.1e}  jitter ×{o['jitter_ratio']:.2f}  "
        f"foot sliding {o['foot_sliding_before']:.2f} → {o['foot_sliding_after']:.2f}  "
        f"unconstrained dev {o['unconstrained_deviation_max_rel']:.2%}  "
        f"solve {report['stages_s'].get('solve', 0):.2f} s"
    )
    for u in report["unreached"]:
        err.print(f"[yellow]not reached:[/] {u['constraint']}: mean {u['mean']:.4g} max {u['max']:.4g} "
                  f"(tolerance {u['tolerance_mean']:.4g}/{u['tolerance_max']:.4g}), missed by {u['missed_by']:.4g}")


def _show_run(result: Any, title: str, as_json: bool, quiet: bool) -> None:
    """A transfer's report: JSON for scripts, or the table and the files written."""
    if as_json:
        _print_json(result.report)
    elif not quiet:
        _print_report(result.report, title)
        out.print("wrote " + ", ".join(str(p) for p in result.outputs))


@app.command()
def run(
    project_file: Annotated[Path, typer.Argument(help="The project YAML.")],
    no_preview: Annotated[bool, typer.Option("--no-preview", help="Skip the video and HTML report.")] = False,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Run a project: extract the style, transfer it, write the output, its quality report and
    (unless --no-preview) a side-by-side video and an HTML report beside them."""
    project = load_project(_existing(project_file))
    with _progress(quiet or as_json, "solving") as progress:
        result = _pipeline().run_project(project, progress=progress, preview=not no_preview)
    _show_run(result, project_file.name, as_json, quiet)


@app.command()
def extract(
    project_file: Annotated[Path, typer.Argument(help="A project YAML with a source section.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Style file to write (.json).")],
    quiet: QuietOpt = False,
) -> None:
    """Extract the source groups' features once into a reusable style file."""
    project = load_project(_existing(project_file))
    if project.source is None:
        raise StylegraftError(f"{project_file}: extract needs a 'source' section (this project names a style file)")
    style = _pipeline().extract_to_file(project, output)
    if not quiet:
        out.print(f"wrote {output}: {len(style.groups)} groups, {style.num_frames} frames at {style.fps:g} fps")


@app.command("transfer")
def transfer_cmd(
    style: Annotated[Path, typer.Argument(help="A style file from `stylegraft extract`.")],
    target: Annotated[Path, typer.Argument(help="The target motion (.bvh, .gltf, .glb).")],
    mapping: Annotated[Path, typer.Option("--mapping", "-m", help="Project YAML with target groups and mapping.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output .bvh or .glb.")],
    animation: Annotated[str | None, typer.Option(help="glTF animation of the target.")] = None,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Apply a saved style to a target with a mapping (features are not extracted again)."""
    project = load_project(_existing(mapping))
    with _progress(quiet or as_json, "solving") as progress:
        result = _pipeline().transfer_files(_existing(style), _existing(target), project, output,
                                         animation=animation, progress=progress)
    _show_run(result, target.name, as_json, quiet)


@app.command()
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the results.")] = Path("stylegraft-demo"),
    only: Annotated[list[str] | None, typer.Option("--only", help="Run only these examples (repeatable).")] = None,
    no_preview: Annotated[bool, typer.Option("--no-preview", help="Skip the videos and HTML reports.")] = False,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Run the paper's examples on bundled data: sad dragon, angry T-Rex, proud three-headed
    creature, tired snake, angry human, spider and sad Fox (each with a video and HTML report)."""
    from .demo import EXAMPLES

    names = list(only) if only else None
    total = len(names) if names else len(EXAMPLES)
    if quiet or as_json:
        rows = _pipeline().run_demo(output, names, preview=not no_preview)
    else:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=err, transient=True, disable=not err.is_terminal) as bar:
            task = bar.add_task("demo", total=total)
            seen: list[str] = []

            def step(name: str) -> None:
                if seen:
                    bar.advance(task)
                seen.append(name)
                bar.update(task, description=f"demo: {name}")

            rows = _pipeline().run_demo(output, names, on_example=step, preview=not no_preview)
    if as_json:
        _print_json(rows)
        return
    if quiet:
        return
    table = Table("example", "joints", "frames", "groups", "group joints", "seconds",
                  "pos err mean", "pos err max", "amp err", "jitter", "feet slide",
                  title=f"stylegraft demo → {output}")
    for r in rows:
        table.add_row(r["example"], str(r["joints"]), str(r["frames"]), str(r["groups"]),
                      str(r["group_joints"]), f"{r['seconds']:.2f}", f"{r['mean_error']:.2%}",
                      f"{r['max_error']:.2%}", f"{r['amplitude_error']:.1%}", f"×{r['jitter_ratio']:.2f}",
                      f"{r['foot_sliding_before']:.2f}→{r['foot_sliding_after']:.2f}")
    out.print(table)
    for r in rows:
        for u in r["unreached"]:
            err.print(f"[yellow]{r['example']}: not reached:[/] {u} (see its .report.json)")


@app.command()
def suggest(
    source: Annotated[Path, typer.Argument(help="The neutral source clip.")],
    target: Annotated[Path, typer.Argument(help="The target character's motion.")],
    styled: Annotated[Path, typer.Option("--styled", "-s", help="The stylized source clip.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Project YAML to write.")] = Path("project.yaml"),
    animation: Annotated[str | None, typer.Option(help="glTF animation of the target.")] = None,
    quiet: QuietOpt = False,
) -> None:
    """Propose groups on both skeletons and a mapping by role, written as an editable project."""
    project, notes = _pipeline().suggest_file(_existing(source), _existing(styled), _existing(target),
                                           output, animation=animation)
    if quiet:
        return
    table = Table("source group", "→", "target groups", "mode", title=f"suggested mapping → {output}")
    for m in project.mapping:
        table.add_row(m.source, "→", ", ".join(m.target), m.mode)
    out.print(table)
    for note in notes:
        err.print(f"[yellow]note:[/] {note}")
    out.print(f"edit {output}, then: stylegraft run {output}")


@app.command()
def schema() -> None:
    """Print the JSON Schema of the project file."""
    from .project import project_json_schema

    _print_json(project_json_schema())


@app.command("batch")
def batch_cmd(
    manifest: Annotated[Path, typer.Argument(help="The batch manifest YAML (styles, characters, output).")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Output folder (replaces the manifest's output.dir).")] = None,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="Workers of the local Dask cluster (default: one per CPU).")] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="Use an existing Dask cluster: tcp://HOST:PORT of its scheduler.")] = None,
    retry_failed: Annotated[bool, typer.Option("--retry-failed", help="Run again jobs that failed before on the same inputs.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Run every job, even those up to date.")] = False,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Apply styles to many clips and characters (a manifest's cross product) on Dask; re-running
    skips jobs that are up to date. Exit code 1 if any job failed."""
    from .batch import run_batch

    def fmt_s(s: float | None) -> str:
        return "-" if s is None else f"{int(s) // 60}:{int(s) % 60:02d}"

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("[red]{task.fields[failed]} failed[/]  {task.fields[left]} left  "
                             "ETA {task.fields[eta]}"),
                  TimeElapsedColumn(), console=err, transient=True, disable=quiet or as_json) as bar:
        task = bar.add_task("batch", total=None, failed=0, left="-", eta="-")

        def on_progress(p: Any) -> None:
            skipped = f" ({p.skipped} up to date)" if p.skipped else ""
            bar.update(task, description=f"batch: {p.phase}{skipped}", total=p.to_run or None,
                       completed=p.done + p.failed, failed=p.failed, left=p.remaining, eta=fmt_s(p.eta_s))

        result = run_batch(_existing(manifest), output_dir=output, workers=workers, scheduler=scheduler,
                           retry_failed=retry_failed, force=force, progress=on_progress)
    if as_json:
        _print_json(result.to_dict())
    elif not quiet:
        table = Table("style", "character", "target", "status", "pos err mean", "pos err max", "amp err",
                      "jitter", "feet slide", "seconds", title=f"stylegraft batch → {result.output_dir}")
        for j in result.jobs:
            q = j.quality or {}
            status = {"done": "[green]done[/]", "skipped": "up to date", "failed": "[red]failed[/]"}[j.status]
            cells = ([f"{q['positional_error_mean_rel']:.2%}", f"{q['positional_error_max_rel']:.2%}",
                      f"{q['amplitude_ratio_error_rel']:.1%}", f"×{q['jitter_ratio']:.2f}",
                      f"{q['foot_sliding_before']:.2f}→{q['foot_sliding_after']:.2f}"] if q else ["-"] * 5)
            table.add_row(j.style, j.character, Path(j.target).name, status, *cells,
                          "-" if j.seconds is None else f"{j.seconds:.2f}")
        out.print(table)
        for j in result.failed:
            err.print(f"[red]failed:[/] {j.style} → {j.character}/{Path(j.target).name}: {j.error}",
                      highlight=False)
        c = result.counts
        ran = (f"{c['ran']} run on {result.workers} workers" if c["ran"] else "nothing to run")
        out.print(f"{c['total']} jobs: {c['done']} done, {c['skipped']} up to date, {c['failed']} failed "
                  f"({ran}, {result.seconds:.1f} s); report: {result.report_path}")
    if result.failed:
        raise SystemExit(1)  # (typer.Exit's code is dropped by main()'s standalone_mode=False)


@app.command("bench")
def bench_cmd(
    as_json: JsonOpt = False,
    quick: Annotated[bool, typer.Option("--quick", help="3 runs per case instead of 5 (a smoke test, < 30 s).")] = False,
    scaling: Annotated[bool, typer.Option("--scaling", help="Also the dragon at 1k/10k/100k frames and a synthetic creature at 50/200/1000 joints (time, memory).")] = False,
) -> None:
    """Reproduce the paper's Table 1 on the test creatures: median time per stage, constraint
    error reached, speed-up against the paper, and the edit loop (one group's stiffness changed)."""
    from . import bench

    with Progress(TextColumn("{task.description}"), TimeElapsedColumn(), console=err,
                  transient=True, disable=as_json) as bar:
        task = bar.add_task("bench")
        rows = bench.run_bench(quick=quick, scaling=scaling,
                               on_step=lambda s: bar.update(task, description=f"bench: {s}"))
    if as_json:
        _print_json(rows)
    else:
        bench.print_tables(rows, out)


@app.command("render")
def render_cmd(
    clips: Annotated[list[Path], typer.Argument(help="Motion files (.bvh, .gltf, .glb), drawn left to right.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output .mp4 or .gif video, or .png contact sheet.")],
    views: Annotated[str, typer.Option(help="Camera views, comma-separated: side, front.")] = "side",
    groups: Annotated[Path | None, typer.Option("--groups", "-g", help="Project YAML whose groups colour the clips.")] = None,
    fps: Annotated[float | None, typer.Option(help="Output frame rate (default: the clips').")] = None,
    size: Annotated[str, typer.Option(help="Size of one panel in pixels, WIDTHxHEIGHT.")] = "560x420",
    duration: Annotated[float | None, typer.Option(help="Seconds to render (default: the longest clip).")] = None,
    frames: Annotated[int, typer.Option(help="Frames in a .png contact sheet.")] = 6,
    titles: Annotated[str | None, typer.Option(help="Panel titles, comma-separated (default: file names).")] = None,
    animation: Annotated[str | None, typer.Option(help="glTF animation name or index.")] = None,
    at: Annotated[str | None, typer.Option(help="For a .png: the times to show (seconds, comma-separated).")] = None,
    quiet: QuietOpt = False,
) -> None:
    """Draw clips side by side as skeletons (groups coloured, ground grid, following camera)."""
    from .render import render_files

    path = render_files([_existing(c) for c in clips], output, views=views,
                        project_file=_existing(groups) if groups else None, fps=fps, size=size,
                        duration_s=duration, sheet_frames=frames, titles=titles, animation=animation, at=at)
    if not quiet:
        out.print(f"wrote {path}")


@app.command()
def plot(
    project_file: Annotated[Path, typer.Argument(help="The project YAML.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output .svg or .png.")],
    joints: Annotated[str | None, typer.Option(help="Target joints to plot, comma-separated (default: one per amplitude group).")] = None,
    rerun: Annotated[bool, typer.Option("--rerun", help="Run the project again even if its output is current.")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Plot joint angles (target neutral vs stylized, source ranges as bands) and RV angles."""
    from .plots import plot_project

    names = [j.strip() for j in joints.split(",") if j.strip()] if joints else None
    path = plot_project(_existing(project_file), output, joints=names, rerun=rerun)
    if not quiet:
        out.print(f"wrote {path}")


@app.command("report")
def report_cmd(
    project_file: Annotated[Path, typer.Argument(help="The project YAML.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output .html file.")],
    rerun: Annotated[bool, typer.Option("--rerun", help="Run the project again even if its output is current.")] = False,
    player_fps: Annotated[float, typer.Option(help="Frame rate of the clips in the 3D player.")] = 30.0,
    quiet: QuietOpt = False,
) -> None:
    """Write one self-contained HTML report: setup, quality numbers, plots and a 3D player."""
    from .html_report import report_project

    path = report_project(_existing(project_file), output, rerun=rerun, player_fps=player_fps)
    if not quiet:
        out.print(f"wrote {path}")


@app.command()
def studio(
    path: Annotated[Path | None, typer.Argument(help="A project YAML, or a project folder (default: the current folder).")] = None,
    port: Annotated[int, typer.Option(help="Port of the web page (the next free one if taken).")] = 8080,
    host: Annotated[str, typer.Option(help="Address to listen on; 127.0.0.1 keeps the studio private to this machine.")] = "127.0.0.1",
) -> None:
    """Open the studio in the browser: load clips, click joints into groups, map, align, solve, save."""
    import time

    from .studio import serve

    running = serve(_existing(path or Path("."), "project file or folder"), host=host, port=port)
    out.print(f"stylegraft studio: {running.url}  (reads and writes only in {running.folder.root}; Ctrl+C stops)")
    if host not in ("127.0.0.1", "localhost", "::1"):
        err.print(f"[yellow]note:[/] listening on {host}: anyone who can reach it can read and write the folder")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        running.stop()


def main() -> None:
    """Console entry point: user errors become one line and exit code 2."""
    try:
        code = app(standalone_mode=False)  # click returns (not raises) typer.Exit codes here
        if isinstance(code, int) and code:
            raise SystemExit(code)
    except StylegraftError as exc:
        from rich.markup import escape

        # escape: a message's "[x, y, z]" is text, not markup; soft_wrap: one line, never wrapped
        err.print(f"[red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        raise SystemExit(2) from None
    except (typer.Abort, KeyboardInterrupt):
        err.print("[red]aborted[/]")
        raise SystemExit(130) from None
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except Exception as exc:  # click usage errors carry their own exit code and message
        import click

        if isinstance(exc, click.ClickException):
            exc.show()
            raise SystemExit(exc.exit_code) from None
        raise


if __name__ == "__main__":
    main()
