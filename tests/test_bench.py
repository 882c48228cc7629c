"""The benchmark harness: Table 1 cases as in the paper, the synthetic creature, the quick bench
as a smoke test (keys and errors within targets, never times), the scaling machinery."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from stylegraft import bench
from stylegraft.cli import app
from stylegraft.creatures import make_creature
from stylegraft.kinematics import forward
from stylegraft.transfer import build_problem, extract_style

PAPER_TABLE_1 = {  # joints, frames, GBPs, joints inside GBPs, minutes
    "dragon": (177, 1200, 3, 26, 30),
    "trex": (43, 1200, 3, 22, 5),
    "three-headed": (70, 900, 7, 16, 20),
    "snake": (53, 1000, 1, 9, 1),
    "human": (30, 900, 4, 16, 10),
}
KEYS = {"case", "joints", "frames", "groups", "group_joints", "seconds", "paper_seconds",
        "mean_error", "max_error", "speedup", "stages", "edit_loop"}


def _setup(case: bench.Case, frames: int | None = None):
    project = bench.case_project(case)
    neutral, styled = bench.source_clips(case.style)
    style = extract_style(neutral, styled, project.source.groups, project.timing,
                          project.solve.feature_smoothing_s)
    target = make_creature(case.creature, frames=frames)
    return build_problem(style, target, project.target, project.mapping, project.timing, project.solve)


def test_every_table_1_row_has_a_case():
    assert bench.case_names() == list(PAPER_TABLE_1)


@pytest.mark.parametrize("name", list(PAPER_TABLE_1))
def test_case_matches_the_paper_counts(name):
    case = bench.get_case(name)
    joints, frames, groups, group_joints, minutes = PAPER_TABLE_1[name]
    assert case.table1 == (joints, frames, groups, group_joints)
    assert case.paper_seconds == minutes * 60
    setup = _setup(case)
    sk = setup.target.motion.skeleton
    assert sk.num_joints == joints
    assert setup.target.motion.num_frames == frames
    assert len(setup.groups) == groups
    distinct = {int(j) for g in setup.groups.values() for j in g.joints}
    assert len(distinct) == group_joints
    assert setup.problem.constraints, "every case must constrain something"


def test_unknown_case_names_the_known_ones():
    from stylegraft.errors import StylegraftError

    with pytest.raises(StylegraftError, match="trex"):
        bench.get_case("t-rex")


@pytest.mark.parametrize("joints", [20, 50, 77, 200, 1000])
def test_synthetic_creature_has_exactly_the_joints_asked(joints):
    m = bench.synthetic_creature(joints, frames=90)
    sk = m.skeleton
    assert sk.num_joints == joints
    assert m.num_frames == 90
    assert np.all(sk.parents[1:] < np.arange(1, joints))
    _, pos_world = forward(m)
    assert np.isfinite(pos_world).all()
    # smooth: no joint turns more than 3 degrees between frames at 30 fps
    dot = np.abs(np.sum(m.rot_local[1:] * m.rot_local[:-1], axis=-1))
    assert np.degrees(2 * np.arccos(np.clip(dot, -1, 1))).max() < 3.0
    # the body stays above the ground and moves forward
    assert pos_world[..., 1].min() > 0
    assert pos_world[-1, 0, 2] > pos_world[0, 0, 2]


def test_synthetic_creature_is_periodic():
    m = bench.synthetic_creature(50, frames=73)  # period 1.2 s = 36 frames
    assert np.allclose(np.abs(np.sum(m.rot_local[36] * m.rot_local[0], -1)), 1.0)


def test_synthetic_creature_rejects_tiny_sizes():
    with pytest.raises(ValueError):
        bench.synthetic_layout(10)


@pytest.mark.parametrize("joints", [50, 200])
def test_synthetic_project_groups_cover_the_limbs(joints):
    project = bench.synthetic_project(joints)
    lay = bench.synthetic_layout(joints)
    assert len(project.target.groups) == 2 + 2 * lay["pairs"]
    m = bench.synthetic_creature(joints, frames=120)
    neutral, styled = bench.source_clips(bench.SYNTHETIC_STYLE)
    style = extract_style(neutral, styled, project.source.groups, project.timing, 0.05)
    setup = build_problem(style, m, project.target, project.mapping, project.timing, project.solve)
    assert len(setup.problem.constraints) == len(project.target.groups)
    assert setup.feet == []


# -- the quick bench, once, through the CLI ----------------------------------------------------
@pytest.fixture(scope="module")
def quick_rows():
    result = CliRunner().invoke(app, ["bench", "--quick", "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_quick_bench_has_every_case_and_key(quick_rows):
    assert [r["case"] for r in quick_rows] == list(PAPER_TABLE_1)
    for r in quick_rows:
        assert KEYS <= r.keys(), KEYS - r.keys()
        joints, frames, groups, group_joints, minutes = PAPER_TABLE_1[r["case"]]
        assert (r["joints"], r["frames"], r["groups"], r["group_joints"]) == (joints, frames, groups, group_joints)
        assert r["paper_seconds"] == minutes * 60
        assert r["repeats"] == 3
        assert set(r["stages"]) == {"extract", "constraints", "solve"}
        assert r["seconds"] > 0 and r["speedup"] == pytest.approx(r["paper_seconds"] / r["seconds"])


def test_quick_bench_errors_within_targets(quick_rows):
    misses = []
    for r in quick_rows:
        if r["mean_error"] > bench.ERROR_MEAN_TARGET:
            misses.append(f"{r['case']}: mean error {r['mean_error']:.2%} > {bench.ERROR_MEAN_TARGET:.0%} "
                          f"(by {r['mean_error'] - bench.ERROR_MEAN_TARGET:.2%})")
        if r["max_error"] > bench.ERROR_MAX_TARGET:
            misses.append(f"{r['case']}: max error {r['max_error']:.2%} > {bench.ERROR_MAX_TARGET:.0%} "
                          f"(by {r['max_error'] - bench.ERROR_MAX_TARGET:.2%})")
    assert not misses, "; ".join(misses)


def test_quick_bench_edit_loop_changes_the_result(quick_rows):
    trex = next(r for r in quick_rows if r["case"] == "trex")
    el = trex["edit_loop"]
    assert el["case"] == "trex" and el["group"] == "head" and el["joints_edited"] == 4
    assert el["seconds"] > 0 and el["ms"] == pytest.approx(1e3 * el["seconds"]) and el["cpu_ms"] > 0
    assert el["output_change_deg"] > 0.01  # the stiffness edit is not a no-op


def test_edit_loop_seconds_function():
    el = bench.edit_loop_seconds("snake", repeats=1)
    assert el["case"] == "snake" and el["repeats"] == 1 and el["seconds"] > 0


def test_markdown_has_one_line_per_row(quick_rows):
    md = bench.markdown(quick_rows)
    lines = md.splitlines()
    assert lines[1].startswith("|---")
    assert len([line for line in lines if line.startswith("| ")]) == len(quick_rows) + 1  # header + rows
    assert "30 min" in md and "< 1 min" in md


# -- the scaling machinery (one small point in a fresh process) -----------------------------------
def test_scaling_point_in_a_fresh_process():
    (row,) = bench.scaling_series(frames=(), joints=(50,), repeats=1)
    assert row["series"] == "joints" and row["joints"] == 50 and row["frames"] == bench.SYNTHETIC_FRAMES
    assert row["peak_rss_mb"] >= row["baseline_rss_mb"] > 0
    assert row["traced_peak_mb"] > 0 and set(row["traced_stage_peak_mb"]) == {"extract", "constraints", "solve"}
    assert row["cpu_seconds"] > 0 and set(row["cpu_stages"]) == {"extract", "constraints", "solve"}
    assert row["us_per_frame"] == pytest.approx(1e6 * row["seconds"] / row["frames"])
    assert {"case", "joints", "frames", "groups", "group_joints", "seconds", "mean_error", "max_error"} <= row.keys()


def test_machine_info():
    m = bench.machine_info()
    assert m["cores"] >= 1 and m["python"] and m["numpy"] == np.__version__
