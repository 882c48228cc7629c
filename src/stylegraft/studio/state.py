"""What the studio edits, as typed data: the draft of one project.

A :class:`Draft` is the project being set up in the page. Unlike a :class:`~stylegraft.project.Project`
it may be incomplete (no clips yet, a group with no joints yet); :meth:`Draft.to_project` turns it
into a validated project — the same schema ``stylegraft run`` reads — and
:meth:`Draft.from_project` goes the other way. Paths are folder-relative POSIX strings, checked
against the studio's :class:`~stylegraft.studio.paths.Folder` at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import ProjectError
from ..project import GroupSpec, MappingSpec, Project, SolveSpec, TimingSpec, project_from_dict
from .paths import Folder

Side = Literal["source", "target"]
SIDES: tuple[Side, ...] = ("source", "target")
Rgb = tuple[int, int, int]

# Group colours in the spirit of the paper's Figure 6: one colour per source group, and a target
# group takes the colour of the source group mapped onto it.
PALETTE: tuple[Rgb, ...] = (
    (230, 57, 70), (29, 120, 230), (46, 170, 90), (245, 150, 20), (150, 70, 200),
    (20, 180, 190), (215, 190, 20), (230, 90, 170), (120, 90, 50), (90, 110, 130),
)
UNGROUPED: Rgb = (175, 175, 180)


@dataclass
class GroupDraft:
    """A group of body parts being edited (may still be empty)."""

    joints: list[str] = field(default_factory=list)
    features: list[str] = field(default_factory=lambda: ["position"])
    base: str | None = None
    lead: str | None = None
    window: tuple[float, float] | None = None
    stiffness: float | dict[str, float] = 1.0
    keep: bool = False

    @classmethod
    def of(cls, spec: GroupSpec) -> GroupDraft:
        stiff = dict(spec.stiffness) if isinstance(spec.stiffness, dict) else float(spec.stiffness)
        return cls(list(spec.joints), list(spec.features), spec.base, spec.lead,
                   tuple(spec.window) if spec.window else None, stiff, spec.keep)

    def toggle(self, joint: str) -> bool:
        """Add ``joint`` or remove it; returns True if it is now in the group."""
        if joint in self.joints:
            self.joints.remove(joint)
            if self.base == joint:
                self.base = None
            if self.lead == joint:
                self.lead = None
            if isinstance(self.stiffness, dict):
                self.stiffness.pop(joint, None)
            return False
        self.joints.append(joint)
        return True

    def stiffness_of(self, joint: str) -> float:
        if isinstance(self.stiffness, dict):
            return float(self.stiffness.get(joint, 1.0))
        return float(self.stiffness)

    def data(self) -> dict[str, Any]:
        """The group as project-file data (defaults left out)."""
        d: dict[str, Any] = {"joints": list(self.joints), "features": list(self.features)}
        if self.base:
            d["base"] = self.base
        if self.lead:
            d["lead"] = self.lead
        if self.window:
            d["window"] = list(self.window)
        if self.stiffness != 1.0:
            d["stiffness"] = dict(self.stiffness) if isinstance(self.stiffness, dict) else self.stiffness
        if self.keep:
            d["keep"] = True
            d.pop("features")
        return d


@dataclass
class Draft:
    """The project being set up in the studio."""

    neutral: str | None = None
    styled: str | None = None
    target: str | None = None
    neutral_animation: str | None = None
    styled_animation: str | None = None
    target_animation: str | None = None
    source_groups: dict[str, GroupDraft] = field(default_factory=dict)
    target_groups: dict[str, GroupDraft] = field(default_factory=dict)
    mapping: list[MappingSpec] = field(default_factory=list)
    timing: TimingSpec = field(default_factory=TimingSpec)
    solve: SolveSpec = field(default_factory=SolveSpec)
    feet: Any = "auto"
    output: str | None = None

    def groups(self, side: Side) -> dict[str, GroupDraft]:
        return self.source_groups if side == "source" else self.target_groups

    def new_group_name(self, side: Side) -> str:
        taken = self.groups(side)
        k = len(taken) + 1
        while f"group{k}" in taken:
            k += 1
        return f"group{k}"

    def remove_group(self, side: Side, name: str) -> None:
        self.groups(side).pop(name, None)
        kept = []
        for m in self.mapping:
            if side == "source" and m.source == name:
                continue
            targets = [t for t in m.target if not (side == "target" and t == name)]
            if targets:
                kept.append(_with_targets(m, targets))
        self.mapping = kept

    def map(self, source: str, target: str) -> int:
        """Map ``source`` onto ``target`` (added to the source group's mapping); returns its index."""
        for i, m in enumerate(self.mapping):
            if m.source == source:
                if target not in m.target:
                    self.mapping[i] = _with_targets(m, [*m.target, target])
                return i
        self.mapping.append(MappingSpec(source=source, target=[target]))
        return len(self.mapping) - 1

    def unmap(self, source: str, target: str) -> None:
        kept = []
        for m in self.mapping:
            if m.source == source:
                targets = [t for t in m.target if t != target]
                if targets:
                    kept.append(_with_targets(m, targets))
            else:
                kept.append(m)
        self.mapping = kept

    def colours(self) -> dict[tuple[Side, str], Rgb]:
        """Each group's colour: source groups in order, target groups by the source mapped on them."""
        out: dict[tuple[Side, str], Rgb] = {}
        for i, name in enumerate(self.source_groups):
            out[("source", name)] = PALETTE[i % len(PALETTE)]
        n = len(self.source_groups)
        for name in self.target_groups:
            src = next((m.source for m in self.mapping if name in m.target), None)
            if src is not None and ("source", src) in out:
                out[("target", name)] = out[("source", src)]
            else:
                out[("target", name)] = PALETTE[n % len(PALETTE)]
                n += 1
        return out

    def default_output(self) -> str:
        if self.output:
            return self.output
        if not self.target:
            return "output.bvh"
        p = Path(self.target)
        suffix = p.suffix.lower() if p.suffix.lower() in (".bvh", ".glb", ".gltf") else ".bvh"
        return (p.parent / f"{p.stem}_styled{suffix}").as_posix()

    # -- to and from the project file -----------------------------------------------------------
    def project_data(self) -> dict[str, Any]:
        missing = [k for k, v in (("neutral source", self.neutral), ("stylized source", self.styled),
                                  ("target", self.target)) if not v]
        if missing:
            raise ProjectError("load the " + ", ".join(missing) + " clip first (Load tab)")
        empty = [f"{side} group {n!r}" for side in SIDES for n, g in self.groups(side).items()
                 if not g.joints]
        if empty:
            raise ProjectError(", ".join(empty) + " has no joints; click joints to add them or delete it")
        if not self.source_groups:
            raise ProjectError("no source groups yet; make one in the Groups tab")
        if not self.mapping:
            raise ProjectError("no mapping yet; map a source group to a target group (Mapping tab)")
        source: dict[str, Any] = {"neutral": self.neutral, "styled": self.styled,
                                  "groups": {n: g.data() for n, g in self.source_groups.items()}}
        if self.neutral_animation:
            source["neutral_animation"] = self.neutral_animation
        if self.styled_animation:
            source["styled_animation"] = self.styled_animation
        target: dict[str, Any] = {"motion": self.target, "feet": self.feet,
                                  "groups": {n: g.data() for n, g in self.target_groups.items()}}
        if self.target_animation:
            target["animation"] = self.target_animation
        return {
            "source": source,
            "target": target,
            "mapping": [m.model_dump(mode="json") for m in self.mapping],
            "timing": self.timing.model_dump(mode="json"),
            "solve": self.solve.model_dump(mode="json"),
            "output": self.default_output(),
        }

    def to_project(self, folder: Folder) -> Project:
        """The draft as a validated project whose paths are relative to ``folder``."""
        data = self.project_data()
        for rel in (self.neutral, self.styled, self.target):
            folder.resolve(rel, must_exist=True)  # type: ignore[arg-type]
        folder.resolve(data["output"])
        return project_from_dict(data, base_dir=folder.root, name="studio project")

    @classmethod
    def from_project(cls, project: Project, folder: Folder) -> Draft:
        """A draft of a loaded project; every file it names must lie inside ``folder``."""
        if project.source is None:
            raise ProjectError("this project names a style file instead of source clips; the studio "
                               "needs the neutral and stylized source clips")
        for key, path in project.inputs().items():
            folder.check(path, what=key)
        folder.check(project.output_path(), what="output")
        src, tgt = project.source, project.target
        rel = folder.relative
        return cls(
            neutral=rel(project.resolve(src.neutral)), styled=rel(project.resolve(src.styled)),
            target=rel(project.resolve(tgt.motion)), neutral_animation=src.neutral_animation,
            styled_animation=src.styled_animation, target_animation=tgt.animation,
            source_groups={n: GroupDraft.of(g) for n, g in src.groups.items()},
            target_groups={n: GroupDraft.of(g) for n, g in tgt.groups.items()},
            mapping=list(project.mapping), timing=project.timing, solve=project.solve,
            feet=tgt.feet, output=rel(project.output_path()),
        )


def _with_targets(m: MappingSpec, targets: list[str]) -> MappingSpec:
    """``m`` with another list of target groups (per-target phases kept where they still apply)."""
    phase: float | list[float] = m.phase
    if isinstance(m.phase, list):
        by_name = dict(zip(m.target, m.phase))
        phase = [by_name.get(t, 0.0) for t in targets]
    return MappingSpec.model_validate({**m.model_dump(mode="json"), "target": targets, "phase": phase})


def edit_mapping(m: MappingSpec, **changes: Any) -> MappingSpec:
    """``m`` with some fields changed, validated like a project file's mapping entry."""
    return MappingSpec.model_validate({**m.model_dump(mode="json"), **changes})


def edit_spec(spec: Any, **changes: Any) -> Any:
    """A timing or solve spec with some fields changed, validated."""
    return type(spec).model_validate({**spec.model_dump(mode="json"), **changes})
