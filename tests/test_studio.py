"""The studio: path confinement at the Python level, and the whole setup driven in headless
Chromium through Playwright (skipped with the reason when viser, playwright or chromium is missing).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from stylegraft import bench
from stylegraft.creatures import make_creature
from stylegraft.demo import bandai_clip
from stylegraft.groups import unit
from stylegraft.io import save_motion

viser = pytest.importorskip("viser", reason="viser is not installed (pip install viser)")

from stylegraft.pipeline import run_project, transfer_style
from stylegraft.project import load_project
from stylegraft.studio import Folder, PathRefused, Studio, serve

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
DOCS_IMAGE = Path(__file__).resolve().parents[1] / "docs" / "images" / "studio.png"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(cond: Callable[[], object], timeout: float = 20.0, what: str = "condition") -> object:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        value = cond()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.fixture
def project_dir(tmp_path: Path) -> Path:
    """A project folder: neutral + sad human, a 120-frame dragon, a broken BVH, a symlink out."""
    folder = tmp_path / "project"
    folder.mkdir()
    shutil.copy(bandai_clip("normal"), folder / "neutral.bvh")
    shutil.copy(bandai_clip("sad"), folder / "sad.bvh")
    save_motion(make_creature("dragon", frames=120), folder / "dragon.bvh")
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(bandai_clip("normal"), outside / "secret.bvh")
    (folder / "link.bvh").symlink_to(outside / "secret.bvh")
    return folder


@pytest.fixture
def studio(project_dir: Path) -> Iterator[Studio]:
    st = Studio(project_dir, port=_free_port())
    try:
        yield st
    finally:
        st.stop()


# -- Python level ----------------------------------------------------------------------------------
def test_folder_refuses_paths_out_of_it(project_dir: Path) -> None:
    """'..', an absolute path and a symlink out of the folder are refused; files inside are not."""
    folder = Folder(project_dir)
    assert folder.resolve("neutral.bvh") == (project_dir / "neutral.bvh").resolve()
    for bad, words in (("../outside/secret.bvh", "'..'"), (str(project_dir.parent / "outside" / "secret.bvh"),
                       "absolute"), ("link.bvh", "symlink"), ("sub/../../outside/secret.bvh", "'..'")):
        with pytest.raises(PathRefused, match=words):
            folder.resolve(bad)
    assert "link.bvh" not in folder.motion_files()
    assert {"neutral.bvh", "sad.bvh", "dragon.bvh"} <= set(folder.motion_files())


def test_studio_refuses_outside_files_and_keeps_running(studio: Studio, project_dir: Path) -> None:
    """A path out of the folder or a broken BVH becomes one error message; a good load still works."""
    act = studio._act
    act(studio.load_clips)("../outside/secret.bvh", "sad.bvh", "dragon.bvh")
    act(studio.load_clips)("link.bvh", "sad.bvh", "dragon.bvh")
    act(studio.load_clips)("broken.bvh", "sad.bvh", "dragon.bvh")
    assert "'..'" in studio.errors[0] and "symlink" in studio.errors[1]
    assert "broken.bvh" in studio.errors[2] and "OFFSET" in studio.errors[2]
    assert not studio.clips
    studio.load_clips("neutral.bvh", "sad.bvh", "dragon.bvh")
    assert set(studio.clips) == {"neutral", "styled", "target"}


def test_project_outside_the_folder_is_refused(project_dir: Path, tmp_path: Path) -> None:
    """A project file whose clips lie outside the folder is refused when opened."""
    (project_dir / "escape.yaml").write_text(
        "source: {neutral: ../outside/secret.bvh, styled: sad.bvh, groups: {h: {joints: [Neck, Head]}}}\n"
        "target: {motion: dragon.bvh, groups: {h: {joints: [Neck14, Head]}}}\n"
        "mapping: [{source: h, target: h}]\noutput: out.bvh\n")
    st = serve(project_dir / "escape.yaml", port=_free_port())
    try:
        assert st.errors and "outside the project folder" in st.errors[-1]
        assert not st.clips
    finally:
        st.stop()


def _map_human_head_to_dragon_head(studio: Studio) -> None:
    """Load the three clips, group the human's and the dragon's heads, map one onto the other."""
    studio.load_clips("neutral.bvh", "sad.bvh", "dragon.bvh")
    for j in ("Chest", "Neck", "Head"):
        studio.toggle_joint("source", j)
    studio.new_group("target", "head")
    for j in ("Neck8", "Neck11", "Neck14", "Head"):
        studio.toggle_joint("target", j)
    studio.map_groups("group1", "head")


def test_saved_project_matches_the_cli(studio: Studio, project_dir: Path) -> None:
    """Setup through the Python API, save, and `run_project` on the YAML writes the same BVH."""
    _map_human_head_to_dragon_head(studio)
    written = studio.save("api.yaml", output="api_out.bvh")
    assert [p.name for p in written] == ["api.yaml", "api_out.bvh", "api_out.report.json", "api.style.json"]
    cli = load_project(project_dir / "api.yaml")
    cli = cli.model_copy(update={"output": Path("cli_out.bvh")})
    run_project(cli)
    assert (project_dir / "cli_out.bvh").read_bytes() == (project_dir / "api_out.bvh").read_bytes()
    studio.open_project("api.yaml")  # and the saved file opens back into the same setup
    assert studio.project() == load_project(project_dir / "api.yaml")
    assert studio.draft.target_groups["head"].joints == ["Neck8", "Neck11", "Neck14", "Head"]


def test_mapping_posture_is_edited_saved_and_opened_again(studio: Studio, project_dir: Path) -> None:
    """The Mapping tab's *Posture* reaches the project (and the solve), and opens back from the file."""
    _map_human_head_to_dragon_head(studio)
    assert studio.project().mapping[0].posture == "clip"
    studio.gui_posture.value = "sampled"  # what the dropdown does in the page
    _wait(lambda: studio.project().mapping[0].posture == "sampled", what="the posture edit")
    studio.save("posture.yaml", output="posture_out.bvh")
    studio.open_project("posture.yaml")
    assert load_project(project_dir / "posture.yaml").mapping[0].posture == "sampled"
    assert studio.gui_posture.value == "sampled"


def _dragon_case_project(folder: Path) -> str:
    """The bench's sad-human-to-dragon setup (head, two wings) as a project file in ``folder``."""
    case = bench.get_case("dragon")
    data = {"source": {"neutral": "neutral.bvh", "styled": "sad.bvh", "groups": case.source_groups},
            "target": {"motion": "dragon.bvh", "groups": case.target_groups},
            "mapping": case.mapping, "timing": case.timing, "output": "dragon_out.bvh"}
    (folder / "dragon_case.yaml").write_text(json.dumps(data))  # JSON is YAML
    return "dragon_case.yaml"


@pytest.mark.parametrize("group", ["head", "wing_L"])
def test_live_resolve_after_a_stiffness_edit_equals_a_full_solve(studio: Studio, project_dir: Path,
                                                                 group: str) -> None:
    """With *Re-solve after edits* on, a target stiffness edit re-solves only the touched blocks
    and gives the full solve's motion."""
    studio.open_project(_dragon_case_project(project_dir))
    first = studio.solve(wait=True)
    assert first.error is None and not first.run.solved.partial
    studio.select_group("target", group)
    studio.gui_live.value = True
    joints = studio.draft.target_groups[group].joints
    t0 = time.perf_counter()
    studio.edit_group("target", stiffness={j: float(k) for j, k in zip(joints, np.linspace(4.0, 1.0, len(joints)))})
    assert studio.solved.done.wait(60) and studio.solved.count == 2 and studio.solved.error is None
    print(f"  {group} stiffness edit -> result: {time.perf_counter() - t0:.3f} s "
          f"(solve job {studio.solved.seconds:.3f} s)")
    run = studio.solved.run
    assert run.solved.partial
    full = transfer_style(studio._style_for(studio.project()), studio.clips["target"], studio.project())
    np.testing.assert_allclose(run.motion.rot_local, full.motion.rot_local, atol=1e-10)


# -- in the browser --------------------------------------------------------------------------------
@pytest.fixture
def page(studio: Studio):
    """A headless Chromium page on the studio (skips when playwright or chromium is missing)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")
    with sync_api.sync_playwright() as pw:
        profile = tempfile.mkdtemp(prefix="studio-chromium-")
        try:
            ctx = pw.chromium.launch_persistent_context(
                profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 1280, "height": 760})
        except Exception as exc:  # noqa: BLE001 - a browser that cannot start is an environment problem
            shutil.rmtree(profile, ignore_errors=True)
            pytest.skip(f"chromium did not start: {exc}")
        ctx.set_default_timeout(30_000)
        pg = ctx.new_page()
        pg.goto(studio.url)
        _wait(lambda: studio.server.get_clients(), 30, "the page to connect")
        pg.get_by_role("tab", name="Load").wait_for()
        close = pg.locator(".mantine-Notification-closeButton")
        with contextlib.suppress(sync_api.Error):  # the "software WebGL" notice may not appear
            close.first.click(timeout=5_000)
        try:
            yield pg
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


def _tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()


def _pick(page, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).click()
    page.get_by_role("option", name=option, exact=True).click()


def _input(page, label: str):
    """The input of a labelled row (viser's text inputs are not tied to their label by id)."""
    return page.locator(f"xpath=//label[normalize-space()='{label}']"
                        "/ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input").first


def _fill(page, studio: Studio, handle, label: str, text: str) -> None:
    _input(page, label).fill(text)
    _wait(lambda: handle.value == text, 10, f"{label} = {text!r}")


def _client(studio: Studio):
    return next(iter(studio.server.get_clients().values()))


def _screen_xy(page, studio: Studio, world: np.ndarray) -> tuple[float, float]:
    """Pixel of a world point in the page, from the client's reported camera (OpenCV frame)."""
    cam = _client(studio).camera
    rot = viser.transforms.SO3(np.asarray(cam.wxyz)).as_matrix()
    p = rot.T @ (np.asarray(world, float) - np.asarray(cam.position))
    # three.js's canvas, not a plot's; a loaded machine's software WebGL can stall the page
    box = page.locator("canvas[data-engine]").first.bounding_box(timeout=120_000)
    f = 0.5 * box["height"] / np.tan(cam.fov / 2)
    return box["x"] + box["width"] / 2 + f * p[0] / p[2], box["y"] + box["height"] / 2 + f * p[1] / p[2]


def _look_at(studio: Studio, where: np.ndarray, offset=(0.0, 0.35, 1.3)) -> None:
    client = _client(studio)
    where = np.asarray(where, float)
    with client.atomic():
        client.camera.position = tuple(where + np.asarray(offset))
        client.camera.look_at = tuple(where)
    try:
        _wait(lambda: np.allclose(client.camera.position, where + np.asarray(offset), atol=1e-2)
              and np.allclose(client.camera.look_at, where, atol=1e-2), 10, "the camera to move")
    except AssertionError:
        raise AssertionError(f"camera at {client.camera.position} looking at {client.camera.look_at}, "
                             f"asked {where + np.asarray(offset)} looking at {where}") from None
    time.sleep(0.4)


VIEWS = ((0.0, 0.35, 1.3), (1.3, 0.35, 0.0), (0.0, 1.3, 0.25), (-1.3, 0.35, 0.0), (0.0, 0.35, -1.3))


def _click_joint(page, studio: Studio, slot: str, joint: str) -> None:
    """Click a joint sphere in the 3D view and wait until the studio has toggled it.

    The camera looks at the joint from the front first; if another joint is in the way (the
    click toggled that one), that click is undone and the joint is clicked from the next side.
    """
    side = "source" if slot in ("neutral", "styled") else "target"
    node = studio.nodes[slot]
    j = node.view.motion.skeleton.index(joint)
    hit = []
    for offset in VIEWS:
        _look_at(studio, node.joint_position(j), offset)
        xy = _screen_xy(page, studio, node.joint_position(j))
        before = len(studio.notes)
        page.mouse.click(*xy)
        note = _wait(lambda n=before: studio.notes[n:], 10, f"a click on {joint}")[-1]  # type: ignore[index]
        if f" {joint} " in note and side in note:
            return
        hit.append(note)
        before = len(studio.notes)
        page.mouse.click(*xy)  # the same joint again: undo the wrong toggle
        _wait(lambda n=before: studio.notes[n:], 10, "the undo click")
    raise AssertionError(f"could not click {joint} on {slot}: {hit}")


def _shot(page, path: Path) -> None:
    """A screenshot as evidence; software WebGL on a loaded 2-core machine can take a while, and a
    picture that cannot be taken in two minutes is reported, not a failure of the studio."""
    try:
        page.screenshot(path=str(path), timeout=120_000)
    except Exception as exc:  # noqa: BLE001 - playwright's TimeoutError
        warnings.warn(f"screenshot {path.name} not taken: {exc}", stacklevel=2)


def test_studio_in_the_browser(studio: Studio, page, project_dir: Path, tmp_path: Path) -> None:
    """Load, group by clicking joints on both characters, map, solve, play, save; the saved YAML
    run by the pipeline writes the same output; broken and outside files show their error."""
    t0 = time.monotonic()

    def lap(what: str) -> None:
        print(f"  {time.monotonic() - t0:5.1f} s  {what}")

    shots = tmp_path / "screenshots"
    shots.mkdir()
    page.get_by_label("Play", exact=True).uncheck()
    _wait(lambda: not studio.playing, 10, "playback to pause")

    # a broken BVH and paths out of the folder: the error is shown, the page keeps working
    _tab(page, "Load")
    _fill(page, studio, studio.gui_clip["styled"], "Stylized file", "sad.bvh")
    _fill(page, studio, studio.gui_clip["target"], "Target file", "dragon.bvh")
    for bad, shown in (("broken.bvh", "the hierarchy ends"), ("../outside/secret.bvh", "uses '..'"),
                       ("link.bvh", "leads outside the project folder"),
                       (str(project_dir.parent / "outside" / "secret.bvh"), "is an absolute path")):
        _fill(page, studio, studio.gui_clip["neutral"], "Neutral file", bad)
        page.get_by_role("button", name="Load clips").click()
        page.get_by_text(shown).first.wait_for()
    assert not studio.clips
    _shot(page, shots / "broken.png")
    lap("broken and outside files refused")

    # pick the neutral clip from the folder listing, load the three clips
    _pick(page, "Folder file", "neutral.bvh")
    page.get_by_role("button", name="neutral", exact=True).click()
    _wait(lambda: studio.gui_clip["neutral"].value == "neutral.bvh", 10, "the picked file")
    page.get_by_role("button", name="Load clips").click()
    _wait(lambda: set(studio.clips) == {"neutral", "styled", "target"}, 30, "the clips to load")
    studio.seek(0.0)
    studio.frame_camera(_client(studio))
    time.sleep(1.0)
    _shot(page, shots / "three_characters.png")
    lap("three clips loaded")

    # a source group by clicking joints on the stylized source
    for joint in ("Chest", "Neck", "Head"):
        _click_joint(page, studio, "styled", joint)
    assert studio.draft.source_groups["group1"].joints == ["Chest", "Neck", "Head"]

    # a named target group, then its joints by clicking on the dragon
    _tab(page, "Groups")
    _pick(page, "Side", "target")
    _fill(page, studio, studio.gui_group_name, "New group name", "head")
    page.get_by_role("button", name="New group").click()
    _wait(lambda: "head" in studio.draft.target_groups, 10, "the new target group")
    for joint in ("Neck8", "Neck14", "Head"):
        _click_joint(page, studio, "target", joint)
    assert studio.draft.target_groups["head"].joints == ["Neck8", "Neck14", "Head"]
    lap("groups by clicking")
    # the GUI path adds a joint too (and removes it again)
    _pick(page, "Joint", "Neck12")
    page.get_by_role("button", name="Add/remove joint").click()
    _wait(lambda: "Neck12" in studio.draft.target_groups["head"].joints, 10, "Neck12 added")
    page.get_by_role("button", name="Add/remove joint").click()
    _wait(lambda: "Neck12" not in studio.draft.target_groups["head"].joints, 10, "Neck12 removed")

    # map the source group onto the target group: the target takes the source's colour
    _tab(page, "Mapping")
    _pick(page, "Source group", "group1")
    _pick(page, "Target group", "head")
    page.get_by_role("button", name="Map", exact=True).click()
    _wait(lambda: [(m.source, m.target) for m in studio.draft.mapping] == [("group1", ["head"])], 10, "the mapping")
    colours = studio.draft.colours()
    assert colours[("source", "group1")] == colours[("target", "head")]
    head = studio.clips["target"].skeleton.index("Head")
    _wait(lambda: tuple(studio.nodes["target"].colours[head]) == colours[("target", "head")], 10,
          "the target group to take the source group's colour")
    page.get_by_label("Show alignment", exact=True).check()
    _wait(lambda: studio.nodes["target"].goals, 20, "the aligned source RV")

    page.mouse.move(5, 700)  # no tooltip over the panel
    studio.frame_camera(_client(studio))
    time.sleep(1.0)
    _shot(page, shots / "groups.png")
    _tab(page, "Groups")
    _look_at(studio, studio.nodes["target"].joint_position(head), (0.9, 0.55, 1.1))
    _shot(page, shots / "grouped_dragon.png")
    if os.environ.get("STYLEGRAFT_DOCS_SCREENSHOT"):
        DOCS_IMAGE.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(shots / "grouped_dragon.png", DOCS_IMAGE)

    # solve in the background; the report's numbers appear in the page
    _tab(page, "Run")
    page.get_by_role("button", name="Solve").click()
    _wait(lambda: studio.solved.count == 1, 60, "the solve")
    assert studio.solved.error is None
    page.get_by_text("positional error mean").wait_for()
    assert "result" in studio.nodes
    lap("solved")

    # play the result
    frame0 = studio.nodes["result"].frame
    page.get_by_label("Play", exact=True).check()
    _wait(lambda: studio.nodes["result"].frame != frame0, 20, "the result to play")
    page.get_by_label("Play", exact=True).uncheck()
    _wait(lambda: not studio.playing, 10, "playback to pause")

    # save; the saved YAML run by the pipeline gives the same output
    _tab(page, "Save")
    _fill(page, studio, studio.gui_project_name, "Project file name", "studio.yaml")
    page.get_by_role("button", name="Save", exact=True).click()
    page.get_by_text("Saved:").wait_for()
    out = project_dir / "dragon_styled.bvh"
    assert (project_dir / "studio.yaml").is_file() and out.is_file()
    assert (project_dir / "studio.style.json").is_file()
    # a save outside the folder is refused in the page
    _fill(page, studio, studio.gui_project_name, "Project file name", "../escape.yaml")
    page.get_by_role("button", name="Save", exact=True).click()
    page.get_by_text("uses '..'").first.wait_for()
    assert not (project_dir.parent / "escape.yaml").exists()

    cli = load_project(project_dir / "studio.yaml").model_copy(update={"output": Path("cli.bvh")})
    run_project(cli)
    assert (project_dir / "cli.bvh").read_bytes() == out.read_bytes()
    print(f"browser test: {time.monotonic() - t0:.1f} s")


GIZMO_RING_RADIUS = 0.65  # drei's PivotControls draws its rotation arcs at 0.65 x the gizmo's scale


def test_dragging_the_alignment_gizmo_edits_the_rotation(studio: Studio, page) -> None:
    """Dragging the gizmo's rotation ring about its z axis by 30° in the page sets the mapping's
    Rotate correction to about (0, 0, 30) on release and moves the aligned source RV (the goal)."""
    page.get_by_label("Play", exact=True).uncheck()
    _wait(lambda: not studio.playing, 10, "playback to pause")
    studio._act(studio.open_project)(_dragon_case_project(studio.folder.root))
    studio.seek(0.0)
    # the checkbox is set from Python: the drag below is the browser interaction under test, and a
    # panel click right after a load can time out while software WebGL renders the dragon
    studio.gui_show_align.value = True
    studio._act(studio._recolour)()
    _wait(lambda: studio._gizmo is not None and studio.nodes["target"].goals, 30, "the gizmo")
    goal_before = studio.nodes["target"].goals[0][1].copy()
    gizmo = studio._gizmo
    centre = np.asarray(gizmo.position, float)
    assert np.allclose(gizmo.wxyz, (1.0, 0.0, 0.0, 0.0))  # no correction yet: the gizmo's z is the world's
    _look_at(studio, centre, (0.0, 0.0, 0.9))  # the z ring (in the x-y plane) faces the camera

    def ring(deg: float) -> tuple[float, float]:
        a = np.radians(deg)
        radius = GIZMO_RING_RADIUS * 0.25  # the studio's gizmo scale
        return _screen_xy(page, studio, centre + radius * np.array([np.cos(a), np.sin(a), 0.0]))

    page.mouse.move(*ring(45.0))
    time.sleep(0.3)
    page.mouse.down()
    for deg in np.linspace(47.0, 75.0, 15):  # along the arc, past its end: the angle follows the pointer
        page.mouse.move(*ring(float(deg)), steps=2)
        time.sleep(0.05)
    time.sleep(0.3)
    page.mouse.up()
    _wait(lambda: np.abs(studio.draft.mapping[0].rotate).max() > 0.5, 20, "the rotation to change")
    rotate = np.asarray(studio.draft.mapping[0].rotate)
    assert abs(rotate[2] - 30.0) < 5.0 and np.abs(rotate[:2]).max() < 2.0, rotate
    _wait(lambda: not np.allclose(studio.nodes["target"].goals[0][1], goal_before), 20, "the goal to move")
    turned = studio.nodes["target"].goals[0][1]
    angle = np.degrees(np.arccos(np.clip(np.sum(unit(turned) * unit(goal_before), -1), -1.0, 1.0)))
    assert 5.0 < np.median(angle) < 40.0, np.median(angle)  # the aligned RV turned with the correction
