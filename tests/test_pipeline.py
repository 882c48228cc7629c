"""The issue's "Done when" on every demo example, measured again from the written output files."""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stylegraft import metrics, pipeline, transfer
from stylegraft.constraints import SolveState
from stylegraft.demo import EXAMPLES, example_projects
from stylegraft.features import amplitude_feature
from stylegraft.groups import mean_direction, unit
from stylegraft.io import load_motion
from stylegraft.io.gltf import list_animations
from stylegraft.motion import Motion
from stylegraft.pipeline import RunResult
from stylegraft.solve import ancestor_matrix
from stylegraft.transfer import Character, Setup

NAMES = [e.name for e in EXAMPLES]


@dataclass
class Done:
    """One finished demo example: its project, the run, and input/output read back from disk."""

    name: str
    project: Any
    run: RunResult
    seconds: float
    target: Motion  # the target's neutral input, as loaded from its file
    output: Motion  # the stylized output, read back from the written file
    setup: Setup  # the built problem (deterministic: built again from the same inputs)
    setup_style: Any  # the style extracted from the project's source clips

    @property
    def report(self) -> dict[str, Any]:
        return self.run.report

    @cached_property
    def before(self) -> Character:
        return Character.of(self.target)

    @cached_property
    def after(self) -> Character:
        return Character.of(self.output)

    def links(self, with_position: bool = True):
        return [lk for lk in self.setup.links if (lk.position is not None) == with_position]


def read_output(project, run: RunResult) -> Motion:
    """The stylized clip from the written file (a .glb gets it as one new animation beside the old)."""
    out = run.outputs[0]
    if out.suffix.lower() != ".glb":
        return load_motion(out)
    added = set(list_animations(out)) - set(list_animations(project.resolve(project.target.motion)))
    assert len(added) == 1, added
    return load_motion(out, animation=added.pop())


def finish(name: str, project, mp: pytest.MonkeyPatch) -> Done:
    """Run one project through ``run_project``, keeping the style and problem it built."""
    seen: dict[str, Any] = {}

    def keep(key, fn):
        def wrapper(*args, **kwargs):
            seen[key] = fn(*args, **kwargs)
            return seen[key]
        return wrapper

    mp.setattr(pipeline, "extract_style", keep("style", transfer.extract_style))
    mp.setattr(pipeline, "build_problem", keep("setup", transfer.build_problem))
    t0 = time.perf_counter()
    run = pipeline.run_project(project, write=True)
    seconds = time.perf_counter() - t0
    target = load_motion(project.resolve(project.target.motion), animation=project.target.animation)
    return Done(name, project, run, seconds, target, read_output(project, run), seen["setup"], seen["style"])


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> dict[str, Done]:
    """Every demo example run once (bundled data only), keyed by name."""
    folder = tmp_path_factory.mktemp("demo")
    with pytest.MonkeyPatch.context() as mp:
        return {ex.name: finish(ex.name, project, mp) for ex, project in example_projects(folder)}


def xfail(reason: str):
    return pytest.mark.xfail(strict=True, reason=reason)


def per_example(**failing: str):
    """Parametrize over the demo examples, marking the named ones xfail(strict) with the measured value."""
    return pytest.mark.parametrize(
        "name", [pytest.param(n, marks=xfail(failing[n.replace("-", "_")])) if n.replace("-", "_") in failing
                 else n for n in NAMES])


# -- the whole demo ---------------------------------------------------------------------------------
def test_every_example_runs_and_writes_its_outputs(demo):
    """All seven examples of the paper finish, each writing its output and report (time: `stylegraft demo`)."""
    assert sorted(demo) == sorted(NAMES)
    for d in demo.values():
        assert all(p.exists() for p in d.run.outputs)
        assert d.run.outputs[1].name.endswith(".report.json")


@per_example()
def test_output_keeps_the_targets_own_timing(demo, name):
    """The output has the target's frames, fps and (locked or not) root translation: the paper's reverse process."""
    d = demo[name]
    assert d.output.num_frames == d.target.num_frames
    assert d.output.fps == pytest.approx(d.target.fps, rel=1e-6)
    assert np.allclose(d.output.root_pos, d.target.root_pos, atol=1e-6 * d.target.skeleton.height())
    assert d.output.skeleton.names == d.target.skeleton.names


@per_example()
def test_written_output_equals_the_solved_motion(demo, name):
    """Reading the output file back gives the solved rotations (the file is the result, not an approximation)."""
    d = demo[name]
    dots = np.abs(np.sum(d.output.rot_local * d.run.motion.rot_local, axis=-1))
    assert np.all(dots > 1 - 1e-9)


# -- positional constraints ----------------------------------------------------------------------
def output_state(d: Done) -> SolveState:
    out = d.after
    return SolveState(np.arange(d.output.num_frames), d.output.rot_local, out.rot_world, out.pos_world,
                      d.setup.problem.var_joints, ancestor_matrix(d.output.skeleton.parents))


@per_example()
def test_positional_error_is_within_1_and_3_percent_or_named(demo, name):
    """Every positional constraint, measured on the output file, has mean ≤ 1% and max ≤ 3% of its RV length, or is listed as unreached."""
    d = demo[name]
    state = output_state(d)
    unreached = {u["constraint"]: u for u in d.report["unreached"]}
    assert d.links(), "every demo example has a positional group"
    for lk in d.links():
        c = lk.position
        err = c.error(state)[c.active] / c.error_scale
        if err.mean() <= 0.01 and err.max() <= 0.03:
            continue
        assert c.name in unreached, f"{c.name}: mean {err.mean():.2%} max {err.max():.2%} but not reported"
        assert unreached[c.name]["missed_by"] > 0


@per_example()
def test_report_agrees_with_the_output_file(demo, name):
    """The report's per-group positional errors are the ones measured on the written output."""
    d = demo[name]
    state = output_state(d)
    by_target = {(g["source"], g["target"]): g for g in d.report["groups"]}
    rel = 1e-4 if d.run.outputs[0].suffix == ".glb" else 1e-6  # glTF stores float32
    for lk in d.links():
        err = lk.position.error(state)[lk.position.active]
        rep = by_target[(lk.source, lk.target)]["position"]
        assert rep["mean"] == pytest.approx(err.mean(), rel=rel, abs=1e-9)
        assert rep["max"] == pytest.approx(err.max(), rel=rel, abs=1e-9)


@per_example()
def test_unreached_constraints_are_never_silent(demo, name):
    """Every constraint of the problem over its tolerance on the output is in the report's unreached list."""
    d = demo[name]
    state = output_state(d)
    named = {u["constraint"] for u in d.report["unreached"]}
    for c in d.setup.problem.constraints:
        err = c.error(state)[c.active]
        if len(err) and (err.mean() > c.tol_mean or err.max() > c.tol_max):
            assert c.name in named, c.name


# -- amplitude -------------------------------------------------------------------------------------
def reextracted_ratios(d: Done) -> list[tuple[str, float, float]]:
    """(target group, requested ratio, ratio re-extracted from output vs input over the group's joints)."""
    sk = d.target.skeleton
    tgt = d.setup.target
    locked = set(sk.chain_to_root(tgt.root))
    out = []
    for lk in d.setup.links:
        if lk.requested_ratio is None:
            continue
        names = [n for n in d.project.target.groups[lk.target].joints if sk.index(n) not in locked]
        js = sk.indices(names)
        feat = amplitude_feature(names, d.target.rot_local[:, js], d.output.rot_local[:, js],
                                 tgt.rot_world[:, sk.parents[js]], tgt.rot_heading, d.target.fps,
                                 d.output.fps, 0.05, group=lk.target)
        out.append((lk.target, lk.requested_ratio, feat.ratio))
    return out


AMPLITUDE_EXAMPLES = [n for n in NAMES if any("amplitude" in g["features"] for g in
                                              next(e for e in EXAMPLES if e.name == n).source_groups.values())]
assert AMPLITUDE_EXAMPLES, "the demo has amplitude examples"


@pytest.mark.parametrize("name", AMPLITUDE_EXAMPLES)
def test_reported_amplitude_ratio_is_within_10_percent(demo, name):
    """The report's achieved amplitude ratio of every amplitude group is within 10% of the requested one."""
    amps = [g["amplitude"] for g in demo[name].report["groups"] if g.get("amplitude")]
    assert amps
    for a in amps:
        assert a["achieved_ratio"] == pytest.approx(a["requested_ratio"], rel=0.10), a


@pytest.mark.parametrize("name", AMPLITUDE_EXAMPLES)
def test_amplitude_ratio_re_extracted_from_the_output_matches_the_source(demo, name):
    """§4.4 run again on the output (target stylized vs target neutral, same target groups) recovers the source's ratio within 10%."""
    ratios = reextracted_ratios(demo[name])
    assert ratios
    for group, requested, got in ratios:
        assert got == pytest.approx(requested, rel=0.10), (group, requested, got)


# -- rigidity, smoothness, feet -----------------------------------------------------------------------
@per_example()
def test_bone_lengths_are_kept(demo, name):
    """Bone lengths of the output file equal the input's (relative error ≤ 1e-6)."""
    d = demo[name]
    err = metrics.bone_length_error(d.before.pos_world, d.after.pos_world,
                                    d.target.skeleton.parents)
    assert err <= 1e-6
    assert d.report["overall"]["bone_length_error_rel"] <= 1e-6


def jitter(d: Done) -> float:
    return metrics.jitter_ratio(d.after.pos_world, d.before.pos_world, d.target.fps)


@per_example()
def test_jitter_is_at_most_one_and_a_half_times_the_input(demo, name):
    """Mean jerk of the output is ≤ 1.5× that of the target's neutral input."""
    d = demo[name]
    assert jitter(d) == pytest.approx(d.report["overall"]["jitter_ratio"], rel=1e-6)
    assert jitter(d) <= 1.5


@per_example()
def test_foot_sliding_is_no_worse_than_the_input(demo, name):
    """Foot sliding during the target's contacts is no worse than the input's (tolerance 1e-3 × size per second)."""
    d = demo[name]
    o = d.report["overall"]
    assert o["foot_sliding_after"] <= o["foot_sliding_before"] + 1e-3 * d.target.skeleton.height()
    after = metrics.foot_sliding(d.after.pos_world, d.setup.feet, d.setup.contacts, d.target.fps)
    # abs: the written file's decimal precision, seen once the feet are held to ~1e-9 units/s
    assert after == pytest.approx(o["foot_sliding_after"], rel=1e-6, abs=1e-6 * d.target.skeleton.height())


@per_example()
def test_joints_outside_every_group_keep_their_motion(demo, name):
    """Joints outside the target groups' subtrees (and not the feet's legs) do not move in the world."""
    assert demo[name].report["overall"]["unconstrained_deviation_max_rel"] <= 1e-6


# -- the style carried over -----------------------------------------------------------------------
def angle_curve_correlation(d: Done, lk) -> float:
    rv_out = d.after.rv(lk.group.base, lk.group.lead)
    return metrics.correlation(metrics.rv_angle_from_start(rv_out), metrics.rv_angle_from_start(lk.source_rv_styled))


def posture_shifts(d: Done, lk) -> tuple[float, float]:
    """(source, target) held-posture shift in degrees: stylized vs neutral mean RV direction.

    The source's is measured on its clips (the style's mean stylized vs mean neutral direction),
    the target's on the output file against the target's input.
    """
    pos = d.setup_style.groups[lk.source].position
    src = metrics.angle_between_deg(pos.mean_styled, pos.mean_neutral)
    rv_out = d.after.rv(lk.group.base, lk.group.lead)
    rv_in = d.before.rv(lk.group.base, lk.group.lead)
    tgt = metrics.angle_between_deg(mean_direction(unit(rv_out)), mean_direction(unit(rv_in)))
    return src, tgt


def replace_links(d: Done):
    modes = {m.source: m.mode for m in d.project.mapping}
    return [lk for lk in d.links() if modes[lk.source] == "replace"]


def example(name: str):
    return next(e for e in EXAMPLES if e.name == name)


def has_replace_position(name: str) -> bool:
    ex = example(name)
    return any(m.get("mode", "replace") == "replace"
               and "position" in ex.source_groups[m["source"]].get("features", ["position"]) for m in ex.mapping)


REPLACE_EXAMPLES = [n for n in NAMES if has_replace_position(n)]


@pytest.mark.parametrize("name", REPLACE_EXAMPLES)
def test_replace_mode_rv_follows_the_source_rv(demo, name):
    """In replace mode the target RV's angle-from-start curve correlates ≥ 0.9 with the source RV's."""
    d = demo[name]
    links = replace_links(d)
    assert links
    reported = {(g["source"], g["target"]): g["position"]["angle_correlation"]
                for g in d.report["groups"] if g.get("position")}
    for lk in links:
        corr = angle_curve_correlation(d, lk)
        assert corr == pytest.approx(reported[(lk.source, lk.target)], abs=1e-6)
        assert corr >= 0.9, (lk.source, lk.target, corr)


@per_example()
def test_held_posture_moves_by_the_source_angle(demo, name):
    """The target RV's mean direction moves from its neutral by the source's stylized-vs-neutral angle, within 3°."""
    d = demo[name]
    for lk in d.links():
        src, tgt = posture_shifts(d, lk)
        assert tgt == pytest.approx(src, abs=3.0), (lk.source, lk.target, src, tgt)


@per_example()
def test_reported_source_posture_shift_is_the_source_clips_shift(demo, name):
    """The report's posture_shift_source_deg agrees within 3° with the source clips' own stylized-vs-neutral shift."""
    d = demo[name]
    reported = {(g["source"], g["target"]): g["position"] for g in d.report["groups"] if g.get("position")}
    for lk in d.links():
        src, tgt = posture_shifts(d, lk)
        rep = reported[(lk.source, lk.target)]
        assert rep["posture_shift_target_deg"] == pytest.approx(tgt, abs=1e-3)
        assert rep["posture_shift_source_deg"] == pytest.approx(src, abs=3.0), (lk.source, lk.target)


def test_three_heads_fed_by_one_source_head_do_not_move_identically(demo):
    """The proud three-headed creature's heads (phases 0, 0.25, 0.5 s) follow one source head at different times."""
    d = demo["proud-three-headed"]
    heads = {lk.target: lk for lk in d.links() if lk.target.startswith("head_")}
    out = d.after
    curves = {t: metrics.rv_angle_from_start(out.rv(lk.group.base, lk.group.lead)) for t, lk in heads.items()}
    assert metrics.correlation(curves["head_L"], curves["head_M"]) < 0.95
    assert metrics.correlation(curves["head_L"], curves["head_R"]) < 0.95
    shift = round(0.25 * d.target.fps)
    lag = metrics.correlation(curves["head_L"][shift:], curves["head_M"][:-shift])
    assert lag > 0.9  # head_M is head_L a quarter second later


# -- the spider -------------------------------------------------------------------------------------
def test_spider_keeps_its_root_translation(demo):
    """The spider's root (rotating under ``root: rotate``) keeps its translation exactly."""
    d = demo["sad-spider"]
    assert np.array_equal(d.output.root_pos, d.target.root_pos)
    assert np.allclose(d.after.pos_world[:, 0], d.before.pos_world[:, 0])


def spider_feet(d: Done) -> list[int]:
    sk = d.target.skeleton
    return [sk.index(f"Leg_{s}{i}_Foot") for s in "LR" for i in range(1, 5)]


def test_spider_detected_feet_stay_planted(demo):
    """The spider's detected feet stay within 1% of its size of where they were during their contacts."""
    d = demo["sad-spider"]
    before, after = d.before.pos_world, d.after.pos_world
    size = d.target.skeleton.height()
    for k, f in enumerate(d.setup.feet):
        c = d.setup.contacts[:, k]
        assert c.mean() > 0.3
        assert np.linalg.norm(after[c, f] - before[c, f], axis=-1).max() < 0.01 * size


def test_spider_keeps_all_eight_feet_planted(demo):
    """All eight spider feet stay planted: each slides < 1e-3 × size per second during its stance in the input."""
    from stylegraft.contacts import detect_contacts

    d = demo["sad-spider"]
    before, after = d.before.pos_world, d.after.pos_world
    feet = spider_feet(d)
    contacts = detect_contacts(before, feet, d.target.fps)
    for k, f in enumerate(feet):
        slide = metrics.foot_sliding(after, [f], contacts[:, k : k + 1], d.target.fps)
        assert slide < 1e-3 * d.target.skeleton.height(), (d.target.skeleton.names[f], slide)


def test_spider_head_takes_the_style(demo):
    """The spider's head RV takes the sad posture: its shift is at least half the source's (and correlates)."""
    d = demo["sad-spider"]
    (lk,) = d.links()
    src, tgt = posture_shifts(d, lk)
    assert src > 5.0 and tgt >= 0.5 * src
    assert angle_curve_correlation(d, lk) >= 0.9
    assert d.report["groups"][0]["position"]["max_rel"] <= 0.03


def test_spider_root_really_turns(demo):
    """``root: rotate`` lets the spider's root turn (the only way its head, hung on the root, can move)."""
    d = demo["sad-spider"]
    q_in, q_out = d.target.rot_local[:, 0], d.output.rot_local[:, 0]
    turned = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(q_in * q_out, axis=-1)), 0, 1)))
    assert turned.max() > 2.0


# -- meshes kept ------------------------------------------------------------------------------------
def glb_json(path: Path) -> dict[str, Any]:
    """The JSON chunk of a .glb (header: magic, version, length; then chunk length, type, data)."""
    import json
    import struct

    data = path.read_bytes()
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    length, kind = struct.unpack_from("<I4s", data, 12)
    assert magic == b"glTF" and kind == b"JSON"
    return json.loads(data[20 : 20 + length])


@pytest.mark.parametrize("name", [n for n in NAMES if next(e for e in EXAMPLES if e.name == n).output == "glb"])
def test_glb_outputs_keep_the_mesh_and_the_original_animations(demo, name):
    """A .glb target is written back with its meshes and skins and all its animations, plus the stylized one."""
    d = demo[name]
    src = glb_json(Path(d.project.resolve(d.project.target.motion)))
    out = glb_json(d.run.outputs[0])
    assert len(out["meshes"]) == len(src["meshes"]) > 0 and len(out["skins"]) == len(src["skins"]) > 0
    assert [a.get("name") for a in out["animations"][: len(src["animations"])]] == \
        [a.get("name") for a in src["animations"]]
    assert len(out["animations"]) == len(src["animations"]) + 1


def test_example_projects_are_written_as_yaml_beside_the_outputs(tmp_path):
    """example_projects writes each example's project YAML, which loads back into the same setup."""
    from stylegraft.project import load_project

    ((ex, project),) = example_projects(tmp_path, ["sad-fox"])
    again = load_project(tmp_path / f"{ex.name}.yaml")
    assert again.model_dump() == project.model_dump()


def test_paths_in_example_projects_resolve_from_their_folder(demo):
    """Every input path of an example project resolves to an existing file; outputs go beside the YAML."""
    for d in demo.values():
        assert d.project.missing_files() == []
        assert d.run.outputs[0].parent == Path(d.project.base_dir).resolve()
