"""The project file: loading, validation messages, saving and the JSON Schema."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import jsonschema
import pytest
import yaml
from pydantic import ValidationError

from stylegraft.errors import ProjectError
from stylegraft.project import (
    GroupSpec,
    MappingSpec,
    Project,
    load_project,
    project_from_dict,
    project_json_schema,
    save_project,
)

EXAMPLE = """\
source:
  neutral: walk_normal.bvh
  styled: walk_sad.bvh
  groups:
    head: {joints: [Chest, Neck, Head], features: [position]}
    arms: {joints: [Shoulder_L, UpperArm_L, LowerArm_L, Hand_L], features: [position, amplitude]}
target:
  motion: dragon_walk.bvh         # or a .glb, with `animation: Walk`
  groups:
    head: {joints: [Neck1, Neck2, Neck3, Head], stiffness: 2.0}
    tail: {joints: [Tail01, Tail08, Tail15], base: Tail01, lead: Tail15}
  feet: auto                      # or a list of joints, or none
mapping:
  - {source: head, target: head}
  - {source: arms, target: [tail], rotate: [0, 90, 0], mirror: false, phase: 0.0, mode: replace}
timing: {mode: dtw}               # or {mode: scale, scale: 1.0, offset: 0.0}
solve: {levels: 6, tolerance: 0.01, root: locked}
output: dragon_sad.bvh            # .bvh or .glb
"""


def example() -> dict:
    return yaml.safe_load(EXAMPLE)


def write(tmp_path: Path, data: dict | str, name: str = "project.yaml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def problem(tmp_path: Path, data: dict | str) -> str:
    """Load a broken project and return the ProjectError message."""
    path = write(tmp_path, data)
    with pytest.raises(ProjectError) as info:
        load_project(path)
    message = str(info.value)
    assert message.startswith(str(path))
    return message


# -- loading -----------------------------------------------------------------------------------


def test_example_loads(tmp_path):
    """The hand-written example of the brief loads with every value where it belongs."""
    p = load_project(write(tmp_path, EXAMPLE))
    assert p.source is not None and p.style is None
    assert list(p.source.groups) == ["head", "arms"]
    assert p.source.groups["arms"].features == ["position", "amplitude"]
    assert p.target.groups["head"].stiffness == 2.0
    assert p.target.groups["tail"].base == "Tail01" and p.target.groups["tail"].lead == "Tail15"
    assert p.target.feet == "auto"
    assert p.mapping[0].target == ["head"]
    assert p.mapping[1].rotate == (0.0, 90.0, 0.0) and p.mapping[1].mode == "replace"
    assert p.timing.mode == "dtw" and p.solve.levels == 6 and p.solve.root == "locked"
    assert p.output == Path("dragon_sad.bvh")


def test_defaults(tmp_path):
    """Keys left out take the documented defaults."""
    p = load_project(write(tmp_path, EXAMPLE))
    g = p.source.groups["head"]
    assert (g.base, g.lead, g.window, g.stiffness, g.keep) == (None, None, None, 1.0, False)
    m = p.mapping[0]
    assert (m.mirror, m.phase, m.mode, m.align, m.weight) == (False, 0.0, "replace", "neutral", 1.0)
    assert (p.timing.scale, p.timing.offset, p.timing.cyclic, p.timing.neutral) == (
        1.0,
        0.0,
        "auto",
        "dtw",
    )
    s = p.solve
    assert (s.max_tolerance, s.root_stiffness, s.stiffness_outside) == (0.03, 10.0, 10.0)
    assert (s.iterations, s.subsample, s.feature_smoothing_s) == (4, "auto", 0.05)
    assert p.report is None


def test_paths_resolve_relative_to_the_yaml_folder(tmp_path, monkeypatch):
    """Relative paths join the project file's folder, whatever the working directory."""
    path = write(tmp_path, EXAMPLE, "projects/sad/project.yaml")
    monkeypatch.chdir(tmp_path)
    p = load_project(Path("projects/sad/project.yaml"))
    folder = path.parent
    assert p.base_dir == folder
    assert p.resolve(p.source.neutral) == folder / "walk_normal.bvh"
    assert p.output_path() == folder / "dragon_sad.bvh"
    assert p.report_path() == folder / "dragon_sad.report.json"
    assert p.resolve("/abs/x.bvh") == Path("/abs/x.bvh")


def test_missing_files_lists_inputs_by_key(tmp_path):
    """missing_files names each absent input with its key path; it is empty once they exist."""
    p = load_project(write(tmp_path, EXAMPLE))
    missing = p.missing_files()
    assert missing == [
        f"source.neutral: {tmp_path / 'walk_normal.bvh'}",
        f"source.styled: {tmp_path / 'walk_sad.bvh'}",
        f"target.motion: {tmp_path / 'dragon_walk.bvh'}",
    ]
    for name in ("walk_normal.bvh", "walk_sad.bvh", "dragon_walk.bvh"):
        (tmp_path / name).write_text("")
    assert p.missing_files() == []


def test_shorthands(tmp_path):
    """A single target name becomes a list; feet none/null/false all mean "none"."""
    for feet in ("none", None, False):
        data = example()
        data["target"]["feet"] = feet
        data["mapping"][1]["target"] = "tail"
        p = project_from_dict(data, tmp_path)
        assert p.target.feet == "none"
        assert p.mapping[1].target == ["tail"]
    text = EXAMPLE.replace("feet: auto", "feet: none")
    assert load_project(write(tmp_path, text)).target.feet == "none"
    data = example()
    data["target"]["feet"] = ["Foot_L", "Foot_R"]
    assert project_from_dict(data, tmp_path).target.feet == ["Foot_L", "Foot_R"]


def test_style_file_instead_of_source(tmp_path):
    """With `style`, mapping sources are left for the style file to check."""
    data = example()
    del data["source"]
    data["style"] = "sad.style.json"
    data["mapping"][0]["source"] = "defined_in_the_style_file"
    p = project_from_dict(data, tmp_path)
    assert p.source is None and p.resolve(p.style) == tmp_path / "sad.style.json"
    assert p.missing_files()[0] == f"style: {tmp_path / 'sad.style.json'}"


def test_gltf_animation_names(tmp_path):
    """glTF targets take an animation name; an index written as a number is kept as text."""
    data = example()
    data["target"]["motion"] = "dragon.glb"
    data["target"]["animation"] = "Walk"
    assert project_from_dict(data, tmp_path).target.animation == "Walk"
    data["target"]["animation"] = 2
    assert project_from_dict(data, tmp_path).target.animation == "2"


def test_group_stiffness_of():
    """stiffness_of gives the group number, or the per-joint value with 1.0 for the others."""
    assert GroupSpec(joints=["A", "B"], stiffness=3).stiffness_of("B") == 3.0
    g = GroupSpec(joints=["A", "B"], stiffness={"A": 5})
    assert (g.stiffness_of("A"), g.stiffness_of("B")) == (5.0, 1.0)
    with pytest.raises(KeyError):
        g.stiffness_of("C")


def test_mapping_phase_of():
    """phase_of gives the single phase to every target, or each target its own."""
    assert MappingSpec(source="a", target=["x", "y"], phase=0.5).phase_of(1) == 0.5
    m = MappingSpec(source="a", target=["x", "y"], phase=[0.1, 0.2])
    assert (m.phase_of(0), m.phase_of(1)) == (0.1, 0.2)


def test_models_are_frozen(tmp_path):
    """Project models cannot be changed in place."""
    p = load_project(write(tmp_path, EXAMPLE))
    with pytest.raises(ValidationError):
        p.solve.levels = 3  # type: ignore[misc]


# -- errors ------------------------------------------------------------------------------------


def test_unknown_mapping_target_suggests_the_closest(tmp_path):
    """A misspelled target group names mapping[1].target and suggests the defined group."""
    data = example()
    data["mapping"][1]["target"] = ["tial"]
    msg = problem(tmp_path, data)
    assert "mapping[1].target: group 'tial' is not in target.groups; did you mean 'tail'?" in msg


def test_unknown_mapping_source_suggests_the_closest(tmp_path):
    """A misspelled source group names mapping[1].source and suggests the defined group."""
    data = example()
    data["mapping"][1]["source"] = "arm"
    assert (
        "mapping[1].source: group 'arm' is not in source.groups; did you mean 'arms'?"
        in problem(tmp_path, data)
    )


def test_bad_enum(tmp_path):
    """A value outside a closed set lists the allowed values and the nearest one."""
    data = example()
    data["solve"]["root"] = "rotat"
    msg = problem(tmp_path, data)
    assert "solve.root: 'rotat' is not one of 'locked', 'rotate'; did you mean 'rotate'?" in msg


def test_negative_stiffness(tmp_path):
    """A stiffness <= 0 is refused at its key path."""
    data = example()
    data["target"]["groups"]["head"]["stiffness"] = -1
    assert "target.groups.head.stiffness: stiffness must be > 0, got -1" in problem(tmp_path, data)


def test_stiffness_mapping_names_group_joints_only(tmp_path):
    """A per-joint stiffness for a joint outside the group is refused with a suggestion."""
    data = example()
    data["target"]["groups"]["head"]["stiffness"] = {"Nek1": 2.0}
    msg = problem(tmp_path, data)
    assert "target.groups.head.stiffness: joint 'Nek1' is not in this group's joints" in msg
    assert "'Neck1'" in msg


def test_lead_not_in_joints(tmp_path):
    """A lead joint that is not one of the group's joints names the group and the key."""
    data = example()
    data["target"]["groups"]["tail"]["lead"] = "Tail16"
    msg = problem(tmp_path, data)
    assert "target.groups.tail.lead: lead joint 'Tail16' is not in this group's joints" in msg


def test_phase_list_length_must_match_targets(tmp_path):
    """A phase list needs one value per target group."""
    data = example()
    data["mapping"][1]["phase"] = [0.1, 0.2]
    assert "mapping[1].phase: 2 phases for 1 target group(s)" in problem(tmp_path, data)


def test_both_source_and_style(tmp_path):
    """Giving both source and style is an error."""
    data = example()
    data["style"] = "sad.style.json"
    assert "style: both source and style are given" in problem(tmp_path, data)


def test_neither_source_nor_style(tmp_path):
    """Giving neither source nor style is an error."""
    data = example()
    del data["source"]
    assert "source: neither source nor style is given" in problem(tmp_path, data)


def test_unknown_key_typo(tmp_path):
    """A misspelled key names its full path and suggests the real key."""
    data = example()
    data["target"]["groups"]["head"]["stifness"] = 2.0
    msg = problem(tmp_path, data)
    assert "target.groups.head.stifness: key 'stifness' is not in target.groups.head" in msg
    assert "did you mean 'stiffness'?" in msg


def test_empty_joint_list(tmp_path):
    """A group without joints says it needs at least one."""
    data = example()
    data["source"]["groups"]["head"]["joints"] = []
    assert "source.groups.head.joints: a group needs at least one joint" in problem(tmp_path, data)


def test_kept_group_cannot_be_mapped(tmp_path):
    """A target group with keep: true is refused as a mapping target."""
    data = example()
    data["target"]["groups"]["tail"]["keep"] = True
    assert "mapping[1].target: target group 'tail' has keep: true" in problem(tmp_path, data)


def test_missing_required_key(tmp_path):
    """A missing required key is named with its path."""
    data = example()
    del data["target"]["motion"]
    assert "target.motion: this key is required but missing; add it" in problem(tmp_path, data)


def test_all_problems_reported_together(tmp_path):
    """Field errors and cross-section errors come in one message, one line each."""
    data = example()
    data["solve"]["levels"] = 0
    data["mapping"][0]["target"] = "hed"
    data["timnig"] = {}
    msg = problem(tmp_path, data)
    assert "3 problems" in msg
    assert "\n  solve.levels: must be >= 1, got 0" in msg
    assert "\n  timnig: key 'timnig' is not in the top level; did you mean 'timing'?" in msg
    assert "\n  mapping[0].target: group 'hed' is not in target.groups" in msg


def test_yaml_syntax_error_names_the_line(tmp_path):
    """Broken YAML gives a ProjectError with file:line."""
    text = EXAMPLE.replace("output: dragon_sad.bvh", "output: dragon: sad.bvh")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith("output:"))
    msg = problem(tmp_path, text)
    assert msg.startswith(f"{tmp_path / 'project.yaml'}:{line}: invalid YAML at line {line}")


def test_duplicate_yaml_key(tmp_path):
    """A key given twice is refused rather than silently overwritten."""
    msg = problem(tmp_path, EXAMPLE + "output: other.bvh\n")
    assert "duplicate key 'output'" in msg and ":19:" in msg


def test_file_level_errors(tmp_path):
    """A missing file, an empty file and a non-mapping top level are ProjectErrors."""
    with pytest.raises(ProjectError, match="no such project file"):
        load_project(tmp_path / "nope.yaml")
    assert "the project is empty" in problem(tmp_path, "")
    assert "the top level must be a mapping" in problem(tmp_path, "- a\n- b\n")


def test_base_dir_is_not_a_file_key(tmp_path):
    """base_dir comes from the file's location and cannot be set in the file."""
    data = example()
    data["base_dir"] = "/elsewhere"
    assert "base_dir: this key is not allowed" in problem(tmp_path, data)


# -- saving ------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    """Saving then loading gives an equal project, in the same folder or another one."""
    p = load_project(write(tmp_path, EXAMPLE))
    same = save_project(p, tmp_path / "copy.yaml")
    assert load_project(same) == p
    moved = load_project(save_project(p, tmp_path / "deeper" / "moved.yaml"))
    assert moved == p
    assert moved.source.neutral == Path("../walk_normal.bvh")
    assert moved.resolve(moved.target.motion) == tmp_path / "deeper" / ".." / "dragon_walk.bvh"
    assert [f.name for f in (tmp_path / "deeper").iterdir()] == ["moved.yaml"]  # no temp file left


def test_round_trip_keeps_non_defaults(tmp_path):
    """Every non-default value survives a save/load round trip."""
    data = example()
    data["target"]["groups"]["tail"].update(window=[0.5, 1.5], stiffness={"Tail08": 3.0})
    data["target"]["groups"]["body"] = {"joints": ["Spine"], "keep": True}
    data["target"]["feet"] = ["Foot_L"]
    data["mapping"][1].update(target=["tail", "head"], phase=[0.1, 0.2], mode="delta", align="rest")
    data["timing"] = {"mode": "scale", "scale": 1.5, "offset": -0.25, "cyclic": True}
    data["solve"] = {"root": "rotate", "subsample": 2, "levels": 3}
    data["report"] = "out/report.json"
    p = project_from_dict(data, tmp_path)
    q = load_project(save_project(p, tmp_path / "saved.yaml"))
    assert q == p
    assert q.model_dump(exclude={"base_dir"}) == p.model_dump(exclude={"base_dir"})


def test_saved_file_is_compact_yaml(tmp_path):
    """The saved file leaves defaults out and writes short groups on one line."""
    p = load_project(write(tmp_path, EXAMPLE))
    text = save_project(p, tmp_path / "saved.yaml").read_text()
    assert "head: {joints: [Chest, Neck, Head]}" in text
    assert "- {source: head, target: head}" in text
    assert "base_dir" not in text and "stiffness_outside" not in text
    assert len(text.splitlines()) < 20


def test_equality_ignores_where_paths_were_written_from(tmp_path):
    """Projects naming the same files from different folders are equal; other changes are not."""
    data = example()
    a = project_from_dict(data, tmp_path)
    b = a.relocated(tmp_path / "x" / "y")
    assert b.base_dir == tmp_path / "x" / "y" and b.output == Path("../../dragon_sad.bvh")
    assert a == b and hash(a) == hash(b)
    data["solve"]["levels"] = 5
    assert project_from_dict(data, tmp_path) != a


# -- JSON Schema -------------------------------------------------------------------------------


def test_json_schema_validates_the_example():
    """The schema is valid JSON Schema, accepts the example and has no base_dir."""
    schema = project_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(example(), schema)
    assert "base_dir" not in schema["properties"]
    data = example()
    data["target"]["feet"] = None
    jsonschema.validate(data, schema)


@pytest.mark.parametrize(
    "breakage",
    [
        lambda d: d["solve"].__setitem__("root", "rotat"),
        lambda d: d["target"]["groups"]["head"].__setitem__("stifness", 1.0),
        lambda d: d["target"]["groups"]["head"].__setitem__("stiffness", -1),
        lambda d: d.pop("output"),
        lambda d: d["mapping"][0].__setitem__("rotate", [0, 1]),
    ],
)
def test_json_schema_rejects_broken_projects(breakage):
    """The schema refuses a bad enum, a typo'd key, a negative stiffness, a missing key, bad rotate."""
    data = copy.deepcopy(example())
    breakage(data)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, project_json_schema())


def test_python_construction_validates_too(tmp_path):
    """Building a Project in Python runs the same cross-section checks."""
    data = example()
    data["mapping"][1]["target"] = "tial"
    with pytest.raises(ValidationError, match="did you mean 'tail'"):
        Project.model_validate({**data, "base_dir": os.fspath(tmp_path)})
