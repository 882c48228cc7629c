"""``stylegraft batch``: a manifest's cross product on a real Dask LocalCluster (2 worker processes
over loopback), checked job by job against ``stylegraft transfer`` run alone; resume after a kill.

Inputs: the bundled Bandai walks as styles (one saved style file, two source pairs extracted by
the batch, one taken from a project), short generated dragon and snake clips, a truncated snake
clip and a character whose group names a joint the snake does not have.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from stylegraft.batch import STATE_DIR, BatchError, load_manifest, plan_batch, run_batch
from stylegraft.cli import app
from stylegraft.creatures import make_creature
from stylegraft.demo import EXAMPLES, bandai_clip
from stylegraft.errors import ProjectError
from stylegraft.io import load_motion, save_motion

EX = {e.name: e for e in EXAMPLES}
DRAGON, SNAKE = EX["sad-dragon"], EX["tired-snake"]
FRAMES = {"dragon": (40, 70, 100), "snake": (40, 55, 70, 85, 100, 115)}  # dragon jobs cost 3x
STYLES = ("sad", "angry", "proud", "tired")
GOOD_CHARACTERS = ("dragon", "snake")
runner = CliRunner()


def _dump(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _cli(*args: str) -> None:
    res = runner.invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, res.output


def _source(style: str) -> dict:
    return {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(style)),
            "groups": DRAGON.source_groups}


def _mapping_project(path: Path, clip: str, ex, style: str = "styles/sad.json") -> Path:
    return _dump(path, {"style": style, "target": {"motion": clip, "groups": ex.target_groups},
                        "mapping": ex.mapping, "timing": {"mode": "cycle"}, "output": "unused.bvh"})


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A folder with clips, styles, project files and the batch manifest (44 jobs, 8 bad)."""
    root = tmp_path_factory.mktemp("batch")
    (root / "clips").mkdir()
    for name, frames in FRAMES.items():
        for n in frames:
            save_motion(make_creature(name, frames=n), root / "clips" / f"{name}_{n}.bvh")
    text = (root / "clips" / "snake_40.bvh").read_text()
    (root / "clips" / "snake_broken.bvh").write_text(text[: len(text) // 2])  # cut mid-frame
    # the reference styles, each extracted alone with `stylegraft extract`
    (root / "ref").mkdir()
    for style in STYLES:
        _dump(root / f"{style}.yaml", {"source": _source(style),
                                       "target": {"motion": "clips/snake_40.bvh", "groups": SNAKE.target_groups},
                                       "mapping": SNAKE.mapping, "timing": {"mode": "cycle"},
                                       "output": f"{style}_snake.bvh"})
        _cli("extract", root / f"{style}.yaml", "-o", root / "ref" / f"{style}.json")
    (root / "styles").mkdir()
    (root / "styles" / "sad.json").write_bytes((root / "ref" / "sad.json").read_bytes())
    # the mappings, as project files for `stylegraft transfer --mapping`
    _mapping_project(root / "dragon.yaml", "clips/dragon_40.bvh", DRAGON)
    _mapping_project(root / "snake.yaml", "clips/snake_40.bvh", SNAKE)
    _dump(root / "batch.yaml", {
        "styles": {"sad": "styles/sad.json", "angry": {"source": _source("angry")},
                   "proud": {"source": _source("proud")}, "tired": {"project": "tired.yaml"}},
        "characters": {
            "dragon": {"clips": ["clips/dragon_*.bvh"], "project": "dragon.yaml"},
            "snake": {"clips": "clips/snake_*.bvh", "groups": SNAKE.target_groups, "mapping": SNAKE.mapping,
                      "timing": {"mode": "cycle"}},
            "snake-typo": {"clips": ["clips/snake_40.bvh"],
                           "groups": {"body": {"joints": ["Spine01", "Spine99"]}},
                           "mapping": [{"source": "torso", "target": "body", "mode": "delta"}]},
        },
        "output": {"dir": "out", "layout": "{character}/{target_stem}_{style}.bvh"},
    })
    return root


def _good_jobs(root: Path) -> list[tuple[str, str, Path]]:
    return [(style, ch, root / "clips" / f"{ch}_{n}.bvh")
            for ch in GOOD_CHARACTERS for n in FRAMES[ch] for style in STYLES]


@pytest.fixture(scope="module")
def cluster():
    """One real Dask LocalCluster for the module: 2 worker processes over loopback."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as c:
        yield c.scheduler_address


@pytest.fixture(scope="module")
def reference(inputs: Path) -> dict[str, Path]:
    """Each good job done alone by `stylegraft transfer`: relative output path -> file."""
    refs = {}
    for style, ch, clip in _good_jobs(inputs):
        rel = f"{ch}/{clip.stem}_{style}.bvh"
        out = inputs / "ref" / rel
        _cli("transfer", inputs / "ref" / f"{style}.json", clip, "--mapping", inputs / f"{ch}.yaml",
             "-o", out, "--quiet")
        refs[rel] = out
    return refs


def _same_motion(a: Path, b: Path) -> bool:
    if a.read_bytes() == b.read_bytes():
        return True
    ma, mb = load_motion(a), load_motion(b)
    return (ma.skeleton.names == mb.skeleton.names and ma.num_frames == mb.num_frames
            and np.allclose(ma.rot_local, mb.rot_local, rtol=0, atol=1e-9)
            and np.allclose(ma.root_pos, mb.root_pos, rtol=0, atol=1e-9))


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


def _expected_files(refs: dict[str, Path]) -> set[str]:
    out = set(refs) | {r[:-4] + ".report.json" for r in refs} | {"batch-report.json"}
    out |= {f"{STATE_DIR}/state.json"} | {f"{STATE_DIR}/styles/{s}.json" for s in ("angry", "proud", "tired")}
    return out | {f"{STATE_DIR}/characters/{c}.yaml" for c in ("dragon", "snake", "snake-typo")}


def test_batch_equals_single_transfers_and_reruns_nothing(inputs, reference, cluster):
    """44 jobs on 2 local workers: good outputs equal `stylegraft transfer`, bad jobs are
    reported, and a second run does no work."""
    result = run_batch(inputs / "batch.yaml", scheduler=cluster)
    out = inputs / "out"
    assert result.workers == 2 and result.scheduler == cluster
    assert result.counts == {"total": 44, "ran": 44, "done": 36, "skipped": 0, "failed": 8}
    assert result.extracted == ["angry", "proud", "tired"]  # each source pair once, not per job
    for rel, ref in reference.items():
        assert _same_motion(out / rel, ref), rel
    failed = {(j.character, Path(j.target).name, j.style): j.error for j in result.failed}
    assert len(failed) == 8
    for style in STYLES:
        broken = failed[("snake", "snake_broken.bvh", style)]
        assert "snake_broken.bvh:" in broken and "frame" in broken and "\n" not in broken
        assert "'Spine99'" in failed[("snake-typo", "snake_40.bvh", style)]
    report = json.loads((out / "batch-report.json").read_text())
    assert report["counts"]["failed"] == 8 and len(report["jobs"]) == 44
    done = [j for j in report["jobs"] if j["status"] == "done"]
    assert all(np.isfinite(j["quality"]["positional_error_mean_rel"]) for j in done)
    assert _files(out) == _expected_files(reference)

    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*.bvh")}
    again = run_batch(inputs / "batch.yaml", workers=2)  # would start a cluster if work were left
    assert again.counts == {"total": 44, "ran": 0, "done": 0, "skipped": 36, "failed": 8}
    assert again.workers == 0 and again.extracted == []  # no cluster, no extraction
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.bvh")} == mtimes
    skipped = [j for j in again.jobs if j.status == "skipped"]
    assert all(j.quality is not None for j in skipped)  # quality numbers kept from the run


def _recorded_done(out: Path) -> int:
    """Jobs the batch's state file records as done (0 while it is not written yet)."""
    try:
        state = json.loads((out / STATE_DIR / "state.json").read_text())
    except (OSError, ValueError):
        return 0
    return sum(1 for e in state.get("jobs", {}).values() if e.get("status") == "done")


def test_killed_batch_resumes_without_partial_or_duplicate_outputs(inputs, reference, cluster, tmp_path):
    """SIGKILL the whole `stylegraft batch` process group (client and its own LocalCluster of
    2 workers) mid-way; a re-run completes the batch."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "stylegraft.cli", "batch", str(inputs / "batch.yaml"), "-o", str(out),
           "--workers", "2", "--quiet"]
    log = (tmp_path / "stderr.txt").open("wb")
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=log)
    deadline = time.monotonic() + 90
    try:  # kill once some jobs are done *and recorded* (the state is saved at most every 0.5 s)
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list(out.glob("*/*.bvh"))) >= 6 and _recorded_done(out) >= 1:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        log.close()
    assert proc.returncode == -signal.SIGKILL, (tmp_path / "stderr.txt").read_text()
    before = {str(p.relative_to(out)) for p in out.glob("*/*.bvh")}
    assert 6 <= len(before) < 36, "the batch was not killed mid-way"
    for rel in before:  # whatever is at an output path is complete
        assert _same_motion(out / rel, reference[rel]), rel

    result = run_batch(inputs / "batch.yaml", output_dir=out, scheduler=cluster)
    c = result.counts
    assert c["done"] + c["skipped"] == 36 and c["failed"] == 8 and c["skipped"] >= 1
    assert c["ran"] < 44  # jobs recorded before the kill were not run again
    for rel, ref in reference.items():
        assert _same_motion(out / rel, ref), rel
    assert _files(out) == _expected_files(reference)  # no .part leftovers, nothing twice


def test_changed_input_reruns_only_its_jobs(inputs, cluster, tmp_path):
    """After one clip changes, only that clip's jobs run again."""
    (tmp_path / "clips").mkdir()
    for n in (60, 90):
        save_motion(make_creature("snake", frames=n), tmp_path / "clips" / f"s{n}.bvh")
    _dump(tmp_path / "m.yaml", {
        "styles": {"sad": str(inputs / "styles" / "sad.json"), "tired": {"project": str(inputs / "tired.yaml")}},
        "characters": {"snake": {"clips": ["clips/*.bvh"], "project": str(inputs / "snake.yaml")}},
    })
    first = run_batch(tmp_path / "m.yaml", scheduler=cluster)
    assert first.counts["done"] == 4 and (tmp_path / "batch-output" / "snake" / "s60_sad.bvh").is_file()
    save_motion(make_creature("snake", frames=75), tmp_path / "clips" / "s60.bvh")  # edited clip
    second = run_batch(tmp_path / "m.yaml", scheduler=cluster)
    assert second.counts == {"total": 4, "ran": 2, "done": 2, "skipped": 2, "failed": 0}
    assert {Path(j.target).name for j in second.jobs if j.ran} == {"s60.bvh"}
    assert load_motion(tmp_path / "batch-output" / "snake" / "s60_tired.bvh").num_frames == 75


def test_local_workers_start_with_stylegraft_imported_and_one_thread(monkeypatch):
    """Local workers are forked with stylegraft already imported and one BLAS/OpenMP thread."""
    from stylegraft.batch import _Cluster

    threads = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
    for k in threads:
        monkeypatch.delenv(k, raising=False)
    cluster = _Cluster(None, 1)
    try:
        info = cluster.client.run(lambda: ("stylegraft.pipeline" in sys.modules,
                                           [os.environ.get(k) for k in threads]))
    finally:
        cluster.close()
    assert list(info.values()) == [(True, ["1", "1", "1"])]


def test_unreachable_scheduler_is_one_clear_error(inputs, tmp_path, monkeypatch):
    """A scheduler nobody listens on is a BatchError naming the address."""
    monkeypatch.setattr("stylegraft.batch.CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(BatchError, match="tcp://127.0.0.1:9"):
        run_batch(inputs / "batch.yaml", output_dir=tmp_path, scheduler="tcp://127.0.0.1:9")


def test_manifest_problems_are_listed_with_key_paths(tmp_path):
    """Typos, missing keys and bad layouts are reported together, each with its key path."""
    _dump(tmp_path / "bad.yaml", {
        "styles": {"sad": {"file": "sad.json", "feature_smoothing_s": 0.1}, "bad name": "x.json"},
        "characters": {"dragon": {"clips": ["a.bvh"], "grups": {}},
                       "snake": {"clips": ["b.txt"]},
                       "fox": {"clips": ["f.glb"], "groups": {"g": {"joints": ["A"]}}}},
        "output": {"layout": "{target}_{style}.bvh"},
    })
    with pytest.raises(ProjectError) as info:
        load_manifest(tmp_path / "bad.yaml")
    msg = str(info.value)
    for needle in ("styles.sad: feature_smoothing_s: only for a style given by `source`",
                   "styles.bad name (the name): name 'bad name' may only hold",
                   "characters.dragon.grups: key 'grups'", "did you mean 'groups'",
                   "characters.snake.clips: 'b.txt' is not a motion file",
                   "characters.fox: missing mapping", "output.layout: unknown field {target}"):
        assert needle in msg, (needle, msg)


def test_plan_checks_files_and_output_clashes(inputs, tmp_path):
    """Globs that match nothing, missing style files and outputs two jobs share are plan errors."""
    _dump(tmp_path / "m.yaml", {
        "styles": {"sad": str(inputs / "styles" / "sad.json"), "gone": "missing.json"},
        "characters": {"dragon": {"clips": [str(inputs / "clips" / "dragon_4*.bvh"), "nothing/*.bvh"],
                                  "project": str(inputs / "dragon.yaml")}},
        "output": {"layout": "{style}.bvh"},
    })
    with pytest.raises(ProjectError) as info:
        plan_batch(load_manifest(tmp_path / "m.yaml"), name="m.yaml")
    msg = str(info.value)
    assert "styles.gone.file: no such style file" in msg
    assert "characters.dragon.clips[1]: 'nothing/*.bvh' matches no" in msg
    _dump(tmp_path / "m2.yaml", {
        "styles": {"sad": str(inputs / "styles" / "sad.json")},
        "characters": {"dragon": {"clips": [str(inputs / "clips" / "dragon_*.bvh")],
                                  "project": str(inputs / "dragon.yaml")}},
        "output": {"layout": "{style}.bvh"},
    })
    with pytest.raises(ProjectError, match="several jobs would write the same file"):
        plan_batch(load_manifest(tmp_path / "m2.yaml"))


def test_plan_is_the_cross_product(inputs):
    """Styles × clips per character, with the layout's paths and a `stylegraft transfer` command."""
    plan = plan_batch(load_manifest(inputs / "batch.yaml"))
    assert len(plan.jobs) == 4 * (3 + 7 + 1)
    job = next(j for j in plan.jobs if j.character == "dragon" and j.style == "angry"
               and j.target.name == "dragon_70.bvh")
    assert job.output == inputs / "out" / "dragon" / "dragon_70_angry.bvh"
    assert plan.command(job)[:2] == ["stylegraft", "transfer"] and "--mapping" in plan.command(job)


def test_cli_batch_prints_table_or_json_and_exits_1_on_failures(inputs, cluster):
    """`stylegraft batch`: a summary table (or --json), and exit code 1 when any job failed."""
    res = runner.invoke(app, ["batch", str(inputs / "batch.yaml"), "--scheduler", cluster, "--json"])
    assert res.exit_code == 1, res.output
    summary = json.loads(res.stdout)
    assert summary["counts"]["total"] == 44 and summary["counts"]["failed"] == 8
    assert all(j["command"][:2] == ["stylegraft", "transfer"] for j in summary["jobs"])
    res = runner.invoke(app, ["batch", str(inputs / "batch.yaml"), "--scheduler", cluster])
    assert res.exit_code == 1 and "44 jobs: " in res.stdout and "up to date" in res.stdout
    res = runner.invoke(app, ["batch", str(inputs / "batch.yaml"), "--scheduler", cluster, "--quiet"])
    assert res.exit_code == 1 and res.stdout == ""
