"""The foundation commands end to end: inspect, convert, creature (issue 2)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import shared_bvh_files
from typer.testing import CliRunner

from stylegraft.cli import app
from stylegraft.io import load_motion
from stylegraft.kinematics import forward

CLI = [sys.executable, "-m", "stylegraft.cli"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """The real console entry point in a subprocess (for exit codes and stderr)."""
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300)


def invoke(*args: str):
    """The CLI in-process (fast); raises on a non-zero exit."""
    res = CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res


def declared(path) -> dict:
    """What a BVH file declares, counted from its text independently of our reader."""
    text = path.read_text(errors="replace")
    return {
        "joints": len(re.findall(r"^\s*(ROOT|JOINT)\s", text, flags=re.MULTILINE)),
        "end_sites": len(re.findall(r"^\s*End\s+Site", text, flags=re.MULTILINE)),
        "frames": int(re.search(r"Frames:\s*(\d+)", text).group(1)),
        "fps": 1.0 / float(re.search(r"Frame Time:\s*([0-9.eE+-]+)", text).group(1)),
    }


@pytest.mark.parametrize("path", shared_bvh_files(), ids=lambda p: p.name)
def test_inspect_json_reports_what_the_file_declares(path):
    """inspect --json gives the joint count, end sites, frames and fps the BVH declares."""
    info = json.loads(invoke("inspect", path, "--json").stdout)
    want = declared(path)
    assert info["joints"] == want["joints"]
    assert info["end_sites"] == want["end_sites"]
    assert info["frames"] == want["frames"]
    assert info["fps"] == pytest.approx(want["fps"], rel=1e-6)
    assert info["limb_chains"], "every skeleton here has limbs"


@pytest.mark.parametrize("name,joints", [("dragon", 177), ("trex", 43), ("three-headed", 70),
                                         ("snake", 53), ("human", 30)])
def test_creature_command_writes_the_paper_joint_count(tmp_path, name, joints):
    """`stylegraft creature NAME -o FILE` writes a BVH whose inspect confirms Table 1's joints."""
    out = tmp_path / f"{name}.bvh"
    invoke("creature", name, "-o", out, "--frames", "60")
    info = json.loads(invoke("inspect", out, "--json").stdout)
    assert info["joints"] == joints and info["frames"] == 60 and info["fps"] == pytest.approx(30)


def test_spider_is_all_root(tmp_path):
    """The spider's legs and head hang directly on its root (the paper's failure case)."""
    out = tmp_path / "spider.glb"
    invoke("creature", "spider", "-o", out, "--frames", "30")
    info = json.loads(invoke("inspect", out, "--json").stdout)
    assert info["parents"].count(info["parents"][1]) >= 9


def test_convert_bvh_to_glb_and_back_keeps_world_positions(tmp_path, bandai):
    """BVH -> glb -> BVH keeps every joint's world position (1e-4 of the height)."""
    src = bandai("walk", "sad")
    glb, back = tmp_path / "walk.glb", tmp_path / "back.bvh"
    first = invoke("convert", src, glb)
    assert "note:" in first.output and "glTF has no BVH channel layout" in first.output  # says what is lost
    invoke("convert", glb, back)
    a, b = load_motion(src), load_motion(back)
    pa, pb = forward(a)[1], forward(b)[1]
    idx = [b.skeleton.index(n) for n in a.skeleton.names]
    assert np.abs(pa - pb[:, idx]).max() <= 1e-4 * a.skeleton.height()


@pytest.mark.parametrize("content", ["", "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n"])
def test_broken_file_is_one_line_error(tmp_path, content):
    """A broken BVH gives one line on stderr naming the file, exit code 2, no traceback."""
    bad = tmp_path / "bad.bvh"
    bad.write_text(content)
    res = run_cli("inspect", bad)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "bad.bvh" in res.stderr
    assert len(res.stderr.strip().splitlines()) <= 2  # rich may wrap one long line


def test_unknown_creature_suggests(tmp_path):
    """A misspelt creature name is a clear error with the close name suggested."""
    res = run_cli("creature", "dragn", "-o", tmp_path / "x.bvh")
    assert res.returncode == 2 and "dragon" in res.stderr and "Traceback" not in res.stderr
