"""The style-transfer commands (stylegraft.cli): one-line errors, JSON, schema, extract/transfer = run,
atomic outputs, untouched inputs, and hand-written projects for characters not in the repository."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_path

from stylegraft import cli
from stylegraft.creatures import make_creature
from stylegraft.demo import bandai_clip
from stylegraft.errors import SolveError
from stylegraft.io import load_motion, save_motion
from stylegraft.project import load_project

CLI = [sys.executable, "-c", "from stylegraft.cli import main; main()"]


def run_main(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    """``stylegraft ARGS`` in-process through ``main()`` (its exit codes and error handling)."""
    monkeypatch.setattr(sys, "argv", ["stylegraft", *map(str, args)])
    code = 0
    try:
        cli.main()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_process(*args, cwd=None) -> subprocess.CompletedProcess:
    """The real console entry point in a subprocess."""
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300, cwd=cwd)


def assert_one_line_error(code: int, err: str, *needles: str) -> str:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def workdir(tmp_path) -> Path:
    """A folder with the Bandai neutral and sad walks copied in (inputs for relative paths)."""
    for style in ("normal", "sad"):
        shutil.copy(bandai_clip(style), tmp_path / f"walk_{style}.bvh")
    return tmp_path


def human_target(folder: Path, frames: int = 150) -> Path:
    path = folder / "human.bvh"
    save_motion(make_creature("human", frames=frames), path)
    return path


PROJECT = """\
    source:
      neutral: walk_normal.bvh
      styled: walk_sad.bvh
      groups:
        head: {{joints: [{head}], features: [position]}}
        arms: {{joints: [Shoulder_L, UpperArm_L, LowerArm_L, Hand_L], features: [position, amplitude]}}
    target:
      motion: {target}
      groups:
        head: {{joints: [{target_head}], stiffness: 2.0}}
        arm: {{joints: [clavicle_l, upperarm_l, lowerarm_l, hand_l]}}
      feet: auto
    mapping:
      - {{source: head, target: head}}
      - {{source: arms, target: [arm], mirror: false, phase: 0.0, mode: replace}}
    timing: {{mode: cycle}}
    solve: {{levels: 6, tolerance: 0.01, root: locked}}
    output: out.bvh
    """


def write_project(folder: Path, name: str = "p.yaml", head: str = "Chest, Neck, Head", target: str = "human.bvh",
                  target_head: str = "spine_03, neck_01, head", text: str | None = None) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text if text is not None else PROJECT.format(
        head=head, target=target, target_head=target_head)), encoding="utf-8")
    return path


# -- one clear error -----------------------------------------------------------------------------
BROKEN_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Head
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.033333
0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 zz 0
"""


def test_broken_bvh_target_is_one_line_naming_file_and_line(monkeypatch, capsys, workdir):
    """A project whose target BVH has a bad number gives one line naming the file and its line, exit 2."""
    (workdir / "broken.bvh").write_text(BROKEN_BVH)
    project = write_project(workdir, target="broken.bvh")
    line = assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "broken.bvh:20")
    assert "'zz'" in line


def test_broken_bvh_in_inspect_is_one_line(monkeypatch, capsys, tmp_path):
    """``inspect`` of a broken BVH gives the same one-line error."""
    (tmp_path / "broken.bvh").write_text(BROKEN_BVH)
    assert_one_line_error(*run_main(monkeypatch, capsys, "inspect", tmp_path / "broken.bvh")[::2], "broken.bvh:20")


def test_unknown_joint_in_project_suggests_the_closest(monkeypatch, capsys, workdir):
    """An unknown source joint names the group's key path and suggests the right joint, on one (long) line."""
    human_target(workdir)
    project = write_project(workdir, head="Chest, Nek, Head")
    line = assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2],
                                 "'Nek'", "source.groups.head", "did you mean 'Neck'")
    assert len(line) > 80  # long enough that a wrapping console would have split it


def test_unknown_target_joint_suggests_the_closest(monkeypatch, capsys, workdir):
    """An unknown target joint names target.groups.<name> and suggests the closest joint."""
    human_target(workdir)
    project = write_project(workdir, target_head="spine_03, neck_1, head")
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2],
                          "target.groups.head", "did you mean 'neck_01'")


def test_position_group_with_one_joint_is_one_line(monkeypatch, capsys, workdir):
    """A position group of one joint is one line naming the group and suggesting features: [amplitude]."""
    human_target(workdir)
    project = write_project(workdir, head="Head")
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2],
                          "group 'head'", "only one joint", "amplitude")


ZERO_BONE_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Neck
  {
    OFFSET 0 40 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 10 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT HeadTop
      {
        OFFSET 0 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 8 0
        }
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.033333
0 90 0 0 0 0 0 0 0 0 0 0 0 0 0
0 90 1 0 0 0 5 0 0 0 0 0 0 0 0
0 90 2 0 0 0 10 0 0 0 0 0 0 0 0
"""


def test_zero_length_rv_is_one_line(monkeypatch, capsys, workdir):
    """A target group whose base and lead sit at the same place (a zero-length bone) is one line naming both."""
    (workdir / "zero.bvh").write_text(ZERO_BONE_BVH)
    text = PROJECT.format(head="Chest, Neck, Head", target="zero.bvh", target_head="Head, HeadTop")
    text = "\n".join(line for line in text.splitlines() if "arm: {" not in line and "source: arms" not in line)
    project = write_project(workdir, text=text + "\n")
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2],
                          "group 'head'", "'Head'", "'HeadTop'", "same place")


def test_clip_with_no_frames_is_one_line(monkeypatch, capsys, workdir):
    """A source clip with zero frames is one line naming that file."""
    empty = BROKEN_BVH.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.033333\n"
    (workdir / "walk_sad.bvh").write_text(empty)
    human_target(workdir)
    project = write_project(workdir)
    line = assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "walk_sad.bvh")
    assert "frame" in line.lower()


def test_missing_input_file_is_one_line_naming_its_key(monkeypatch, capsys, workdir):
    """A project naming a missing target file is one line with the key path and the resolved path."""
    project = write_project(workdir, target="no_such_dragon.bvh")
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2],
                          "target.motion", str(workdir / "no_such_dragon.bvh"))


def test_missing_project_file_is_one_line(monkeypatch, capsys, tmp_path):
    """``run`` of a project file that does not exist is one line naming it."""
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", tmp_path / "nope.yaml", "--no-preview")[::2], "nope.yaml")


def test_bad_yaml_key_is_one_line_with_the_key_path_and_a_suggestion(monkeypatch, capsys, workdir):
    """A misspelt optional key (``solve.levles``) is one line naming the key path and suggesting ``levels``."""
    human_target(workdir)
    text = PROJECT.format(head="Chest, Neck, Head", target="human.bvh", target_head="spine_03, neck_01, head")
    project = write_project(workdir, text=text.replace("{levels: 6,", "{levles: 6,"))
    line = assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "p.yaml")
    assert "solve.levles" in line and "did you mean 'levels'" in line


def test_misspelt_required_key_is_one_line(monkeypatch, capsys, workdir):
    """A misspelt required key (``target.grups``) is one line suggesting ``groups`` (not also 'groups is missing')."""
    human_target(workdir)
    text = PROJECT.format(head="Chest, Neck, Head", target="human.bvh", target_head="spine_03, neck_01, head")
    project = write_project(workdir, text=text.replace("  groups:\n        head: {joints: [spine_03",
                                                       "  grups:\n        head: {joints: [spine_03"))
    line = assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "p.yaml")
    assert "target.grups" in line and "did you mean 'groups'" in line


def test_yaml_syntax_error_names_the_line(monkeypatch, capsys, workdir):
    """Broken YAML syntax is one line naming the file and the line number."""
    project = write_project(workdir, text="source:\n  neutral: [a, b\ntarget: x\n")
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "p.yaml:", "line")


def test_markup_like_text_in_a_message_is_printed_as_is(monkeypatch, capsys, tmp_path):
    """Square brackets in an error message (``[x, y, z]``, ``[/bold]``) reach stderr intact, not read as rich markup."""
    from stylegraft import pipeline

    def failing(*args, **kwargs):
        raise SolveError("expected [x, y, z] got [/bold]")

    monkeypatch.setattr(pipeline, "inspect_file", failing)
    (tmp_path / "x.bvh").write_text(BROKEN_BVH)
    assert_one_line_error(*run_main(monkeypatch, capsys, "inspect", tmp_path / "x.bvh")[::2],
                          "expected [x, y, z] got [/bold]")


def test_the_real_entry_point_gives_exit_2_and_no_traceback(workdir):
    """The console script path (a subprocess) turns a user error into exit code 2 and one line."""
    project = write_project(workdir, head="Chest, Nek, Head")
    human_target(workdir)
    res = run_process("run", project, "--no-preview")
    assert_one_line_error(res.returncode, res.stderr, "did you mean 'Neck'")
    assert res.stdout == ""


# -- inspect, schema -------------------------------------------------------------------------------
def test_inspect_json_reports_the_clip(monkeypatch, capsys):
    """``inspect --json`` on a Bandai walk gives its joints, frames, fps and the documented keys."""
    code, out, _ = run_main(monkeypatch, capsys, "inspect", bandai_clip("sad"), "--json")
    assert code == 0
    info = json.loads(out)
    assert {"file", "format", "name", "joints", "joint_names", "parents", "end_sites", "frames", "fps",
            "duration_s", "channels", "limb_chains", "height"} <= set(info)
    assert info["joints"] == 22 and info["format"] == "bvh" and info["fps"] == pytest.approx(30.0, rel=1e-4)
    assert info["frames"] == load_motion(bandai_clip("sad")).num_frames
    assert len(info["joint_names"]) == len(info["parents"]) == len(info["channels"]) == 22


def test_schema_is_a_valid_json_schema_that_accepts_the_issue_example(monkeypatch, capsys, workdir):
    """``schema`` prints a valid JSON Schema (2020-12) that accepts a hand-written project and rejects a typo."""
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    code, out, _ = run_main(monkeypatch, capsys, "schema")
    assert code == 0
    schema = json.loads(out)
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    good = yaml.safe_load(textwrap.dedent(PROJECT.format(head="Chest, Neck, Head", target="human.bvh",
                                                         target_head="spine_03, neck_01, head")))
    assert list(validator.iter_errors(good)) == []
    bad = {**good, "target": {**good["target"], "grups": good["target"]["groups"]}}
    assert list(validator.iter_errors(bad))


# -- run, extract + transfer ---------------------------------------------------------------------
def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_extract_then_transfer_equals_run(monkeypatch, capsys, workdir):
    """``extract`` + ``transfer`` writes the same motion as ``run`` (≤ 1e-6 rad), and the same report numbers."""
    human_target(workdir)
    project = write_project(workdir)
    assert run_main(monkeypatch, capsys, "run", project, "-q", "--no-preview")[0] == 0
    assert run_main(monkeypatch, capsys, "extract", project, "-o", workdir / "sad.json", "-q")[0] == 0
    code, out, _ = run_main(monkeypatch, capsys, "transfer", workdir / "sad.json", workdir / "human.bvh",
                            "-m", project, "-o", workdir / "t.bvh", "--json")
    assert code == 0
    via_file = json.loads(out)
    a, b = load_motion(workdir / "out.bvh"), load_motion(workdir / "t.bvh")
    assert np.all(np.abs(np.sum(a.rot_local * b.rot_local, axis=-1)) > np.cos(0.5e-6))
    ran = json.loads((workdir / "out.report.json").read_text())
    assert via_file["overall"]["positional_error_max_rel"] == pytest.approx(
        ran["overall"]["positional_error_max_rel"], rel=1e-3, abs=1e-6)
    assert (workdir / "t.report.json").exists()


def test_run_json_prints_the_report_and_leaves_the_inputs_unmodified(monkeypatch, capsys, workdir):
    """``run --json`` prints the quality report on stdout; every input file keeps its bytes."""
    human_target(workdir)
    project = write_project(workdir)
    inputs = [workdir / "walk_normal.bvh", workdir / "walk_sad.bvh", workdir / "human.bvh", project]
    before = {p: sha(p) for p in inputs}
    code, out, err = run_main(monkeypatch, capsys, "run", project, "--json", "--no-preview")
    assert code == 0, err
    report = json.loads(out)
    assert {"overall", "groups", "unreached", "levels", "stages_s", "target"} <= set(report)
    assert report == json.loads((workdir / "out.report.json").read_text())
    assert {p: sha(p) for p in inputs} == before


def test_run_prints_a_summary_table(monkeypatch, capsys, workdir):
    """``run`` without --json prints the per-group table and the files it wrote."""
    human_target(workdir)
    project = write_project(workdir)
    code, out, _ = run_main(monkeypatch, capsys, "run", project, "--no-preview")
    assert code == 0
    assert "head → head" in out and "arms → arm" in out and "wrote" in out and "out.bvh" in out


def test_no_output_is_written_when_the_solve_fails(monkeypatch, capsys, workdir):
    """When the solve raises, ``run`` exits 2 with one line and writes neither output nor report nor temp files."""
    from stylegraft import transfer

    human_target(workdir)
    project = write_project(workdir)
    listing = sorted(p.name for p in workdir.iterdir())

    def failing(*args, **kwargs):
        raise SolveError("the solver gave up (test)")

    monkeypatch.setattr(transfer, "solve", failing)
    assert_one_line_error(*run_main(monkeypatch, capsys, "run", project, "--no-preview")[::2], "the solver gave up")
    assert sorted(p.name for p in workdir.iterdir()) == listing


def test_a_failed_write_keeps_the_previous_output(monkeypatch, capsys, workdir):
    """If writing fails midway (fsync raises), the previous output file is intact and no partial file is left."""
    import os

    from stylegraft import pipeline

    human_target(workdir)
    project = write_project(workdir)
    assert run_main(monkeypatch, capsys, "run", project, "-q", "--no-preview")[0] == 0
    old = sha(workdir / "out.bvh")
    listing = sorted(p.name for p in workdir.iterdir())

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError):
        pipeline.run_project(load_project(project))
    assert sha(workdir / "out.bvh") == old
    assert sorted(p.name for p in workdir.iterdir()) == listing


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX permissions")
def test_outputs_get_ordinary_file_permissions(monkeypatch, capsys, workdir):
    """Outputs written atomically get the permissions of any new file (0o666 less the umask), not mkstemp's 0o600."""
    import os

    human_target(workdir)
    project = write_project(workdir)
    assert run_main(monkeypatch, capsys, "run", project, "-q", "--no-preview")[0] == 0
    mask = os.umask(0)
    os.umask(mask)
    for name in ("out.bvh", "out.report.json"):
        assert (workdir / name).stat().st_mode & 0o777 == 0o666 & ~mask, name


# -- hand-written projects for characters not in the repository ----------------------------------------
CMU_PROJECT = """\
source:
  neutral: walk_normal.bvh
  styled: walk_sad.bvh
  groups:
    head: {joints: [Chest, Neck, Head], features: [position]}
    arm_L: {joints: [Shoulder_L, UpperArm_L, LowerArm_L, Hand_L], features: [position, amplitude]}
    arm_R: {joints: [Shoulder_R, UpperArm_R, LowerArm_R, Hand_R], features: [position, amplitude]}
target:
  motion: 131_01.bvh
  groups:
    head: {joints: [Chest2, lowerneck, Neck, Head]}
    arm_L: {joints: [LeftCollar, LeftShoulder, LeftElbow, LeftWrist], stiffness: 2.0}
    arm_R: {joints: [RightCollar, RightShoulder, RightElbow, RightWrist]}
  feet: auto
mapping:
  - {source: head, target: head}
  - {source: arm_L, target: arm_L}
  - {source: arm_R, target: [arm_R], mirror: false, phase: 0.0, mode: replace}
timing: {mode: cycle}
solve: {levels: 6, tolerance: 0.01, root: locked}
output: cmu_sad.bvh
"""

RAPTOR_PROJECT = """\
source:
  neutral: walk_normal.bvh
  styled: walk_sad.bvh
  groups:
    head: {joints: [Chest, Neck, Head], features: [position]}
    torso: {joints: [Hips, Spine, Chest, Neck, Head], features: [position]}
    arms: {joints: [Shoulder_L, UpperArm_L, LowerArm_L, Hand_L], features: [position, amplitude]}
target:
  motion: velociraptor.glb
  animation: Walk
  groups:
    head: {joints: [Shoulders, Neck, Head], stiffness: 2.0}
    tail: {joints: [Tail1, Tail2, Tail3, Tail4, Tail5], base: Tail1, lead: Tail5}
    arm_L: {joints: [FrontLeg.L, FrontUpLeg.L, FrontLowLeg.L, FrontFoot.L]}
  feet: auto
mapping:
  - {source: head, target: head}
  - {source: torso, target: [tail], mode: delta}
  - {source: arms, target: arm_L}
timing: {mode: dtw}
solve: {levels: 6, tolerance: 0.01, root: locked}
output: raptor_sad.glb
"""


def assert_meets_the_numbers_or_names(report: dict, size: float, delta: tuple[str, ...] = ()) -> None:
    """Positions within 1%/3% of the RV or named in unreached; replace-mode RVs follow the source;
    held postures within 3°; ratios within 10%; rigid bones; feet no worse (1e-3 × size per second)."""
    unreached = {u["constraint"]: u for u in report["unreached"]}
    for g in report["groups"]:
        if g.get("position"):
            p, name = g["position"], f"{g['source']}->{g['target']} position"
            if not (p["mean_rel"] <= 0.01 and p["max_rel"] <= 0.03):
                assert name in unreached and unreached[name]["missed_by"] > 0, (name, p)
            if g["target"] not in delta:
                assert p["angle_correlation"] >= 0.9, (name, p["angle_correlation"])
            assert p["posture_shift_target_deg"] == pytest.approx(p["posture_shift_source_deg"], abs=3.0), name
        if g.get("amplitude"):
            a = g["amplitude"]
            assert a["achieved_ratio"] == pytest.approx(a["requested_ratio"], rel=0.10), a
    o = report["overall"]
    assert o["bone_length_error_rel"] <= 1e-6
    assert o["foot_sliding_after"] <= o["foot_sliding_before"] + 1e-3 * size


@pytest.fixture(scope="module")
def cmu_run(tmp_path_factory):
    """The CMU 131_01 walk (31 joints, 120 fps, ZYX, other names) restyled sad by ``stylegraft run``."""
    folder = tmp_path_factory.mktemp("cmu")
    shutil.copy(shared_path("cmu", "131_01.bvh"), folder / "131_01.bvh")
    for style in ("normal", "sad"):
        shutil.copy(bandai_clip(style), folder / f"walk_{style}.bvh")
    (folder / "cmu.yaml").write_text(CMU_PROJECT)
    before = sha(folder / "131_01.bvh")
    res = run_process("run", "cmu.yaml", "--json", "--no-preview", cwd=folder)  # relative paths, from its own folder
    assert res.returncode == 0, res.stderr
    assert sha(folder / "131_01.bvh") == before
    return folder, json.loads(res.stdout)


def test_cmu_target_meets_the_numbers(cmu_run):
    """``stylegraft run`` of a hand-written project onto the CMU clip meets the numbers (or names what it missed)."""
    folder, report = cmu_run
    out, src = load_motion(folder / "cmu_sad.bvh"), load_motion(folder / "131_01.bvh")
    assert_meets_the_numbers_or_names(report, src.skeleton.height())
    assert out.num_frames == src.num_frames == 994 and out.fps == pytest.approx(120.0, rel=1e-4)
    assert out.skeleton.rotation_orders == src.skeleton.rotation_orders  # ZYX channels kept
    head = next(g for g in report["groups"] if g["target"] == "head")["position"]
    assert head["posture_shift_target_deg"] == pytest.approx(8.0, abs=3.0)


@pytest.mark.xfail(strict=True, reason=(
    "CMU arm_R (RightCollar..RightWrist, RV 7.1 units vs arm_L 6.1) misses its positional target: "
    "mean 1.1%, max 7.6% of the RV (reported in unreached, missed by 0.33); still 6.8% with "
    "solve.priority: true and 7.6% with stiffness 2.0, so it is not the amplitude rows"))
def test_cmu_right_arm_is_reached(cmu_run):
    """The CMU right arm reaches its positional target within 1% mean and 3% max of its RV."""
    _, report = cmu_run
    p = next(g for g in report["groups"] if g["target"] == "arm_R")["position"]
    assert p["mean_rel"] <= 0.01 and p["max_rel"] <= 0.03


def test_cmu_jitter_is_at_most_one_and_a_half_times_the_input(cmu_run):
    """The restyled CMU clip shakes at most 1.5× as much as the input (mean jerk)."""
    _, report = cmu_run
    assert report["overall"]["jitter_ratio"] <= 1.5


def test_velociraptor_glb_target_meets_the_numbers(monkeypatch, capsys, tmp_path):
    """``stylegraft run`` of a hand-written project onto the velociraptor's Walk (.glb) meets the numbers."""
    shutil.copy(shared_path("creatures", "dinosaurs", "velociraptor.glb"), tmp_path / "velociraptor.glb")
    for style in ("normal", "sad"):
        shutil.copy(bandai_clip(style), tmp_path / f"walk_{style}.bvh")
    (tmp_path / "raptor.yaml").write_text(RAPTOR_PROJECT)
    before = sha(tmp_path / "velociraptor.glb")
    code, out, err = run_main(monkeypatch, capsys, "run", tmp_path / "raptor.yaml", "--json", "--no-preview")
    assert code == 0, err
    report = json.loads(out)
    size = load_motion(tmp_path / "velociraptor.glb", animation="Walk").skeleton.height()
    assert_meets_the_numbers_or_names(report, size, delta=("tail",))
    assert report["overall"]["jitter_ratio"] <= 1.5
    assert sha(tmp_path / "velociraptor.glb") == before
    from stylegraft.io.gltf import list_animations

    added = set(list_animations(tmp_path / "raptor_sad.glb")) - set(list_animations(tmp_path / "velociraptor.glb"))
    assert len(added) == 1
    styled = load_motion(tmp_path / "raptor_sad.glb", animation=added.pop())
    walk = load_motion(tmp_path / "velociraptor.glb", animation="Walk")
    assert styled.num_frames == walk.num_frames
