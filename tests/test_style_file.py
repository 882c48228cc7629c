"""Style files (stylegraft.style_file): round trip, provenance, damage, and reuse on several targets."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from stylegraft.creatures import make_creature
from stylegraft.demo import EXAMPLES, bandai_clip
from stylegraft.errors import ProjectError
from stylegraft.io import load_motion, save_motion
from stylegraft.pipeline import extract_project_style, extract_to_file, run_project, transfer_files
from stylegraft.project import project_from_dict
from stylegraft.style_file import VERSION, load_style, save_style

DRAGON = next(e for e in EXAMPLES if e.name == "sad-dragon")
THREE = next(e for e in EXAMPLES if e.name == "proud-three-headed")
FRAMES = 240


def source_project(tmp: Path, style: str = "sad", example=DRAGON):
    """The example's source groups on the bundled Bandai clips (its target written short)."""
    target = tmp / f"{example.target}.bvh"
    if not target.exists():
        save_motion(make_creature(example.target, frames=FRAMES), target)
    data = {"source": {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(style)),
                       "groups": {**DRAGON.source_groups, **THREE.source_groups}},
            "target": {"motion": str(target), "groups": example.target_groups},
            "mapping": example.mapping, "timing": {"mode": "cycle"}, "output": str(tmp / "out.bvh")}
    return project_from_dict(data, base_dir=tmp)


def mapping_project(tmp: Path, style_file: Path, example):
    """A project that takes its style from a file: target groups and mapping only."""
    target = tmp / f"{example.target}.bvh"
    if not target.exists():
        save_motion(make_creature(example.target, frames=FRAMES), target)
    data = {"style": str(style_file), "target": {"motion": str(target), "groups": example.target_groups},
            "mapping": example.mapping, "timing": {"mode": "cycle"}, "output": str(tmp / f"{example.name}.bvh")}
    return project_from_dict(data, base_dir=tmp)


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    """(folder, source project, in-memory style, style file) for the Bandai sad walk."""
    tmp = tmp_path_factory.mktemp("style")
    project = source_project(tmp)
    path = tmp / "sad.style.json"
    style = extract_to_file(project, path)
    return tmp, project, style, path


def assert_same_arrays(a, b, what: str):
    assert np.shape(a) == np.shape(b), what
    assert np.allclose(a, b, rtol=0, atol=1e-9), what


def test_round_trip_keeps_every_feature(extracted):
    """save → load gives back every group, RV and feature (arrays within 1e-9, scalars equal)."""
    _, _, style, path = extracted
    back = load_style(path)
    assert back.fps == style.fps and back.num_frames == style.num_frames and back.cyclic == style.cyclic
    assert_same_arrays(back.lateral_axis, style.lateral_axis, "lateral_axis")
    assert_same_arrays(back.timing_curve, style.timing_curve, "timing_curve")
    assert back.provenance == style.provenance
    assert list(back.groups) == list(style.groups)
    for name, g in style.groups.items():
        h = back.groups[name]
        assert (h.joints, h.features, h.base, h.lead, h.window_s) == (g.joints, g.features, g.base, g.lead, g.window_s)
        assert (h.position is None) == (g.position is None) and (h.amplitude is None) == (g.amplitude is None)
        if g.position is not None:
            for k in ("direction", "length_ratio", "neutral_direction", "mean_neutral", "mean_styled", "rest_direction"):
                assert_same_arrays(getattr(h.position, k), getattr(g.position, k), f"{name}.{k}")
        if g.amplitude is not None:
            for k in ("ratio", "offset_rad", "offset_relative"):
                assert getattr(h.amplitude, k) == getattr(g.amplitude, k)
            assert_same_arrays(h.amplitude.axis_heading, g.amplitude.axis_heading, f"{name}.axis_heading")
            for jh, jg in zip(h.amplitude.joints, g.amplitude.joints, strict=True):
                assert jh.joint == jg.joint and jh.range_styled_rad == jg.range_styled_rad
                assert_same_arrays(jh.ref_rot, jg.ref_rot, f"{name}.{jg.joint}.ref_rot")


def test_saving_a_loaded_style_gives_the_same_file(extracted, tmp_path):
    """load → save reproduces the file byte for byte (the format is stable)."""
    _, _, _, path = extracted
    again = tmp_path / "again.json"
    save_style(load_style(path), again)
    assert again.read_bytes() == path.read_bytes()


def test_style_file_is_plain_json(extracted):
    """The style file is one JSON document naming its format and version: no pickle, readable anywhere."""
    _, _, _, path = extracted
    data = json.loads(path.read_text(encoding="utf-8"))
    assert data["format"] == "stylegraft-style" and data["version"] == VERSION
    assert set(data["groups"]) == {"head", "swing_L", "swing_R", "torso"}


def test_provenance_records_the_inputs_hashes_and_parameters(extracted):
    """Provenance holds the sha256 of both source clips, the stylegraft version and the extraction parameters."""
    _, project, style, _ = extracted
    prov = style.provenance
    for key, clip in (("neutral", bandai_clip("normal")), ("styled", bandai_clip("sad"))):
        assert prov[key]["sha256"] == hashlib.sha256(Path(clip).read_bytes()).hexdigest()
        assert Path(project.resolve(prov[key]["file"])).resolve() == Path(clip).resolve()
    assert prov["stylegraft"] and prov["feature_smoothing_s"] == project.solve.feature_smoothing_s
    assert prov["timing_neutral"] == project.timing.neutral


def edited(path: Path, tmp_path: Path, edit) -> Path:
    data = json.loads(path.read_text(encoding="utf-8"))
    edit(data)
    out = tmp_path / "edited.json"
    out.write_text(json.dumps(data), encoding="utf-8")
    return out


def test_a_truncated_file_is_a_clear_error(extracted, tmp_path):
    """A style file cut short is a ProjectError naming the file, not a JSON traceback."""
    _, _, _, path = extracted
    bad = tmp_path / "cut.json"
    bad.write_bytes(path.read_bytes()[:500])
    with pytest.raises(ProjectError, match=r"cut\.json.*not a JSON style file"):
        load_style(bad)


def test_a_wrong_version_is_a_clear_error(extracted, tmp_path):
    """A style file of another format version is a ProjectError saying which version and what to do."""
    _, _, _, path = extracted
    bad = edited(path, tmp_path, lambda d: d.update(version=VERSION + 1))
    with pytest.raises(ProjectError, match=rf"version {VERSION + 1} is not supported.*extract the style again"):
        load_style(bad)


def test_another_json_file_is_not_taken_for_a_style(tmp_path):
    """A JSON file that is not a style (another format tag, or a list) is a ProjectError."""
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "something-else", "version": 1}))
    with pytest.raises(ProjectError, match="not a stylegraft style file"):
        load_style(other)
    other.write_text("[1, 2, 3]")
    with pytest.raises(ProjectError, match="not a stylegraft style file"):
        load_style(other)


def test_a_missing_style_file_is_a_clear_error(tmp_path):
    """A style path that does not exist is a ProjectError naming it."""
    with pytest.raises(ProjectError, match=r"nope\.json: no such style file"):
        load_style(tmp_path / "nope.json")


@pytest.mark.parametrize("damage", [
    pytest.param(lambda d: d.pop("fps"), id="missing fps"),
    pytest.param(lambda d: d["groups"]["head"]["position"].pop("length_ratio"), id="missing array"),
    pytest.param(lambda d: d["groups"]["head"]["position"].update(direction=[[1, 2]]), id="wrong shape"),
    pytest.param(lambda d: d["groups"]["head"]["position"].update(direction="oops"), id="not numbers"),
    pytest.param(lambda d: d["groups"]["head"]["position"].update(mean_neutral=[0, float("nan"), 1]), id="nan"),
    pytest.param(lambda d: d["groups"]["torso"]["position"].update(length_ratio=[1.0]), id="frames differ"),
    pytest.param(lambda d: d["groups"]["swing_L"]["amplitude"].update(ratio="wide"), id="bad ratio"),
    pytest.param(lambda d: d.update(fps=-5), id="negative fps"),
])
def test_a_damaged_file_is_a_clear_error(extracted, tmp_path, damage):
    """A damaged style (missing key, wrong shape, not numbers) is a ProjectError at load time, not a crash later."""
    _, _, _, path = extracted
    with pytest.raises(ProjectError, match=r"edited\.json: style file is damaged.*extract the style again"):
        load_style(edited(path, tmp_path, damage))


# -- one style, many targets -----------------------------------------------------------------------
def assert_meets_the_numbers(report):
    o = report["overall"]
    named = {u["constraint"] for u in report["unreached"]}
    for g in report["groups"]:
        if g.get("position"):
            p = g["position"]
            assert (p["mean_rel"] <= 0.01 and p["max_rel"] <= 0.03) or f"{g['source']}->{g['target']} position" in named
        if g.get("amplitude"):
            a = g["amplitude"]
            assert a["achieved_ratio"] == pytest.approx(a["requested_ratio"], rel=0.10)
    assert o["bone_length_error_rel"] <= 1e-6


def test_one_style_file_drives_two_targets(extracted, tmp_path):
    """The same style file, without re-extraction, restyles a dragon and a three-headed creature."""
    _, _, style, path = extracted
    runs = []
    for ex in (DRAGON, THREE):
        project = mapping_project(tmp_path, path, ex)
        run = transfer_files(path, project.resolve(project.target.motion), project, tmp_path / f"{ex.name}.bvh")
        assert_meets_the_numbers(run.report)
        assert load_motion(tmp_path / f"{ex.name}.bvh").num_frames == FRAMES
        runs.append(run)
    req = lambda run: {g["source"]: g["amplitude"]["requested_ratio"] for g in run.report["groups"] if g.get("amplitude")}
    assert req(runs[0]) == req(runs[1]) == {k: style.groups[k].amplitude.ratio for k in ("swing_L", "swing_R")}


def test_a_project_can_name_a_style_file_instead_of_source_clips(extracted, tmp_path):
    """``style: file`` in a project runs like ``source:`` does, without the source clips."""
    _, _, _, path = extracted
    project = mapping_project(tmp_path, path, DRAGON)
    assert project.source is None
    run = run_project(project, write=True)
    assert_meets_the_numbers(run.report)
    assert (tmp_path / f"{DRAGON.name}.bvh").exists()


def test_a_style_from_file_transfers_like_the_extracted_one(extracted, tmp_path):
    """Transferring the saved style gives the same motion as transferring the freshly extracted one (≤ 1e-6 rad)."""
    folder, project, _, path = extracted
    direct = run_project(project, write=False).motion
    mp = mapping_project(tmp_path, path, DRAGON)
    from_file = transfer_files(path, project.resolve(project.target.motion), mp, tmp_path / "f.bvh").motion
    dots = np.abs(np.sum(direct.rot_local * from_file.rot_local, axis=-1))
    assert np.all(dots > np.cos(0.5e-6))


def test_extraction_does_not_depend_on_the_target(extracted, tmp_path):
    """Extracting the style of one source project for two different targets gives the same style file."""
    _, _, _, path = extracted
    other = source_project(tmp_path, example=THREE)
    again = tmp_path / "again.json"
    save_style(extract_project_style(other), again)
    assert json.loads(again.read_text())["groups"] == json.loads(path.read_text())["groups"]
