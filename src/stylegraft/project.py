"""The project file: one YAML that holds the whole style-transfer setup.

A project names the source clips (a neutral and a stylized take of the same motion) or a saved
style file, the target motion, the groups of body parts (GBPs) on both characters, how source
groups map onto target groups, how the clips are aligned in time, the solver settings and the
output file. See ``docs/project-file.md`` for every key.

The models are pydantic v2, frozen and ``extra="forbid"`` so typos are caught.
:func:`load_project` turns every validation problem into one :class:`~stylegraft.errors.ProjectError`
whose lines read ``key.path[index].field: what is wrong; what to do``. Paths are kept as written
and resolved against the folder of the YAML file (:meth:`Project.resolve`); nothing here checks
that files or joints exist (the pipeline does that when it loads motions), but
:meth:`Project.missing_files` lists input files that are not there.
"""

from __future__ import annotations

import difflib
import math
import os
import types
import typing
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic.json_schema import SkipJsonSchema
from pydantic_core import PydanticCustomError

from .errors import ProjectError, unknown_name

__all__ = [
    "GroupSpec",
    "MappingSpec",
    "Project",
    "SolveSpec",
    "SourceSpec",
    "TargetSpec",
    "TimingSpec",
    "load_project",
    "load_yaml_file",
    "project_from_dict",
    "project_json_schema",
    "save_project",
    "validation_problems",
]

MOTION_SUFFIXES = (".bvh", ".gltf", ".glb")
GLTF_SUFFIXES = (".gltf", ".glb")
Feature = Literal["position", "amplitude"]
TimingMode = Literal["dtw", "cycle", "scale"]

_ERR = "stylegraft"  # pydantic error type of every problem raised by this module's validators
Loc = tuple[str | int, ...]


# ---------------------------------------------------------------------------------------------
# helpers for validators
# ---------------------------------------------------------------------------------------------


def _problems(problems: Sequence[tuple[Loc, str]]) -> PydanticCustomError:
    """One pydantic error carrying problems at sub-locations (expanded by :func:`validation_problems`)."""
    detail = "; ".join(f"{_fmt_loc(loc)}: {msg}" if loc else msg for loc, msg in problems)
    return PydanticCustomError(_ERR, "{detail}", {"detail": detail, "problems": list(problems)})


def _fail(msg: str, *at: str | int) -> PydanticCustomError:
    return _problems([(tuple(at), msg)])


def _show(value: Any) -> str:
    """A short YAML-ish rendering of a user value for messages."""
    if value is None:
        return "null (nothing)"
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _duplicates(items: Iterable[Any]) -> list[Any]:
    seen: set[Any] = set()
    dup: list[Any] = []
    for x in items:
        if x in seen and x not in dup:
            dup.append(x)
        seen.add(x)
    return dup


def _check_path(v: Any) -> Any:
    if isinstance(v, str) and not v.strip():
        raise _fail("the path is empty; give a file name")
    return v


def _check_motion_suffix(p: Path, what: str) -> Path:
    if p.suffix.lower() not in MOTION_SUFFIXES:
        raise _fail(f"{str(p)!r} is not a motion file; {what} must be a .bvh, .gltf or .glb file")
    return p


def _animation_in(v: Any) -> Any:
    """glTF animations may be named by index: accept YAML integers as their text."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return v


_ANIMATION_SCHEMA = {
    "anyOf": [{"type": "string"}, {"type": "integer", "minimum": 0}, {"type": "null"}]
}
_REL = "relative to the project file's folder"


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


# ---------------------------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------------------------


class GroupSpec(_Spec):
    """A group of body parts (GBP): joints that move together and carry one stylistic feature."""

    joints: list[str] = Field(
        min_length=1, description="the joints of the group, by name (at least one, no repeats)"
    )
    features: list[Feature] = Field(
        default_factory=lambda: ["position"],
        min_length=1,
        description="what the group carries: position (RV rotation) and/or amplitude (angle range)",
    )
    base: str | None = Field(
        default=None, description="base joint of the representative vector (default: automatic)"
    )
    lead: str | None = Field(
        default=None, description="leading joint of the representative vector (default: automatic)"
    )
    window: tuple[Annotated[float, Field(ge=0)], float] | None = Field(
        default=None, description="[start, end] in seconds: extract features from this span only"
    )
    stiffness: Annotated[float, Field(gt=0)] | dict[str, Annotated[float, Field(gt=0)]] = Field(
        default=1.0,
        description="solver stiffness of the group's joints: one number, or joint: number (others 1.0)",
    )
    keep: bool = Field(
        default=False,
        description="target only: hold this group to its original motion (it carries no features)",
    )

    @field_validator("joints")
    @classmethod
    def _unique_joints(cls, v: list[str]) -> list[str]:
        if any(not j.strip() for j in v):
            raise _fail("a joint name is empty; remove it or write the joint's name")
        dup = _duplicates(v)
        if dup:
            raise _fail(f"joint {dup[0]!r} is listed twice; list each joint once")
        return v

    @field_validator("features")
    @classmethod
    def _unique_features(cls, v: list[str]) -> list[str]:
        dup = _duplicates(v)
        if dup:
            raise _fail(f"feature {dup[0]!r} is listed twice; list each feature once")
        return v

    @field_validator("base", "lead")
    @classmethod
    def _in_joints(cls, v: str | None, info: ValidationInfo) -> str | None:
        joints = info.data.get("joints")
        if v is not None and joints is not None and v not in joints:
            raise _fail(
                unknown_name(f"{info.field_name} joint", v, joints, "this group's joints")
                + "; add it to joints or pick one of them"
            )
        return v

    @field_validator("window", mode="before")
    @classmethod
    def _window_shape(cls, v: Any) -> Any:
        if v is None:
            return v
        if not isinstance(v, list | tuple) or len(v) != 2 or not all(_is_number(x) for x in v):
            raise _fail(f"expected [start, end] in seconds, got {_show(v)}")
        start, end = v
        if start < 0:
            raise _fail(f"the window starts at {start} s; start at 0 or later")
        if not start < end:
            raise _fail(f"the window [{start}, {end}] is empty; the end must come after the start")
        return v

    @field_validator("stiffness", mode="before")
    @classmethod
    def _stiffness(cls, v: Any, info: ValidationInfo) -> Any:
        fix = "use a positive number (1 = normal, larger = stiffer)"
        if _is_number(v):
            if v <= 0:
                raise _fail(f"stiffness must be > 0, got {_show(v)}; {fix}")
            return v
        if isinstance(v, dict):
            joints = info.data.get("joints")
            for name, value in v.items():
                if not isinstance(name, str):
                    raise _fail(f"joint name {_show(name)} is not text; quote it")
                if joints is not None and name not in joints:
                    raise _fail(
                        unknown_name("joint", name, joints, "this group's joints")
                        + "; a stiffness mapping may only name the group's own joints"
                    )
                if not _is_number(value) or value <= 0:
                    raise _fail(
                        f"stiffness of {name!r} must be a number > 0, got {_show(value)}; {fix}"
                    )
            return v
        raise _fail(f"expected a number or a mapping joint: number, got {_show(v)}; {fix}")

    def stiffness_of(self, joint: str) -> float:
        """Stiffness of one of the group's joints (1.0 for joints a stiffness mapping leaves out)."""
        if joint not in self.joints:
            raise KeyError(f"joint {joint!r} is not in this group ({', '.join(self.joints)})")
        if isinstance(self.stiffness, dict):
            return float(self.stiffness.get(joint, 1.0))
        return float(self.stiffness)


class SourceSpec(_Spec):
    """The source character: a neutral and a stylized clip of the same motion, and its groups."""

    neutral: Path = Field(description="the neutral source clip, a .bvh, .gltf or .glb file " + _REL)
    styled: Path = Field(description="the stylized source clip, a .bvh, .gltf or .glb file " + _REL)
    neutral_animation: Annotated[str | None, WithJsonSchema(_ANIMATION_SCHEMA)] = Field(
        default=None, description="glTF only: the animation (name or index) of the neutral clip"
    )
    styled_animation: Annotated[str | None, WithJsonSchema(_ANIMATION_SCHEMA)] = Field(
        default=None, description="glTF only: the animation (name or index) of the stylized clip"
    )
    groups: dict[str, GroupSpec] = Field(
        min_length=1, description="the source groups of body parts, by name"
    )

    @field_validator("neutral", "styled", mode="before")
    @classmethod
    def _path_not_empty(cls, v: Any) -> Any:
        return _check_path(v)

    @field_validator("neutral_animation", "styled_animation", mode="before")
    @classmethod
    def _animation_index(cls, v: Any) -> Any:
        return _animation_in(v)

    @field_validator("neutral", "styled")
    @classmethod
    def _motion_suffix(cls, v: Path, info: ValidationInfo) -> Path:
        return _check_motion_suffix(v, f"source.{info.field_name}")

    @field_validator("groups")
    @classmethod
    def _no_keep(cls, v: dict[str, GroupSpec]) -> dict[str, GroupSpec]:
        bad = [(name,) for name, g in v.items() if g.keep]
        if bad:
            raise _problems(
                [((*loc, "keep"), "keep only applies to target groups; remove it") for loc in bad]
            )
        return v

    @model_validator(mode="after")
    def _animations_need_gltf(self) -> SourceSpec:
        problems = []
        for clip in ("neutral", "styled"):
            path: Path = getattr(self, clip)
            if (
                getattr(self, f"{clip}_animation") is not None
                and path.suffix.lower() not in GLTF_SUFFIXES
            ):
                problems.append(
                    (
                        (f"{clip}_animation",),
                        f"an animation name only applies to glTF; {str(path)!r} is not glTF, remove it",
                    )
                )
        if problems:
            raise _problems(problems)
        return self


FeetValue = Annotated[
    Literal["auto", "none"] | list[str],
    WithJsonSchema(
        {
            "anyOf": [
                {"enum": ["auto", "none"]},
                {"type": "array", "items": {"type": "string"}, "minItems": 1},
                {"type": "null"},
                {"const": False},
            ]
        }
    ),
]


class TargetSpec(_Spec):
    """The target character: its motion, its groups of body parts and its feet."""

    motion: Path = Field(description="the target motion, a .bvh, .gltf or .glb file " + _REL)
    animation: Annotated[str | None, WithJsonSchema(_ANIMATION_SCHEMA)] = Field(
        default=None, description="glTF only: the animation (name or index) to restyle"
    )
    groups: dict[str, GroupSpec] = Field(description="the target groups of body parts, by name")
    feet: FeetValue = Field(
        default="auto",
        description="foot-contact joints kept planted: auto (detected), none, or a list of joints",
    )

    @field_validator("motion", mode="before")
    @classmethod
    def _path_not_empty(cls, v: Any) -> Any:
        return _check_path(v)

    @field_validator("animation", mode="before")
    @classmethod
    def _animation_index(cls, v: Any) -> Any:
        return _animation_in(v)

    @field_validator("motion")
    @classmethod
    def _motion_suffix(cls, v: Path) -> Path:
        return _check_motion_suffix(v, "target.motion")

    @field_validator("groups")
    @classmethod
    def _keep_has_no_features(cls, v: dict[str, GroupSpec]) -> dict[str, GroupSpec]:
        bad = [name for name, g in v.items() if g.keep and "features" in g.model_fields_set]
        if bad:
            raise _problems(
                [
                    (
                        (name, "features"),
                        (
                            "a group with keep: true is held to its original motion and carries "
                            "no features; remove `features` or `keep`"
                        ),
                    )
                    for name in bad
                ]
            )
        return v

    @field_validator("feet", mode="before")
    @classmethod
    def _feet(cls, v: Any) -> Any:
        if (
            v is None
            or v is False
            or (isinstance(v, str) and v.strip().lower() in ("none", "null", "no", "off"))
        ):
            return "none"
        if isinstance(v, str) and v.strip().lower() == "auto":
            return "auto"
        fix = "use auto, none, or a list of foot joints like [Foot_L, Foot_R]"
        if isinstance(v, str):
            raise _fail(f"{v!r} is not auto or none; {fix} (write [{v}] for a single joint)")
        if isinstance(v, list | tuple):
            if not v:
                raise _fail(f"the list of feet is empty; {fix}")
            for x in v:
                if not isinstance(x, str) or not x.strip():
                    raise _fail(f"{_show(x)} is not a joint name; {fix}")
            dup = _duplicates(v)
            if dup:
                raise _fail(f"joint {dup[0]!r} is listed twice; list each foot once")
            return list(v)
        raise _fail(f"expected auto, none or a list of joints, got {_show(v)}; {fix}")

    @model_validator(mode="after")
    def _animation_needs_gltf(self) -> TargetSpec:
        if self.animation is not None and self.motion.suffix.lower() not in GLTF_SUFFIXES:
            raise _fail(
                f"an animation name only applies to glTF; {str(self.motion)!r} is not glTF, remove it",
                "animation",
            )
        return self


class MappingSpec(_Spec):
    """One source group driving one or more target groups."""

    source: str = Field(description="name of a source group")
    target: Annotated[
        list[str],
        WithJsonSchema(
            {
                "anyOf": [
                    {"type": "string"},
                    {"type": "array", "items": {"type": "string"}, "minItems": 1},
                ]
            }
        ),
    ] = Field(min_length=1, description="name of a target group, or a list of them")
    rotate: tuple[float, float, float] = Field(
        default=(0.0, 0.0, 0.0),
        description="extra rotation [x, y, z] in degrees applied after the automatic alignment",
    )
    mirror: bool = Field(default=False, description="mirror the source motion left/right")
    phase: float | list[float] = Field(
        default=0.0, description="time shift in seconds: one number, or one per target group"
    )
    mode: Literal["replace", "delta"] = Field(
        default="replace",
        description="replace: the source motion replaces the target group's; "
        "delta: the stylized-minus-neutral difference is added to it",
    )
    align: Literal["neutral", "rest"] = Field(
        default="neutral",
        description="how the source and target groups are aligned: neutral (mean pose of the "
        "neutral clip) or rest (rest pose, as in the paper)",
    )
    posture: Literal["clip", "sampled"] = Field(
        default="clip",
        description="the held posture the target takes: clip (the whole stylized clip's mean RV "
        "direction, also when the target sees only part of it) or sampled (the mean of the "
        "source frames the time map reaches, as in the paper)",
    )
    weight: float = Field(default=1.0, gt=0, description="weight of this mapping's constraints")

    @field_validator("source")
    @classmethod
    def _source_name(cls, v: str) -> str:
        if not v.strip():
            raise _fail("the group name is empty; name a source group")
        return v

    @field_validator("target", mode="before")
    @classmethod
    def _target_shorthand(cls, v: Any) -> Any:
        return [v] if isinstance(v, str) else v

    @field_validator("target")
    @classmethod
    def _unique_targets(cls, v: list[str]) -> list[str]:
        dup = _duplicates(v)
        if dup:
            raise _fail(f"target group {dup[0]!r} is listed twice; list each group once")
        return v

    @field_validator("rotate", mode="before")
    @classmethod
    def _rotate_shape(cls, v: Any) -> Any:
        if not isinstance(v, list | tuple) or len(v) != 3 or not all(_is_number(x) for x in v):
            raise _fail(f"expected three angles [x, y, z] in degrees, got {_show(v)}")
        return v

    @field_validator("phase", mode="before")
    @classmethod
    def _phase_shape(cls, v: Any) -> Any:
        if _is_number(v):
            return v
        if isinstance(v, list | tuple) and v and all(_is_number(x) for x in v):
            return list(v)
        raise _fail(
            f"expected a time shift in seconds or a list of them (one per target group), got {_show(v)}"
        )

    @model_validator(mode="after")
    def _phase_per_target(self) -> MappingSpec:
        if isinstance(self.phase, list) and len(self.phase) != len(self.target):
            raise _fail(
                f"{len(self.phase)} phases for {len(self.target)} target group(s); give one phase "
                "per target group, or a single number for all",
                "phase",
            )
        return self

    def phase_of(self, i: int) -> float:
        """The phase (seconds) of the ``i``-th target group of this mapping."""
        if isinstance(self.phase, list):
            return float(self.phase[i])
        if not -len(self.target) <= i < len(self.target):
            raise IndexError(f"mapping has {len(self.target)} target group(s), no index {i}")
        return float(self.phase)


class TimingSpec(_Spec):
    """How the source clips are put on the target's timeline."""

    mode: TimingMode = Field(
        default="dtw",
        description="dtw: dynamic time warping; cycle: match motion cycles; scale: source time = "
        "offset + scale x target time",
    )
    scale: float = Field(default=1.0, gt=0, description="mode scale: playback speed of the source")
    offset: float = Field(default=0.0, description="mode scale: source time (s) at target time 0")
    cyclic: bool | Literal["auto"] = Field(
        default="auto", description="whether the clips loop: true, false or auto (detected)"
    )
    neutral: TimingMode = Field(
        default="dtw",
        description="how the neutral and stylized source clips are aligned to each other",
    )

    @field_validator("cyclic", mode="before")
    @classmethod
    def _cyclic(cls, v: Any) -> Any:
        if isinstance(v, bool) or v == "auto":
            return v
        raise _fail(f"expected true, false or auto, got {_show(v)}")


class SolveSpec(_Spec):
    """Settings of the space-time solver (Lee and Shin's hierarchical IK)."""

    levels: int = Field(
        default=6, ge=1, le=10, description="coarse-to-fine refinement levels (1-10)"
    )
    tolerance: float = Field(
        default=0.01, gt=0, description="target constraint error, relative to the target RV length"
    )
    max_tolerance: float = Field(
        default=0.03,
        gt=0,
        description="largest acceptable constraint error (relative); worse frames are flagged",
    )
    root: Literal["locked", "rotate"] = Field(
        default="locked",
        description="locked: the root keeps its motion; rotate: the solver may rotate the root",
    )
    root_stiffness: float = Field(default=10.0, gt=0, description="stiffness of the root when free")
    priority: bool = Field(
        default=False,
        description="true: amplitude (joint-angle) constraints are met only in the null space of "
        "the positional ones, so where the two conflict the positions win; false: one system",
    )
    scope: Literal["group", "body"] = Field(
        default="group",
        description="group: a positional constraint bends only its RV's own joints (base to lead); "
        "body: every ancestor of the lead may move, weighted by stiffness (the paper's full body)",
    )
    stiffness_outside: float = Field(
        default=10.0, gt=0, description="stiffness of joints that are in no target group"
    )
    iterations: int = Field(default=4, ge=1, description="Gauss-Newton steps per level")
    subsample: Annotated[int, Field(ge=1)] | Literal["auto"] = Field(
        default="auto", description="solve every n-th frame and interpolate, or auto"
    )
    feature_smoothing_s: float = Field(
        default=0.05, ge=0, description="smoothing width (s) of the extracted features; 0 = none"
    )

    @field_validator("subsample", mode="before")
    @classmethod
    def _subsample(cls, v: Any) -> Any:
        if v == "auto" and isinstance(v, str):
            return v
        if isinstance(v, int) and not isinstance(v, bool):
            if v < 1:
                raise _fail(
                    f"subsample must be at least 1, got {v}; use 1 for every frame, or auto"
                )
            return v
        raise _fail(f"expected a whole number of frames or auto, got {_show(v)}")

    @model_validator(mode="after")
    def _tolerances(self) -> SolveSpec:
        if self.max_tolerance < self.tolerance:
            raise _fail(
                f"max_tolerance {self.max_tolerance} is below tolerance {self.tolerance}; "
                "make it at least as large",
                "max_tolerance",
            )
        return self


class Project(_Spec):
    """The whole setup of one style transfer, as read from a project file."""

    source: SourceSpec | None = Field(
        default=None, description="the source clips and groups (or give `style` instead)"
    )
    style: Path | None = Field(
        default=None, description="a saved style file to use instead of `source`, " + _REL
    )
    target: TargetSpec = Field(description="the target character")
    mapping: list[MappingSpec] = Field(
        min_length=1, description="which source group drives which target groups"
    )
    timing: TimingSpec = Field(default_factory=TimingSpec, description="temporal alignment")
    solve: SolveSpec = Field(default_factory=SolveSpec, description="solver settings")
    output: Path = Field(
        description="the restyled motion to write, a .bvh, .gltf or .glb file " + _REL
    )
    report: Path | None = Field(
        default=None,
        description="quality report (JSON); default: <output>.report.json beside output",
    )
    base_dir: SkipJsonSchema[Path] = Field(default_factory=Path.cwd, exclude=True)

    @field_validator("style", "output", "report", mode="before")
    @classmethod
    def _path_not_empty(cls, v: Any) -> Any:
        return _check_path(v)

    @field_validator("base_dir")
    @classmethod
    def _absolute(cls, v: Path) -> Path:
        return Path(os.path.abspath(v.expanduser()))

    @field_validator("output")
    @classmethod
    def _output_suffix(cls, v: Path) -> Path:
        return _check_motion_suffix(v, "output")

    @model_validator(mode="after")
    def _cross_check(self) -> Project:
        problems = _cross_problems(
            has_source=self.source is not None,
            has_style=self.style is not None,
            source_groups=(
                {n: g.keep for n, g in self.source.groups.items()}
                if self.source is not None
                else None
            ),
            target_groups={n: g.keep for n, g in self.target.groups.items()},
            mappings=[(m.source, m.target) for m in self.mapping],
        )
        if problems:
            raise _problems(problems)
        return self

    # -- paths ---------------------------------------------------------------------------------

    def resolve(self, path: str | os.PathLike) -> Path:
        """``path`` joined to the folder of the project file (absolute paths are kept)."""
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.base_dir / p

    def inputs(self) -> dict[str, Path]:
        """Every input file the project references, by key path, resolved."""
        out: dict[str, Path] = {}
        if self.source is not None:
            out["source.neutral"] = self.resolve(self.source.neutral)
            out["source.styled"] = self.resolve(self.source.styled)
        if self.style is not None:
            out["style"] = self.resolve(self.style)
        out["target.motion"] = self.resolve(self.target.motion)
        return out

    def missing_files(self) -> list[str]:
        """``"key.path: /resolved/path"`` for every referenced input file that does not exist."""
        return [f"{key}: {path}" for key, path in self.inputs().items() if not path.is_file()]

    def output_path(self) -> Path:
        """The resolved output file."""
        return self.resolve(self.output)

    def report_path(self) -> Path:
        """The resolved quality-report file (default: ``<output stem>.report.json`` beside output)."""
        if self.report is not None:
            return self.resolve(self.report)
        return self.output_path().with_suffix(".report.json")

    def relocated(self, base_dir: str | os.PathLike) -> Project:
        """The same project with every path rewritten relative to ``base_dir``."""
        new = Path(os.path.abspath(Path(base_dir).expanduser()))

        def rel(p: Path) -> Path:
            absolute = os.path.normpath(self.resolve(p))
            try:
                return Path(os.path.relpath(absolute, new))
            except ValueError:  # another drive (Windows): keep it absolute
                return Path(absolute)

        return self._map_paths(rel).model_copy(update={"base_dir": new})

    def _map_paths(self, fn: Callable[[Path], Path]) -> Project:
        update: dict[str, Any] = {
            "target": self.target.model_copy(update={"motion": fn(self.target.motion)}),
            "output": fn(self.output),
        }
        if self.source is not None:
            update["source"] = self.source.model_copy(
                update={"neutral": fn(self.source.neutral), "styled": fn(self.source.styled)}
            )
        if self.style is not None:
            update["style"] = fn(self.style)
        if self.report is not None:
            update["report"] = fn(self.report)
        return self.model_copy(update=update)

    # -- equality: what the project means, not where it was read from ---------------------------

    def _canonical(self) -> dict[str, Any]:
        resolved = self._map_paths(lambda p: Path(os.path.normpath(self.resolve(p))))
        return resolved.model_dump(mode="json", exclude={"base_dir"})

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Project):
            return NotImplemented
        return self._canonical() == other._canonical()

    def __hash__(self) -> int:
        return hash(repr(self._canonical()))


def _cross_problems(
    *,
    has_source: bool,
    has_style: bool,
    source_groups: dict[str, bool] | None,
    target_groups: dict[str, bool] | None,
    mappings: list[tuple[Any, Any]] | None,
) -> list[tuple[Loc, str]]:
    """Checks across sections: source xor style; mappings name defined, mappable groups."""
    problems: list[tuple[Loc, str]] = []
    if has_source and has_style:
        problems.append(
            (
                ("style",),
                "both source and style are given; keep only one (a style file replaces source)",
            )
        )
    elif not has_source and not has_style:
        problems.append(
            (
                ("source",),
                (
                    "neither source nor style is given; add `source:` (neutral, styled, groups) "
                    "or `style: <style file>`"
                ),
            )
        )
    for i, (src, targets) in enumerate(mappings or []):
        if (
            isinstance(src, str)
            and source_groups is not None
            and not has_style
            and src not in source_groups
        ):
            problems.append(
                (
                    ("mapping", i, "source"),
                    unknown_name("group", src, source_groups, "source.groups")
                    + "; name a source group or define it",
                )
            )
        if isinstance(targets, str):
            targets = [targets]
        if not isinstance(targets, list) or target_groups is None:
            continue
        for t in targets:
            if not isinstance(t, str):
                continue
            if t not in target_groups:
                problems.append(
                    (
                        ("mapping", i, "target"),
                        unknown_name("group", t, target_groups, "target.groups")
                        + "; name a target group or define it",
                    )
                )
            elif target_groups[t]:
                problems.append(
                    (
                        ("mapping", i, "target"),
                        (
                            f"target group {t!r} has keep: true (held to its original motion); "
                            "remove it from this mapping or set keep: false"
                        ),
                    )
                )
    return problems


def _raw_cross_problems(data: dict[str, Any]) -> list[tuple[Loc, str]]:
    """The cross-section checks, best effort, on raw YAML data that failed field validation."""

    def groups_of(section: Any) -> dict[str, bool] | None:
        if not isinstance(section, dict) or not isinstance(section.get("groups"), dict):
            return None
        return {
            str(n): isinstance(g, dict) and g.get("keep") is True
            for n, g in section["groups"].items()
        }

    raw_maps = data.get("mapping")
    mappings = None
    if isinstance(raw_maps, list):
        mappings = [
            (m.get("source"), m.get("target")) if isinstance(m, dict) else (None, None)
            for m in raw_maps
        ]
    return _cross_problems(
        has_source=data.get("source") is not None,
        has_style=data.get("style") is not None,
        source_groups=groups_of(data.get("source")),
        target_groups=groups_of(data.get("target")),
        mappings=mappings,
    )


# ---------------------------------------------------------------------------------------------
# turning pydantic errors into key-path messages
# ---------------------------------------------------------------------------------------------


def _fmt_loc(loc: Iterable[str | int]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _unwrap(tp: Any) -> Any:
    """Strip Annotated and Optional from a type."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
        return tp


def _type_at(root: type[BaseModel], loc: Sequence[str | int]) -> Any:
    """The annotation at ``loc`` below ``root`` (None when the path cannot be followed)."""
    tp: Any = root
    for key in loc:
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            field = tp.model_fields.get(key) if isinstance(key, str) else None
            if field is None:
                return None
            tp = field.annotation
        elif origin is list and isinstance(key, int):
            tp = typing.get_args(tp)[0]
        elif origin is tuple and isinstance(key, int):
            args = typing.get_args(tp)
            tp = (
                args[0]
                if len(args) == 2 and args[1] is Ellipsis
                else (args[key] if key < len(args) else None)
            )
        elif origin is dict:
            tp = typing.get_args(tp)[0 if key == "[key]" else 1]
        else:
            return None
    return _unwrap(tp)


def _model_keys(model: type[BaseModel]) -> list[str]:
    return [n for n in model.model_fields if n != "base_dir"]


_TOO_SHORT = {
    "joints": "a group needs at least one joint; list its joint names",
    "features": "a group needs at least one feature; use position and/or amplitude",
    "groups": "at least one group is needed; define one like `head: {joints: [Neck, Head]}`",
    "mapping": "at least one mapping is needed; add `- {source: <source group>, target: <target group>}`",
    "target": "a mapping needs at least one target group; name one",
}


def _describe(err: dict[str, Any], root: type[BaseModel]) -> str:
    """``what is wrong; what to do`` for one pydantic error."""
    kind, loc, value, ctx = err["type"], err["loc"], err.get("input"), err.get("ctx") or {}
    last = loc[-1] if loc else None
    if kind == "missing":
        parent = _type_at(root, loc[:-1])
        desc = ""
        if isinstance(parent, type) and issubclass(parent, BaseModel) and isinstance(last, str):
            field = parent.model_fields.get(last)
            desc = f": {field.description}" if field is not None and field.description else ""
        return f"this key is required but missing; add it{desc}"
    if kind == "extra_forbidden":
        parent = _type_at(root, loc[:-1])
        known = (
            _model_keys(parent)
            if isinstance(parent, type) and issubclass(parent, BaseModel)
            else []
        )
        where = _fmt_loc(loc[:-1]) or "the top level"
        return unknown_name("key", str(last), known, where) + "; fix the spelling or remove it"
    if kind == "literal_error":
        tp = _type_at(root, loc)
        options = [str(a) for a in typing.get_args(tp)] if typing.get_origin(tp) is Literal else []
        if not options:
            return f"{_show(value)} is not allowed; use {ctx.get('expected', 'one of the listed values')}"
        close = difflib.get_close_matches(str(value), options, n=1, cutoff=0.5)
        hint = f"did you mean {close[0]!r}?" if close else "use one of them"
        return f"{_show(value)} is not one of {', '.join(repr(o) for o in options)}; {hint}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        tp = _type_at(root, loc)
        keys = ""
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            keys = f" (keys: {', '.join(_model_keys(tp))})"
        return f"expected a mapping of `key: value` entries{keys}, got {_show(value)}"
    if kind == "too_short":
        if isinstance(last, str) and last in _TOO_SHORT:
            return _TOO_SHORT[last]
        return f"must have at least {ctx.get('min_length', 1)} item(s); add one"
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} item(s); remove some"
    bounds = {
        "greater_than": (">", "gt"),
        "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"),
        "less_than_equal": ("<=", "le"),
    }
    if kind in bounds:
        op, key = bounds[kind]
        limit = ctx.get(key)
        return f"must be {op} {limit}, got {_show(value)}; use a value {op} {limit}"
    if kind in ("float_parsing", "float_type", "finite_number"):
        return f"expected a number, got {_show(value)}"
    if kind in ("int_parsing", "int_type", "int_from_float"):
        return f"expected a whole number, got {_show(value)}"
    if kind in ("bool_parsing", "bool_type"):
        return f"expected true or false, got {_show(value)}"
    if kind == "string_type":
        quote = "; quote it if it is a name" if isinstance(value, bool | int | float) else ""
        return f"expected text, got {_show(value)}{quote}"
    if kind in ("list_type", "tuple_type"):
        return f"expected a list like [a, b], got {_show(value)}"
    if kind in ("path_type",):
        return f"expected a file path (text), got {_show(value)}"
    msg = str(err.get("msg", kind))
    return msg.removeprefix("Value error, ").removeprefix("Assertion failed, ")


def validation_problems(
    err: ValidationError, model: type[BaseModel] = Project, prefix: Loc = ()
) -> list[str]:
    """Each error of ``err`` (raised validating ``model``) as ``key.path: what is wrong; what to do``."""
    out: list[str] = []
    errors = err.errors()
    misspelt = _misspelt_required(errors, model)
    for e in errors:
        if e["type"] == "missing" and tuple(e["loc"]) in misspelt:
            continue  # the misspelt key's own line already says "did you mean"
        base = prefix + tuple(e["loc"])
        if e["type"] == _ERR and "problems" in (e.get("ctx") or {}):
            items = [(base + tuple(sub), msg) for sub, msg in e["ctx"]["problems"]]
        else:
            items = [(base, _describe(e, model))]
        for loc, msg in items:
            line = f"{_fmt_loc(loc)}: {msg}" if loc else msg
            if line not in out:
                out.append(line)
    return out


def _misspelt_required(errors: list[dict[str, Any]], model: type[BaseModel]) -> set[Loc]:
    """Locations of missing keys that an unknown sibling key is a misspelling of (``grups`` → ``groups``).

    Reporting both "groups is missing" and "grups is unknown" says one mistake twice.
    """
    missing = {tuple(e["loc"]) for e in errors if e["type"] == "missing"}
    found: set[Loc] = set()
    for e in errors:
        loc = tuple(e["loc"])
        if e["type"] != "extra_forbidden" or not loc:
            continue
        parent = _type_at(model, loc[:-1])
        if not (isinstance(parent, type) and issubclass(parent, BaseModel)):
            continue
        for close in difflib.get_close_matches(str(loc[-1]), _model_keys(parent), n=3, cutoff=0.5):
            if loc[:-1] + (close,) in missing:
                found.add(loc[:-1] + (close,))
    return found


def problems_error(name: str, problems: list[str], what: str = "the project file") -> ProjectError:
    """One ProjectError for a file's validation problems: one line, or a count and a line each."""
    if len(problems) == 1:
        error = ProjectError(f"{name}: {problems[0]}")
    else:
        lines = "\n".join(f"  {p}" for p in problems)
        error = ProjectError(f"{name}: {len(problems)} problems in {what}:\n{lines}")
    error.path = name  # type: ignore[attr-defined]
    error.problems = problems  # type: ignore[attr-defined]
    return error


# ---------------------------------------------------------------------------------------------
# YAML in and out
# ---------------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe YAML that refuses duplicate keys (a silent overwrite hides typos)."""


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:
            continue
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first given on line {first})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line + 1
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _parse_yaml(text: str, name: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or e.context or "invalid YAML"
        hint = "check the indentation, colons, brackets and quotes there"
        if "\\t" in problem or "tab" in problem:
            hint = "indent with spaces, not tabs"
        elif "duplicate key" in problem:
            hint = "remove the repeated key"
        if mark is None:
            raise ProjectError(f"{name}: invalid YAML: {problem}; {hint}") from None
        raise ProjectError(
            f"{name}:{mark.line + 1}: invalid YAML at line {mark.line + 1}, column {mark.column + 1}: "
            f"{problem}; {hint}"
        ) from None
    except yaml.YAMLError as e:
        raise ProjectError(f"{name}: invalid YAML: {e}") from None


def load_yaml_file(path: str | os.PathLike, what: str = "project file") -> Any:
    """Read a YAML file safely; a missing file, bad encoding or bad syntax is a ProjectError."""
    path = Path(path)
    if path.is_dir():
        raise ProjectError(f"{path}: is a folder, not a {what}; give the .yaml file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ProjectError(f"{path}: no such {what}; check the path") from None
    except UnicodeDecodeError as e:
        raise ProjectError(
            f"{path}: is not UTF-8 text (byte {e.start}); save it as UTF-8 YAML"
        ) from None
    except OSError as e:
        raise ProjectError(f"{path}: cannot read the {what} ({e.strerror})") from None
    return _parse_yaml(text, str(path))


def project_from_dict(
    data: Any, base_dir: str | os.PathLike | None = None, name: str = "project"
) -> Project:
    """Validate plain data (as read from YAML) into a Project; problems become one ProjectError."""
    if data is None:
        raise ProjectError(
            f"{name}: the project is empty; it needs source (or style), target, mapping and output"
        )
    if not isinstance(data, dict):
        raise ProjectError(
            f"{name}: the top level must be a mapping of keys (source:, target:, mapping:, output:), "
            f"got {type(data).__name__}"
        )
    data = dict(data)
    problems: list[str] = []
    if "base_dir" in data:
        data.pop("base_dir")
        problems.append(
            "base_dir: this key is not allowed in a project file (paths are relative to the file's "
            "folder); remove it"
        )
    try:
        project = Project.model_validate(
            {**data, "base_dir": Path(base_dir) if base_dir else Path.cwd()}
        )
    except ValidationError as e:
        problems += validation_problems(e)
        if not any(err["loc"] == () for err in e.errors()):  # the cross check did not run
            for loc, msg in _raw_cross_problems(data):
                line = f"{_fmt_loc(loc)}: {msg}"
                if line not in problems:
                    problems.append(line)
        raise problems_error(name, problems) from None
    if problems:
        raise problems_error(name, problems)
    return project


def load_project(path: str | os.PathLike) -> Project:
    """Read and validate a project YAML file; its folder becomes ``base_dir``."""
    path = Path(path)
    data = load_yaml_file(path)
    return project_from_dict(data, base_dir=Path(os.path.abspath(path)).parent, name=str(path))


class _Flow(dict):
    """A mapping written in YAML flow style ``{a: 1, b: 2}``."""


class _FlowList(list):
    """A list written in YAML flow style ``[a, b]``."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    _Flow, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v, flow_style=True)
)
_Dumper.add_representer(
    _FlowList, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)

_FLOW_WIDTH = 88


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, str | int | float | bool)


def _flowify(obj: Any) -> Any:
    """Short mappings and lists of scalars become flow style; everything else stays block style."""
    if isinstance(obj, list):
        items = [_flowify(x) for x in obj]
        return _FlowList(items) if all(_scalar(x) for x in obj) else items
    if isinstance(obj, dict):
        items = {k: _flowify(v) for k, v in obj.items()}
        small = all(
            _scalar(v)
            or (isinstance(v, list) and all(_scalar(x) for x in v))
            or (isinstance(v, dict) and all(_scalar(x) for x in v.values()))
            for v in obj.values()
        )
        if small and obj:
            text = yaml.dump(
                obj, Dumper=_Dumper, default_flow_style=True, width=10**6, allow_unicode=True
            )
            if len(text.strip()) <= _FLOW_WIDTH:
                return _Flow(
                    {k: (_Flow(v) if isinstance(v, dict) else v) for k, v in items.items()}
                )
        return items
    return obj


def _project_data(project: Project) -> dict[str, Any]:
    data = project.model_dump(mode="json", exclude={"base_dir"}, exclude_defaults=True)
    for m in data.get("mapping", []):
        if isinstance(m.get("target"), list) and len(m["target"]) == 1:
            m["target"] = m["target"][0]
    return data


def save_project(project: Project, path: str | os.PathLike) -> Path:
    """Write ``project`` as YAML, paths relative to the new file's folder, atomically; returns the path."""
    from .io import atomic_write

    path = Path(path)
    relocated = project.relocated(Path(os.path.abspath(path)).parent)
    data = _project_data(relocated)
    body = yaml.dump(
        _flowify(data), Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=100, indent=2
    )
    header = "# stylegraft project file: every key is described in docs/project-file.md\n"
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(header + body)
    return path


def project_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a project file."""
    schema = Project.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}
