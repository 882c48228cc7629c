"""Batch: a few styles onto many clips and characters, on a Dask cluster (``stylegraft batch``).

A batch manifest (YAML) names styles (saved style files, or source pairs whose features are
extracted once), target characters (clips or globs, plus the target groups and mapping, inline or
taken from a project YAML) and the output layout. The job list is the cross product
style × character × clip, and every job is exactly ``stylegraft transfer`` for that style file,
clip and mapping (:func:`stylegraft.pipeline.transfer_files`), run on a Dask worker: by default a
:class:`distributed.LocalCluster` sized to the machine, or an existing cluster given by its
scheduler address. Paths are passed to workers as absolute paths, so inputs and the output
folder must be on a filesystem every worker sees at the same path.

Beside the outputs, ``.stylegraft-batch/state.json`` records for each job the hashes of its inputs
(style, target clip, mapping and solver settings, stylegraft version) and of the files it wrote;
a re-run skips jobs whose outputs are complete and up to date, and jobs that failed with a user
error (:class:`~stylegraft.errors.StylegraftError`) on unchanged inputs. Outputs are written
atomically by the pipeline, so an interrupted job leaves no partial file; stray temporary files of
a killed run are removed before jobs are run again. ``batch-report.json`` holds every job's
status, error and quality numbers. See ``docs/batch.md``.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import logging
import os
import platform
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from . import __version__
from .errors import ProjectError, StylegraftError
from .io import MOTION_SUFFIXES, atomic_write, file_sha256
from .project import (
    GroupSpec,
    MappingSpec,
    Project,
    SolveSpec,
    SourceSpec,
    TimingMode,
    TimingSpec,
    load_project,
    load_yaml_file,
    problems_error,
    save_project,
    validation_problems,
)

__all__ = [
    "BatchError",
    "BatchProgress",
    "BatchResult",
    "JobOutcome",
    "Manifest",
    "load_manifest",
    "plan_batch",
    "run_batch",
]

STATE_DIR = ".stylegraft-batch"
STATE_FILE = "state.json"
REPORT_FILE = "batch-report.json"
STATE_FORMAT = "stylegraft-batch-state"
STATE_VERSION = 1
DEFAULT_LAYOUT = "{character}/{target_stem}_{style}.{ext}"
LAYOUT_FIELDS = ("style", "character", "target_stem", "target_name", "ext")
GLTF_SUFFIXES = (".gltf", ".glb")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_GLOB_CHARS = set("*?[")
_SAVE_EVERY_S = 0.5
CONNECT_TIMEOUT_S = 20.0  # seconds to reach an existing scheduler

log = logging.getLogger(__name__)


class BatchError(StylegraftError):
    """The batch cannot run: no cluster, workers that cannot see the files, conflicting options."""


# ---------------------------------------------------------------------------------------------
# the manifest
# ---------------------------------------------------------------------------------------------


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


_REL = "relative to the manifest's folder"


class StyleEntry(_Spec):
    """One style: a saved style file, a source pair to extract once, or a project's source."""

    file: Path | None = Field(default=None, description="a style file from `stylegraft extract`, " + _REL)
    source: SourceSpec | None = Field(
        default=None, description="neutral + styled clips and source groups, extracted once per batch"
    )
    project: Path | None = Field(
        default=None, description="a project YAML whose source (or style file) gives the style, " + _REL
    )
    neutral_timing: TimingMode | None = Field(
        default=None, description="with source: how neutral and styled clips are aligned (default dtw)"
    )
    feature_smoothing_s: float | None = Field(
        default=None, ge=0, description="with source: smoothing width (s) of the features (default 0.05)"
    )

    @model_validator(mode="after")
    def _one_kind(self) -> StyleEntry:
        given = [k for k in ("file", "source", "project") if getattr(self, k) is not None]
        if len(given) != 1:
            what = "none" if not given else " and ".join(given)
            raise ValueError(f"give exactly one of file, source or project (got {what})")
        if self.source is None:
            extra = [k for k in ("neutral_timing", "feature_smoothing_s") if getattr(self, k) is not None]
            if extra:
                raise ValueError(f"{' and '.join(extra)}: only for a style given by `source`; remove it")
        return self


class CharacterEntry(_Spec):
    """One target character: its clips and its target groups + mapping (inline or from a project)."""

    clips: list[str] = Field(
        min_length=1, description="target clips (.bvh, .gltf, .glb) or glob patterns, " + _REL
    )
    animation: str | None = Field(default=None, description="glTF clips: the animation to restyle")
    styles: list[str] | None = Field(
        default=None, description="only these styles onto this character (default: every style)"
    )
    project: Path | None = Field(
        default=None,
        description="a project YAML to take target groups, feet, mapping, timing and solve from; "
        "keys given here replace the project's",
    )
    groups: dict[str, GroupSpec] | None = Field(default=None, description="the target groups of body parts")
    feet: Any = Field(default=None, description="auto, none or a list of foot joints (default auto)")
    mapping: list[MappingSpec] | None = Field(
        default=None, min_length=1, description="which source group drives which target groups"
    )
    timing: TimingSpec | None = Field(default=None, description="temporal alignment (as in a project)")
    solve: SolveSpec | None = Field(default=None, description="solver settings (as in a project)")

    @field_validator("clips", mode="before")
    @classmethod
    def _clip_list(cls, v: Any) -> Any:
        if isinstance(v, str):
            v = [v]
        if isinstance(v, list):
            for x in v:
                if isinstance(x, str) and not x.strip():
                    raise ValueError("a clip path is empty; give a file name or a glob like clips/*.bvh")
        return v

    @field_validator("clips")
    @classmethod
    def _clip_suffix(cls, v: list[str]) -> list[str]:
        for x in v:
            if not _is_glob(x) and Path(x).suffix.lower() not in MOTION_SUFFIXES:
                raise ValueError(f"{x!r} is not a motion file; clips must be .bvh, .gltf or .glb files")
        return v

    @field_validator("animation", mode="before")
    @classmethod
    def _animation_index(cls, v: Any) -> Any:
        return str(v) if isinstance(v, int) and not isinstance(v, bool) else v

    @model_validator(mode="after")
    def _has_setup(self) -> CharacterEntry:
        if self.project is None:
            missing = [k for k in ("groups", "mapping") if getattr(self, k) is None]
            if missing:
                raise ValueError(
                    f"missing {' and '.join(missing)}; give the target groups and the mapping here, "
                    "or `project: <project.yaml>` to take them from"
                )
        return self


class OutputEntry(_Spec):
    """Where the outputs go."""

    dir: Path = Field(default=Path("batch-output"), description="output folder, " + _REL + " (-o replaces it)")
    layout: str = Field(
        default=DEFAULT_LAYOUT,
        description="output file of each job, relative to dir; fields: " + ", ".join(
            "{" + f + "}" for f in LAYOUT_FIELDS),
    )

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str) -> str:
        sample = {"style": "s", "character": "c", "target_stem": "t", "target_name": "t.bvh", "ext": "bvh"}
        try:
            name = v.format(**sample)
        except KeyError as exc:
            raise ValueError(
                f"unknown field {{{exc.args[0]}}} in the layout; use {', '.join('{' + f + '}' for f in LAYOUT_FIELDS)}"
            ) from None
        except (IndexError, ValueError) as exc:
            raise ValueError(f"the layout {v!r} is not a valid template ({exc}); "
                             "write fields as {style}, {target_stem}, ...") from None
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise ValueError(f"the layout {v!r} must be a path inside the output folder (relative, no ..)")
        if Path(name).suffix.lower() not in MOTION_SUFFIXES:
            raise ValueError(f"the layout {v!r} must end in .bvh, .gltf, .glb or .{{ext}} (the clip's format)")
        if "{style}" not in v:
            raise ValueError(f"the layout {v!r} has no {{style}}, so every style would write the same file")
        return v


def _check_name(name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"name {name!r} may only hold letters, digits, _ . - (it is used in file "
                         "names); rename it")
    return name


Name = Annotated[str, AfterValidator(_check_name)]


class Manifest(_Spec):
    """A batch: styles × characters × clips."""

    styles: dict[Name, StyleEntry] = Field(min_length=1, description="the styles to apply, by name")
    characters: dict[Name, CharacterEntry] = Field(
        min_length=1, description="the target characters, by name"
    )
    output: OutputEntry = Field(default_factory=OutputEntry, description="output folder and layout")
    base_dir: Path = Field(default_factory=Path.cwd, exclude=True)

    @field_validator("styles", mode="before")
    @classmethod
    def _style_shorthand(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {k: {"file": s} if isinstance(s, str) else s for k, s in v.items()}
        return v

    @model_validator(mode="after")
    def _known_styles(self) -> Manifest:
        for cname, ch in self.characters.items():
            for s in ch.styles or []:
                if s not in self.styles:
                    from .errors import unknown_name

                    raise ValueError(f"characters.{cname}.styles: "
                                     + unknown_name("style", s, self.styles, "styles"))
        return self

    def resolve(self, path: str | os.PathLike) -> Path:
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.base_dir / p


def load_manifest(path: str | os.PathLike) -> Manifest:
    """Read and validate a batch manifest; every problem becomes one line of one ProjectError."""
    path = Path(path)
    data = load_yaml_file(path, "batch manifest")
    if not isinstance(data, dict):
        raise ProjectError(f"{path}: the top level must be a mapping with styles:, characters: "
                           f"and output:, got {type(data).__name__}")
    if "base_dir" in data:
        raise ProjectError(f"{path}: base_dir: this key is not allowed (paths are relative to the "
                           "manifest's folder); remove it")
    try:
        return Manifest.model_validate({**data, "base_dir": Path(os.path.abspath(path)).parent})
    except ValidationError as exc:
        problems = [p.replace(".[key]:", " (the name):") for p in validation_problems(exc, Manifest)]
        raise problems_error(str(path), problems, "the batch manifest") from None


def _is_glob(s: str) -> bool:
    return any(c in _GLOB_CHARS for c in s)


# ---------------------------------------------------------------------------------------------
# the plan: styles, characters and the job list
# ---------------------------------------------------------------------------------------------


@dataclass
class PlannedStyle:
    """A style as the jobs use it: a style file, possibly extracted by this batch first."""

    name: str
    path: Path  # the style file the jobs read
    key: str  # hash of what the style is made of (the file, or the extraction inputs)
    extract: Project | None = None  # set when the batch extracts it (into path)


@dataclass
class Job:
    """One transfer: a style file onto one clip of one character."""

    style: str
    character: str
    target: Path
    output: Path
    animation: str | None
    key: dict[str, str]

    @property
    def report(self) -> Path:
        return self.output.with_suffix(".report.json")


@dataclass
class Plan:
    manifest: Manifest
    output_dir: Path
    styles: dict[str, PlannedStyle]
    projects: dict[str, Project]  # per character: the mapping project every job of it uses
    jobs: list[Job]

    @property
    def state_dir(self) -> Path:
        return self.output_dir / STATE_DIR

    def character_yaml(self, character: str) -> Path:
        return self.state_dir / "characters" / f"{character}.yaml"

    def folders(self) -> list[Path]:
        """Every folder the workers read from or write to (they must all see them)."""
        found = {self.output_dir, *(j.target.parent for j in self.jobs)}
        for st in self.styles.values():
            if st.extract is None:
                found.add(st.path.parent)
            else:
                src = st.extract.source
                assert src is not None
                found |= {st.extract.resolve(src.neutral).parent, st.extract.resolve(src.styled).parent}
        return sorted(found)

    def command(self, job: Job) -> list[str]:
        """The single ``stylegraft transfer`` command that does what this job does."""
        cmd = ["stylegraft", "transfer", str(self.styles[job.style].path), str(job.target),
               "--mapping", str(self.character_yaml(job.character)), "-o", str(job.output)]
        return cmd + (["--animation", job.animation] if job.animation else [])


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _extraction_key(project: Project) -> str:
    src = project.source
    assert src is not None
    return _digest({
        "stylegraft": __version__,
        "neutral": file_sha256(project.resolve(src.neutral)),
        "styled": file_sha256(project.resolve(src.styled)),
        "source": src.model_dump(mode="json", exclude={"neutral", "styled"}),
        "timing_neutral": project.timing.neutral,
        "feature_smoothing_s": project.solve.feature_smoothing_s,
    })


def _existing_style(name: str, path: Path, problems: list[str], missing: str) -> PlannedStyle | None:
    """A saved style file as planned, keyed by its hash; None (and ``missing`` noted) if absent."""
    if not path.is_file():
        problems.append(missing)
        return None
    return PlannedStyle(name, path, file_sha256(path))


def _plan_style(m: Manifest, name: str, entry: StyleEntry, state_dir: Path,
                problems: list[str]) -> PlannedStyle | None:
    where = f"styles.{name}"
    if entry.file is not None:
        path = m.resolve(entry.file)
        return _existing_style(name, path, problems, f"{where}.file: no such style file {path}; check the path")
    if entry.project is not None:
        try:
            project = load_project(m.resolve(entry.project))
        except StylegraftError as exc:
            problems.append(f"{where}.project: {exc}")
            return None
        if project.style is not None:
            path = project.resolve(project.style)
            return _existing_style(name, path, problems, f"{where}.project: its style file {path} does not exist")
        where += ".project"
    else:
        assert entry.source is not None
        timing = TimingSpec() if entry.neutral_timing is None else TimingSpec(neutral=entry.neutral_timing)
        solve = (SolveSpec() if entry.feature_smoothing_s is None
                 else SolveSpec(feature_smoothing_s=entry.feature_smoothing_s))
        # Only what pipeline.extract_project_style reads: source, style, timing, solve, base_dir.
        project = Project.model_construct(source=entry.source, style=None, timing=timing, solve=solve,
                                          base_dir=m.base_dir)
    src = project.source
    assert src is not None
    missing = [f"{k}: {project.resolve(f)}" for k, f in (("neutral", src.neutral), ("styled", src.styled))
               if not project.resolve(f).is_file()]
    if missing:
        problems.append(f"{where}: missing source files: " + "; ".join(missing))
        return None
    return PlannedStyle(name, state_dir / "styles" / f"{name}.json", _extraction_key(project), project)


def _resolve_clips(m: Manifest, name: str, ch: CharacterEntry, output_dir: Path,
                   problems: list[str]) -> list[Path]:
    clips: list[Path] = []
    for i, pattern in enumerate(ch.clips):
        where = f"characters.{name}.clips[{i}]"
        full = m.resolve(pattern)
        if _is_glob(pattern):
            found = [Path(p) for p in sorted(glob.glob(str(full), recursive=True))]
            found = [p for p in found if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES
                     and not _inside(p, output_dir)]
            if not found:
                problems.append(f"{where}: {pattern!r} matches no .bvh, .gltf or .glb file "
                                f"(looked for {full})")
            clips += found
        elif not full.is_file():
            problems.append(f"{where}: no such clip {full}; check the path")
        else:
            clips.append(full)
    unique: dict[Path, None] = {}
    for c in clips:
        unique.setdefault(Path(os.path.normpath(c)), None)
    return list(unique)


def _inside(p: Path, folder: Path) -> bool:
    try:
        Path(os.path.abspath(p)).relative_to(os.path.abspath(folder))
        return True
    except ValueError:
        return False


def _character_project(m: Manifest, name: str, ch: CharacterEntry, first_clip: Path,
                       style_path: Path, output: Path, problems: list[str]) -> Project | None:
    where = f"characters.{name}"
    base: Project | None = None
    if ch.project is not None:
        try:
            base = load_project(m.resolve(ch.project))
        except StylegraftError as exc:
            problems.append(f"{where}.project: {exc}")
            return None
    animation = ch.animation if ch.animation is not None else (base.target.animation if base else None)
    target: dict[str, Any] = {
        "motion": first_clip,
        "groups": ch.groups if ch.groups is not None else base.target.groups,  # type: ignore[union-attr]
        "feet": ch.feet if "feet" in ch.model_fields_set else (base.target.feet if base else "auto"),
    }
    if animation is not None and first_clip.suffix.lower() in GLTF_SUFFIXES:
        target["animation"] = animation
    data: dict[str, Any] = {
        "style": style_path,
        "target": target,
        "mapping": ch.mapping if ch.mapping is not None else base.mapping,  # type: ignore[union-attr]
        "output": output,
        "base_dir": m.base_dir,
    }
    for key in ("timing", "solve"):
        value = getattr(ch, key) if getattr(ch, key) is not None else (getattr(base, key) if base else None)
        if value is not None:
            data[key] = value
    try:
        return Project.model_validate(data)
    except ValidationError as exc:
        renames = {"target.groups": "groups", "target.feet": "feet", "target.animation": "animation"}
        for line in validation_problems(exc, Project):
            for old, new in renames.items():
                if line.startswith(old):
                    line = new + line[len(old):]
            problems.append(f"{where}.{line}")
        return None


def _mapping_key(project: Project) -> str:
    data = project.model_dump(mode="json", include={"target", "mapping", "timing", "solve"})
    data["target"].pop("motion", None)
    return _digest({"stylegraft": __version__, **data})


def plan_batch(manifest: Manifest, output_dir: str | os.PathLike | None = None,
               name: str | None = None) -> Plan:
    """The job list of a manifest, with every input checked; all problems in one ProjectError
    (``name``: the manifest file, for messages)."""
    m = manifest
    out = Path(os.path.abspath(Path(output_dir).expanduser())) if output_dir else m.resolve(m.output.dir)
    problems: list[str] = []
    styles = {n: s for n, e in m.styles.items() if (s := _plan_style(m, n, e, out / STATE_DIR, problems))}
    projects: dict[str, Project] = {}
    jobs: list[Job] = []
    target_sha: dict[Path, str] = {}
    for cname, ch in m.characters.items():
        clips = _resolve_clips(m, cname, ch, out, problems)
        names = ch.styles if ch.styles is not None else list(m.styles)
        if not clips or not all(n in styles for n in names):
            continue
        char_jobs = []
        for clip in clips:
            fields = {"character": cname, "target_stem": clip.stem, "target_name": clip.name,
                      "ext": clip.suffix.lower().lstrip(".")}
            for sname in names:
                output = out / m.output.layout.format(style=sname, **fields)
                animation = ch.animation if clip.suffix.lower() in GLTF_SUFFIXES else None
                char_jobs.append(Job(sname, cname, clip, Path(os.path.normpath(output)), animation, {}))
        project = _character_project(m, cname, ch, clips[0], styles[names[0]].path, char_jobs[0].output,
                                     problems)
        if project is None:
            continue
        if animation := project.target.animation:
            for job in char_jobs:
                if job.target.suffix.lower() in GLTF_SUFFIXES:
                    job.animation = animation
        projects[cname] = project
        mkey = _mapping_key(project)
        for job in char_jobs:
            if job.target not in target_sha:
                target_sha[job.target] = file_sha256(job.target)
            job.key = {"style": styles[job.style].key, "target": target_sha[job.target], "mapping": mkey}
        jobs += char_jobs
    _check_outputs(jobs, target_sha, problems)
    if problems:
        raise problems_error(name or f"batch manifest in {m.base_dir}", problems, "the batch manifest")
    return Plan(m, out, styles, projects, jobs)


def _check_outputs(jobs: list[Job], inputs: dict[Path, str], problems: list[str]) -> None:
    seen: dict[Path, Job] = {}
    clashes = []
    for job in jobs:
        for path in (job.output, job.report):
            other = seen.get(path)
            if other is not None and other is not job:
                clashes.append(f"{path} ({other.style} on {other.target.name} and {job.style} on {job.target.name})")
            seen[path] = job
        if job.output in inputs or job.report in inputs:
            problems.append(f"output.layout: job {job.style} on {job.target} would overwrite the input "
                            f"{job.output}; choose another output folder or layout")
    if clashes:
        more = f" and {len(clashes) - 3} more" if len(clashes) > 3 else ""
        problems.append("output.layout: several jobs would write the same file: " + "; ".join(clashes[:3])
                        + more + "; add {character} or {target_stem} to the layout")


# ---------------------------------------------------------------------------------------------
# what runs on a worker
# ---------------------------------------------------------------------------------------------


def _failure(exc: BaseException) -> dict[str, Any]:
    if isinstance(exc, StylegraftError):
        return {"status": "failed", "error": str(exc), "retry": False}
    return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "retry": True}


def extract_task(project: Project, path: str) -> dict[str, Any]:
    """On a worker: extract one style (the pipeline's extraction) and save it to ``path``."""
    from .pipeline import extract_project_style
    from .style_file import save_style

    t0 = time.perf_counter()
    try:
        save_style(extract_project_style(project), path)
    except Exception as exc:  # noqa: BLE001 - reported, never raised: exceptions need not pickle
        return _failure(exc)
    return {"status": "done", "path": path, "sha256": file_sha256(path), "seconds": time.perf_counter() - t0}


def job_task(style: dict[str, Any], target: str, project: Project, output: str,
             animation: str | None, style_name: str) -> dict[str, Any]:
    """On a worker: one job, exactly ``stylegraft transfer`` (pipeline.transfer_files)."""
    from .pipeline import transfer_files

    if style.get("status") == "failed":
        return {"status": "failed", "retry": style.get("retry", False),
                "error": f"style {style_name!r} could not be extracted: {style['error']}"}
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        run = transfer_files(style["path"], target, project, output, animation=animation)
    except Exception as exc:  # noqa: BLE001 - one job's failure is recorded; the others go on
        return _failure(exc)
    return {"status": "done", "seconds": time.perf_counter() - t0, "cpu_s": time.process_time() - cpu0,
            "outputs": {str(p): file_sha256(p) for p in run.outputs},
            "quality": quality_numbers(run.report), "worker": f"{platform.node()}:{os.getpid()}"}


def quality_numbers(report: dict[str, Any]) -> dict[str, Any]:
    """The quality numbers of a transfer report kept in the batch report."""
    t = report.get("target", {})
    return {**report["overall"], "unreached": [u["constraint"] for u in report.get("unreached", [])],
            "joints": t.get("joints"), "frames": t.get("frames"),
            "solve_s": report.get("stages_s", {}).get("solve")}


def _worker_check(folders: list[str]) -> dict[str, Any]:
    from . import __version__ as version

    return {"stylegraft": version, "missing": [f for f in folders if not os.path.isdir(f)]}


# ---------------------------------------------------------------------------------------------
# running a batch
# ---------------------------------------------------------------------------------------------


@dataclass
class BatchProgress:
    """Where a batch stands: given to the progress callback after every finished job."""

    total: int  # jobs in the manifest
    to_run: int  # jobs this run executes (the rest are up to date or failed unchanged)
    done: int = 0  # of to_run, finished well
    failed: int = 0  # of to_run, failed
    skipped: int = 0  # up to date or failed before on the same inputs
    elapsed_s: float = 0.0
    eta_s: float | None = None
    phase: str = "planning"  # planning, starting, extracting, running, finished
    last: str | None = None  # the job that just finished

    @property
    def remaining(self) -> int:
        return self.to_run - self.done - self.failed


@dataclass
class JobOutcome:
    """One job's line in the batch report."""

    style: str
    character: str
    target: str
    output: str
    status: str  # done, skipped (up to date) or failed
    ran: bool  # whether this run executed it
    error: str | None = None
    quality: dict[str, Any] | None = None
    seconds: float | None = None  # wall time of the job on its worker
    cpu_s: float | None = None  # CPU time of the job (below seconds: the worker waited for a CPU)
    report: str | None = None
    command: list[str] = field(default_factory=list)
    worker: str | None = None  # host:pid of the worker process that ran it


@dataclass
class BatchResult:
    manifest: str
    output_dir: Path
    jobs: list[JobOutcome]
    seconds: float
    workers: int  # workers used (0: nothing needed running)
    scheduler: str | None
    report_path: Path
    state_path: Path
    extracted: list[str] = field(default_factory=list)  # styles this run extracted (once each)

    @property
    def failed(self) -> list[JobOutcome]:
        return [j for j in self.jobs if j.status == "failed"]

    @property
    def counts(self) -> dict[str, int]:
        c = {"total": len(self.jobs), "ran": sum(j.ran for j in self.jobs)}
        for status in ("done", "skipped", "failed"):
            c[status] = sum(j.status == status for j in self.jobs)
        return c

    def to_dict(self) -> dict[str, Any]:
        return {"stylegraft": __version__, "manifest": self.manifest, "output_dir": str(self.output_dir),
                "seconds": self.seconds, "workers": self.workers, "scheduler": self.scheduler,
                "counts": self.counts, "state": str(self.state_path), "extracted": self.extracted,
                "jobs": [asdict(j) for j in self.jobs]}


def _load_state(path: Path) -> dict[str, Any]:
    empty = {"format": STATE_FORMAT, "version": STATE_VERSION, "styles": {}, "jobs": {}}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return empty
    if not isinstance(data, dict) or data.get("format") != STATE_FORMAT or data.get("version") != STATE_VERSION:
        return empty
    data.setdefault("styles", {})
    data.setdefault("jobs", {})
    return data


def _save_state(path: Path, state: dict[str, Any]) -> None:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        json.dump(state, fh, indent=1, sort_keys=True)


def _outputs_intact(outputs: dict[str, str]) -> bool:
    for p, sha in outputs.items():
        try:
            if file_sha256(p) != sha:
                return False
        except OSError:
            return False
    return True


def _remove_stale_parts(paths: list[Path]) -> None:
    """Temporary files (``.NAME.*.part``) a killed run left beside these paths."""
    by_dir: dict[Path, set[str]] = {}
    for p in paths:
        by_dir.setdefault(p.parent, set()).add(p.name)
    for folder, names in by_dir.items():
        if not folder.is_dir():
            continue
        for entry in os.scandir(folder):
            n = entry.name
            if n.startswith(".") and n.endswith(".part") and n[1:].rsplit(".", 2)[0] in names:
                try:
                    os.unlink(entry.path)
                except FileNotFoundError:
                    pass


def default_workers() -> int:
    """Worker processes for a local cluster: one per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# What every job imports, loaded once by the forkserver that forks the local workers.
_WORKER_PRELOAD = ["distributed", "stylegraft.pipeline", "stylegraft.batch"]
# One thread per worker process: two workers each with a BLAS/OpenMP pool as wide as the machine
# would fight over the same cores (a user's own setting of these wins).
_WORKER_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
# the statistical profiler samples every worker's stack every 10 ms; nobody reads it here
_LOCAL_CONFIG: dict[str, Any] = {"distributed.worker.profile.enabled": False}
# forked from a server that has imported stylegraft already: spawned workers each spent ~2 s of
# CPU importing numpy/scipy/numba/distributed, all at once on the same cores
_FORKSERVER_CONFIG = {"distributed.worker.multiprocessing-method": "forkserver"}


def _start_forkserver() -> bool:
    """Start the forkserver of local workers with stylegraft imported; False where there is none.

    Started before Dask is imported here, so its imports overlap this process's cluster start.
    The thread variables must be set before it starts: a forked worker keeps the server's
    environment, not the one Dask sets before starting a worker.
    """
    import multiprocessing
    import multiprocessing.forkserver

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    multiprocessing.get_context("forkserver").set_forkserver_preload(_WORKER_PRELOAD)
    for k in _WORKER_THREAD_ENV:  # Dask's nanny sets them in this process too, for spawned workers
        os.environ.setdefault(k, "1")
    multiprocessing.forkserver.ensure_running()
    return True


class _Cluster:
    """A Dask client on a new LocalCluster or on an existing scheduler."""

    def __init__(self, scheduler: str | None, workers: int) -> None:
        forkserver = scheduler is None and _start_forkserver()
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - a dependency
            raise BatchError("stylegraft batch needs Dask distributed: pip install distributed") from None
        self.cluster = None
        # closed in reverse: the client, the local cluster, then the Dask settings made for it
        with contextlib.ExitStack() as stack:
            if scheduler is None:
                config = {**_LOCAL_CONFIG, **(_FORKSERVER_CONFIG if forkserver else {})}
                # held while the cluster lives: a nanny restarting a dead worker reads it again
                stack.enter_context(dask.config.set(config))
                self.cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR))
                self.client = stack.enter_context(Client(self.cluster))
                self.address = self.cluster.scheduler_address
            else:
                try:
                    self.client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT_S))
                except (OSError, TimeoutError) as exc:
                    raise BatchError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); "
                                     "start it with `dask scheduler` and check the address") from None
                self.address = scheduler
            self._stack = stack.pop_all()

    def check_workers(self, folders: list[Path], timeout_s: float = 60.0) -> int:
        try:
            self.client.wait_for_workers(1, timeout=timeout_s)
        except TimeoutError:
            raise BatchError(f"no Dask worker joined the scheduler at {self.address} within "
                             f"{timeout_s:.0f} s; start workers with `dask worker {self.address}`") from None
        info = self.client.run(_worker_check, [str(f) for f in folders])
        for worker, answer in info.items():
            if answer["stylegraft"] != __version__:
                raise BatchError(f"worker {worker} has stylegraft {answer['stylegraft']}, this is "
                                 f"{__version__}; install the same version on every worker")
            if answer["missing"]:
                raise BatchError(f"worker {worker} cannot see {answer['missing'][0]}; the inputs and "
                                 "the output folder must be on a filesystem shared by every worker, "
                                 "at the same path")
        return len(info)

    def close(self) -> None:
        self._stack.close()


def run_batch(manifest_path: str | os.PathLike, output_dir: str | os.PathLike | None = None,
              workers: int | None = None, scheduler: str | None = None, retry_failed: bool = False,
              force: bool = False,
              progress: Callable[[BatchProgress], None] | None = None) -> BatchResult:
    """``stylegraft batch``: plan the manifest's jobs, run those not up to date on Dask, report.

    ``workers``: size of the local cluster (default: one per CPU); ``scheduler``: the address of an
    existing cluster instead. ``retry_failed`` runs again jobs that failed before on the same
    inputs; ``force`` runs every job.
    """
    t_start = time.perf_counter()
    if workers is not None and scheduler is not None:
        raise BatchError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    if workers is not None and workers < 1:
        raise BatchError(f"--workers must be at least 1, got {workers}")
    plan = plan_batch(load_manifest(manifest_path), output_dir, str(manifest_path))
    state_path = plan.state_dir / STATE_FILE
    state = _load_state(state_path)
    rel = {id(j): os.path.relpath(j.output, plan.output_dir) for j in plan.jobs}
    outcomes: dict[int, JobOutcome] = {}
    to_run: list[Job] = []
    for job in plan.jobs:
        out = JobOutcome(job.style, job.character, str(job.target), str(job.output), "skipped", False,
                         command=plan.command(job))
        outcomes[id(job)] = out
        entry = state["jobs"].get(rel[id(job)])
        if not force and entry and entry.get("key") == job.key:
            if entry.get("status") == "done" and _outputs_intact(
                    {os.path.join(plan.output_dir, p): s for p, s in entry.get("outputs", {}).items()}):
                out.quality, out.seconds, out.report = entry.get("quality"), entry.get("seconds"), str(job.report)
                continue
            if entry.get("status") == "failed" and not entry.get("retry") and not retry_failed:
                out.status, out.error = "failed", entry.get("error")
                continue
        to_run.append(job)

    status = BatchProgress(total=len(plan.jobs), to_run=len(to_run), skipped=len(plan.jobs) - len(to_run))

    def tell(**kw: Any) -> None:
        for k, v in kw.items():
            setattr(status, k, v)
        status.elapsed_s = time.perf_counter() - t_start
        if progress is not None:
            progress(status)

    tell()
    plan.state_dir.mkdir(parents=True, exist_ok=True)
    # temporary files a killed run may have left (atomic writes that never got renamed)
    _remove_stale_parts([state_path, *map(plan.character_yaml, plan.projects),
                         *(st.path for st in plan.styles.values() if st.extract is not None),
                         *(p for j in plan.jobs for p in (j.output, j.report))])
    for cname, project in plan.projects.items():  # the mapping of each character, for the commands
        _write_if_changed(plan.character_yaml(cname), project)
    n_workers = 0
    address = None
    extracted: list[str] = []
    if to_run:
        tell(phase="starting")
        cluster = _Cluster(scheduler, min(workers or default_workers(), len(to_run)))
        try:
            address = cluster.address
            n_workers = cluster.check_workers(plan.folders())
            extracted = _execute(plan, to_run, outcomes, rel, state, state_path, cluster.client, tell,
                                 status, force)
        finally:
            _save_state(state_path, state)
            cluster.close()
    tell(phase="finished", eta_s=0.0)
    result = BatchResult(str(manifest_path), plan.output_dir, [outcomes[id(j)] for j in plan.jobs],
                         time.perf_counter() - t_start, n_workers, address,
                         plan.output_dir / REPORT_FILE, state_path, extracted)
    _remove_stale_parts([result.report_path])
    with atomic_write(result.report_path, "w", encoding="utf-8") as fh:
        json.dump(result.to_dict(), fh, indent=2, default=float)
    return result


def _write_if_changed(path: Path, project: Project) -> None:
    """Save the project YAML unless the file already says exactly that (paths as seen from it)."""
    tmp = path.with_name(f".{path.name}.new.part")  # cleaned up like atomic_write's leftovers
    save_project(project, tmp)
    if path.is_file() and path.read_bytes() == tmp.read_bytes():
        tmp.unlink()
    else:
        os.replace(tmp, path)


def _execute(plan: Plan, to_run: list[Job], outcomes: dict[int, JobOutcome], rel: dict[int, str],
             state: dict[str, Any], state_path: Path, client: Any, tell: Callable[..., None],
             status: BatchProgress, force: bool = False) -> list[str]:
    """Run ``to_run`` on the cluster, recording each finished job in ``state``; the styles it
    extracted."""
    from distributed import as_completed

    # Each style once: a saved file is used as is; an extracted one is reused while its inputs are
    # unchanged, otherwise extracted by one task that every job of the style waits for.
    style_args: dict[str, Any] = {}
    pending: dict[Any, str] = {}
    for name in sorted({j.style for j in to_run}):
        st = plan.styles[name]
        cached = state["styles"].get(name)
        if st.extract is None or (not force and cached and cached.get("key") == st.key and st.path.is_file()
                                  and file_sha256(st.path) == cached.get("sha256")):
            style_args[name] = {"status": "done", "path": str(st.path)}
            continue
        fut = client.submit(extract_task, st.extract, str(st.path), pure=False, key=f"extract-{name}-{_uid()}")
        style_args[name] = fut
        pending[fut] = name
    if pending:
        tell(phase="extracting")
    futures: dict[Any, Job] = {}
    # Dask starts ready tasks in the order they were submitted: largest clips first, so that the
    # last jobs are short ones and the workers finish together rather than one waiting on a long job.
    sizes = {job.target: job.target.stat().st_size for job in to_run}
    for job in sorted(to_run, key=lambda j: sizes[j.target], reverse=True):
        fut = client.submit(job_task, style_args[job.style], str(job.target), plan.projects[job.character],
                            str(job.output), job.animation, job.style, pure=False,
                            key=f"job-{job.style}-{job.character}-{job.target.stem}-{_uid()}")
        futures[fut] = job
    tell(phase="running")
    t_run = time.perf_counter()
    last_save = 0.0
    for fut in as_completed(list(pending) + list(futures)):
        try:
            answer = fut.result()
        except Exception as exc:  # noqa: BLE001 - a worker died or the task was lost: retry later
            answer = {"status": "failed", "retry": True,
                      "error": f"the Dask task failed ({type(exc).__name__}: {exc})"}
        if fut in pending:
            name = pending[fut]
            if answer["status"] == "done":
                state["styles"][name] = {"key": plan.styles[name].key, "sha256": answer["sha256"]}
            continue
        job = futures[fut]
        out = outcomes[id(job)]
        out.ran, out.status, out.error = True, answer["status"], answer.get("error")
        entry: dict[str, Any] = {"key": job.key, "status": answer["status"]}
        if answer["status"] == "done":
            out.quality, out.seconds, out.report = answer["quality"], answer["seconds"], str(job.report)
            out.worker, out.cpu_s = answer.get("worker"), answer.get("cpu_s")
            entry.update(quality=answer["quality"], seconds=answer["seconds"],
                         outputs={os.path.relpath(p, plan.output_dir): s for p, s in answer["outputs"].items()})
            status.done += 1
        else:
            entry.update(error=answer["error"], retry=answer.get("retry", False))
            status.failed += 1
        state["jobs"][rel[id(job)]] = entry
        now = time.perf_counter()
        if now - last_save > _SAVE_EVERY_S:
            _save_state(state_path, state)
            last_save = now
        finished = status.done + status.failed
        tell(last=f"{job.style} → {job.character}/{job.target.name}: {answer['status']}",
             eta_s=(now - t_run) / finished * status.remaining)
    return sorted(pending.values())


def _uid() -> str:
    return os.urandom(4).hex()
