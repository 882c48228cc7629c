"""The HTML report: self-contained, its numbers the JSON report's, its player alive in Chromium."""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import pytest

from stylegraft import html_report
from stylegraft.creatures import make_creature
from stylegraft.demo import EXAMPLES, write_example_project
from stylegraft.errors import StylegraftError
from stylegraft.io import save_motion
from stylegraft.pipeline import run_project
from stylegraft.project import load_project

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]
SMALL = html_report.PreviewOptions(fps=10.0, panel_size=(256, 192), player_fps=15.0)


@pytest.fixture(scope="module")
def previews(tmp_path_factory):
    """The proud three-headed example on a short walk, run with its previews."""
    folder = tmp_path_factory.mktemp("report")
    save_motion(make_creature("three-headed", frames=120), folder / "three-headed_neutral.bvh")
    path = write_example_project(next(e for e in EXAMPLES if e.name == "proud-three-headed"), folder)
    project = load_project(path)
    run = run_project(project, preview=SMALL)
    return project, run


def _json_report(project) -> dict:
    with open(project.report_path(), encoding="utf-8") as fh:
        return json.load(fh)


def _lookup(data, key: str):
    for part in key.split("."):
        data = data[int(part)] if isinstance(data, list) else data[part]
    return data


def _same(shown: str, value) -> bool:
    if isinstance(value, bool):
        return shown == ("true" if value else "false")
    if isinstance(value, float) and math.isnan(value):
        return math.isnan(float(shown))
    return float(shown) == value


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.numbers: list[tuple[str, str]] = []
        self.refs: list[tuple[str, str, str]] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        if "data-value" in a and "data-key" in a and tag == "td":
            self.numbers.append((a["data-key"], a["data-value"]))
        for name in ("src", "href", "srcset", "poster", "data", "action"):
            if name in a:
                self.refs.append((tag, name, a[name]))


def test_previews_written_beside_the_outputs(previews):
    """run_project(preview=...) writes <output>.mp4 and <report>.html and lists them."""
    project, run = previews
    video, page = html_report.preview_paths(project)
    assert video.parent == page.parent == project.output_path().parent
    assert video in run.outputs and page in run.outputs
    assert video.stat().st_size > 10_000 and page.stat().st_size > 10_000


def test_numbers_equal_the_json_report(previews):
    """Every data-value in the page is exactly the JSON report's value at its key path."""
    project, _ = previews
    p = _Collect()
    p.feed(html_report.preview_paths(project)[1].read_text(encoding="utf-8"))
    report = _json_report(project)
    assert len(p.numbers) > 30
    for key, shown in p.numbers:
        assert _same(shown, _lookup(report, key)), key
    shown_keys = {k for k, _ in p.numbers}
    assert {k for k, _ in html_report._leaves(report)} <= shown_keys  # every number appears


def test_page_is_self_contained(previews):
    """No external scripts, styles, images, fonts or links: nothing to fetch."""
    project, _ = previews
    text = html_report.preview_paths(project)[1].read_text(encoding="utf-8")
    p = _Collect()
    p.feed(text)
    assert p.refs == []
    assert "link" not in p.tags and "img" not in p.tags and "iframe" not in p.tags
    assert "@import" not in text and "url(" not in text
    for scheme in ("https://", "http://"):
        assert text.replace('xmlns="http://www.w3.org/2000/svg"', "").count(scheme) == 0


def test_report_needs_html_suffix(previews, tmp_path):
    """A report path without .html is refused with a clear error."""
    project, run = previews
    with pytest.raises(StylegraftError, match=".html"):
        html_report.write_report(project, run, tmp_path / "r.pdf")


def test_cli_report_reuses_the_run(previews, tmp_path):
    """`stylegraft report PROJECT -o x.html` on a current project does not solve again."""
    from typer.testing import CliRunner

    from stylegraft.cli import app

    project, _ = previews
    mtime = project.output_path().stat().st_mtime_ns
    out = tmp_path / "x.html"
    files = sorted(project.base_dir.glob("*.yaml"))
    res = CliRunner().invoke(app, ["report", str(files[0]), "-o", str(out), "--player-fps", "10"])
    assert res.exit_code == 0, res.output
    assert project.output_path().stat().st_mtime_ns == mtime
    assert 'id="player-canvas"' in out.read_text(encoding="utf-8")


def test_demo_writes_previews(tmp_path):
    """`run_demo(..., preview=True)` adds a video and a report for each example."""
    from stylegraft.pipeline import run_demo

    rows = run_demo(tmp_path, ["sad-fox"], preview=True)
    outs = [Path(p).name for p in rows[0]["outputs"]]
    assert "sad-fox.mp4" in outs and "sad-fox.report.html" in outs


# -- end to end in Chromium -------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser_page(previews):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
    project, _ = previews
    page_path = html_report.preview_paths(project)[1]
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            tempfile.mkdtemp(prefix="stylegraft-chromium-"), executable_path=CHROMIUM, headless=True,
            args=CHROMIUM_FLAGS, viewport={"width": 1280, "height": 900})
        page = ctx.new_page()
        log: dict[str, list] = {"errors": [], "requests": []}
        page.on("console", lambda m: m.type == "error" and log["errors"].append(m.text))
        page.on("pageerror", lambda exc: log["errors"].append(str(exc)))
        page.on("requestfailed", lambda r: log["errors"].append(f"failed {r.url}"))
        page.on("request", lambda r: log["requests"].append(r.url))
        page.goto(page_path.as_uri())
        page.wait_for_function("window.stylegraftPlayer && window.stylegraftPlayer.ready", timeout=30_000)
        yield page, log, project
        ctx.close()


def test_chromium_opens_it_without_errors(browser_page):
    """No console errors, no page errors, and no request but the file itself."""
    page, log, project = browser_page
    page.wait_for_timeout(300)
    assert log["errors"] == []
    assert log["requests"] == [html_report.preview_paths(project)[1].as_uri()]


def test_webgl_canvas_changes_as_the_player_runs(browser_page):
    """The player draws with WebGL; its canvas changes while playing and stops when paused."""
    page, log, _ = browser_page
    assert page.evaluate("window.stylegraftPlayer.webgl") is True
    canvas = page.locator("#player-canvas")
    assert page.evaluate("document.getElementById('player-canvas').getContext('webgl') !== null")

    def pixels() -> str:  # the WebGL drawing buffer (kept: preserveDrawingBuffer)
        return page.evaluate("document.getElementById('player-canvas').toDataURL('image/png')")

    t0 = page.evaluate("window.stylegraftPlayer.state.t")
    a = pixels()
    page.wait_for_timeout(700)
    b = pixels()
    t1 = page.evaluate("window.stylegraftPlayer.state.t")
    assert t1 > t0 and a != b
    assert len(canvas.screenshot()) > 5_000  # and it is on screen
    page.click("#player-play")
    assert page.evaluate("window.stylegraftPlayer.state.playing") is False
    page.wait_for_timeout(100)
    c = pixels()
    page.wait_for_timeout(400)
    assert pixels() == c  # paused: nothing moves
    page.evaluate("window.stylegraftPlayer.seek(0.5)")
    assert pixels() != c  # scrubbing redraws
    page.fill("#player-scrub", "1.0")
    assert page.evaluate("window.stylegraftPlayer.state.t") == pytest.approx(1.0, abs=0.07)
    box = canvas.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2, steps=4)
    page.mouse.up()
    assert page.evaluate("window.stylegraftPlayer.state.az") != pytest.approx(-math.pi / 2)
    assert log["errors"] == []


def test_browser_numbers_equal_the_json_report(browser_page):
    """Numbers read from the rendered DOM equal the JSON report on disk."""
    page, _, project = browser_page
    pairs = page.evaluate("[...document.querySelectorAll('td[data-key]')].map(e => [e.dataset.key, e.dataset.value, e.textContent])")
    report = _json_report(project)
    assert len(pairs) > 30
    for key, value, text in pairs:
        assert _same(value, _lookup(report, key)), key
        assert text.strip()
    embedded = page.evaluate("JSON.parse(document.getElementById('report-json').textContent)")
    assert embedded == report
