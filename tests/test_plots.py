"""Joint-angle and RV-angle charts: their curves are the run's own numbers, drawn as SVG/PNG."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from stylegraft import metrics, plots
from stylegraft.creatures import make_creature
from stylegraft.demo import EXAMPLES, write_example_project
from stylegraft.errors import StylegraftError
from stylegraft.features import joint_angle
from stylegraft.io import save_motion
from stylegraft.pipeline import run_project
from stylegraft.project import load_project


@pytest.fixture(scope="module")
def project_file(tmp_path_factory):
    """The paper's proud three-headed creature on a short (150-frame) neutral walk, already run."""
    folder = tmp_path_factory.mktemp("proud")
    save_motion(make_creature("three-headed", frames=150), folder / "three-headed_neutral.bvh")
    path = write_example_project(next(e for e in EXAMPLES if e.name == "proud-three-headed"), folder)
    run_project(load_project(path))
    return path


@pytest.fixture(scope="module")
def run(project_file):
    return plots.project_run(load_project(project_file), project_file)


def test_reuses_current_outputs_without_solving(project_file, run):
    """A current output is read back: the report is the JSON file's, nothing is rewritten."""
    project = load_project(project_file)
    out = project.output_path()
    before = out.stat().st_mtime_ns
    assert plots.outputs_current(project, project_file)
    again = plots.project_run(project, project_file)
    assert out.stat().st_mtime_ns == before
    with open(project.report_path()) as fh:
        assert again.report == json.load(fh)
    assert run.setup is not None and run.style is not None


def test_stale_outputs_are_run_again(project_file, tmp_path):
    """Touching the project file makes its outputs stale."""
    project = load_project(project_file)
    os.utime(project_file, None)
    future = project.output_path().stat().st_mtime + 5
    os.utime(project_file, (future, future))
    assert not plots.outputs_current(project, project_file)
    os.utime(project_file, (future - 10, future - 10))


def test_joint_angle_chart_is_the_constraint_angle(run):
    """Neutral and stylized curves are features.joint_angle about the constraint's axis."""
    charts = plots.angle_charts(run)
    assert {c.key for c in charts} and all(c.kind == "joint_angle" for c in charts)
    links = [lk for lk in run.setup.links if lk.angles]
    assert len(charts) == len(links)
    for chart in charts:
        lk, c = next((lk, c) for lk in links for c in lk.angles if run.setup.target.motion.skeleton.names[c.joint] == chart.key)
        neutral = np.degrees(joint_angle(run.setup.target.motion.rot_local[:, c.joint], c.ref_rot, c.axis_local))
        styled = np.degrees(joint_angle(run.motion.rot_local[:, c.joint], c.ref_rot, c.axis_local))
        by_label = {s.label: s for s in chart.series}
        np.testing.assert_allclose(by_label["target neutral"].y, neutral)
        np.testing.assert_allclose(by_label["target stylized"].y, styled)
        np.testing.assert_allclose(by_label["requested"].y, np.degrees(c.target_rad))


def test_bands_are_the_source_ranges(run):
    """The stylized band is the neutral band scaled by the source group's amplitude ratio."""
    for chart in plots.angle_charts(run):
        lk = next(lk for lk in run.setup.links for c in lk.angles
                  if run.setup.target.motion.skeleton.names[c.joint] == chart.key)
        neutral, styled = chart.bands
        assert neutral.lo < neutral.hi and styled.lo < styled.hi
        ratio = (styled.hi - styled.lo) / (neutral.hi - neutral.lo)
        assert ratio == pytest.approx(run.style.groups[lk.source].amplitude.ratio, rel=1e-9)


def test_rv_chart_correlation_is_the_reports(run):
    """RV angle-from-start curves correlate exactly as the report's angle_correlation says."""
    charts = plots.rv_charts(run)
    groups = [g for g in run.report["groups"] if g.get("position")]
    assert len(charts) == len(groups)
    for chart, g in zip(charts, groups):
        by = {s.label: s for s in chart.series}
        r = metrics.correlation(np.radians(by["target stylized"].y), np.radians(by["source stylized"].y))
        assert r == pytest.approx(g["position"]["angle_correlation"], abs=1e-9)
        assert chart.key == f"{g['source']}->{g['target']}"


def test_chosen_joints_and_unknown_joint(run):
    """--joints plots any target joint; a misspelt one names the closest joints."""
    charts = plots.angle_charts(run, ["Spine2"])
    assert [c.key for c in charts] == ["Spine2"] and not charts[0].bands
    with pytest.raises(StylegraftError, match="Spine"):
        plots.angle_charts(run, ["Spnie2"])


def test_svg_and_png_files(run, tmp_path):
    """One polyline per series in valid SVG; a PNG grid with one cell per chart."""
    charts = plots.run_charts(run)
    svg = plots.write_plots(charts, tmp_path / "p.svg")
    root = ET.parse(svg).getroot()
    lines = root.findall(".//{http://www.w3.org/2000/svg}polyline")
    assert len(lines) == sum(len(c.series) for c in charts)
    png = plots.write_plots(charts, tmp_path / "p.png")
    with Image.open(png) as im:
        cells = (im.size[0] // (plots.WIDTH * 2)) * (im.size[1] // (plots.HEIGHT * 2))
        assert cells >= len(charts)
    with pytest.raises(StylegraftError, match=".svg, .png"):
        plots.write_plots(charts, tmp_path / "p.pdf")


def test_cli_plot(project_file, tmp_path):
    """`stylegraft plot PROJECT -o x.svg --joints ...`."""
    from typer.testing import CliRunner

    from stylegraft.cli import app

    out = tmp_path / "x.svg"
    res = CliRunner().invoke(app, ["plot", str(project_file), "-o", str(out), "--joints", "Spine2,Head_M"])
    assert res.exit_code == 0, res.output
    assert out.read_text().count('data-kind="joint_angle"') == 2
