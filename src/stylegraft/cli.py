"""The ``stylegraft`` command: a thin typed layer over :mod:`stylegraft.pipeline`.

Every command checks its paths before work, prints rich tables for people and ``--json`` for
scripts, and turns a :class:`~stylegraft.errors.StylegraftError` into one line on stderr and exit
code 2 — never a traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table
from rich.tree import Tree

from . import pipeline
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
    info = pipeline.inspect_file(_existing(file), animation=animation)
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
    notes = pipeline.convert_file(_existing(src), dst, animation=animation)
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
    motion = pipeline.write_creature(name, output, frames=frames)
    if not quiet:
        out.print(f"wrote {output}: {motion.skeleton.num_joints} joints, {motion.num_frames} frames")


def main() -> None:
    """Console entry point: user errors become one line and exit code 2."""
    try:
        app(standalone_mode=False)
    except StylegraftError as exc:
        err.print(f"[red]error:[/] {exc}", highlight=False)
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
