"""The studio draws a glTF character as its skinned mesh, in headless Chromium (skipped with the
reason when viser, playwright or chromium is missing, as in ``tests/test_studio.py``)."""

from __future__ import annotations

import io
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from test_gltf_mesh import skin

viser = pytest.importorskip("viser", reason="viser is not installed (pip install viser)")

from test_studio import (  # noqa: F401 - page and studio are fixtures, requested by name
    _click_joint,
    _client,
    _fill,
    _look_at,
    _tab,
    _wait,
    page,
    studio,
)

from stylegraft import kinematics
from stylegraft.demo import bandai_clip
from stylegraft.groups import body_root
from stylegraft.io.gltf import SkinnedMesh, read_gltf, read_skinned_mesh
from stylegraft.studio import Studio
from stylegraft.studio.scene import ClipView, SkinPose

FOX = Path(__file__).resolve().parents[1] / "src" / "stylegraft" / "data" / "creatures" / "Fox.glb"


@pytest.fixture
def project_dir(tmp_path: Path) -> Path:
    """A project folder: the neutral and sad human clips and the bundled Fox as the target."""
    folder = tmp_path / "project"
    folder.mkdir()
    shutil.copy(bandai_clip("normal"), folder / "neutral.bvh")
    shutil.copy(bandai_clip("sad"), folder / "sad.bvh")
    shutil.copy(FOX, folder / "Fox.glb")
    return folder


@pytest.mark.parametrize("name", ["Fox.glb", "t-rex.glb"])
@pytest.mark.parametrize("in_place", [True, False])
def test_skin_pose_follows_the_bone_drawing(name: str, in_place: bool) -> None:
    """The mesh's bones sit on the drawn joints, and skinning with them in display space is the
    file's skinned mesh put through the same display transform (scale, turn, in-place shift)."""
    path = FOX.parent / name
    view = ClipView.of(read_gltf(path, "Walk"), in_place=in_place)
    mesh = read_skinned_mesh(path)
    pose = SkinPose.of(view, mesh)
    root = body_root(view.motion)
    body = view.motion.skeleton.subtree(root)
    np.testing.assert_allclose(pose.pos[:, body], view.pos[:, body], atol=1e-5)
    rot_w, pos_w = kinematics.forward(view.motion)
    shown = SkinnedMesh(pose.vertices, mesh.faces, mesh.joints, mesh.weights, pose.bind_wxyz,
                        pose.bind_pos, mesh.joint_names)
    shift = view.pos[:, root] - view.to_display(pos_w[:, root])
    expect = view.to_display(skin(mesh, rot_w, pos_w)) + shift[:, None]
    np.testing.assert_allclose(skin(shown, pose.wxyz, pose.pos), expect, atol=1e-5)


def _bones(st: Studio) -> np.ndarray:
    """[J, 7] bone rotations and positions the server last sent for the target's mesh."""
    mesh = st.nodes["target"].mesh
    return np.array([[*b.wxyz, *b.position] for b in mesh.bones])


def _region(pg, st: Studio) -> tuple[slice, slice]:
    """Rows and columns of the page around the target's joints at the shown frame (the
    projection of ``test_studio._screen_xy``, for all joints in one page round trip)."""
    cam = _client(st).camera
    node = st.nodes["target"]
    world = node.view.pos[node.frame] + np.asarray(node.frame_node.position)
    rot = viser.transforms.SO3(np.asarray(cam.wxyz)).as_matrix()
    p = (world - np.asarray(cam.position)) @ rot  # camera frame, OpenCV axes
    box = pg.locator("canvas[data-engine]").first.bounding_box()  # three.js's, not a plot's
    f = 0.5 * box["height"] / np.tan(cam.fov / 2)
    x = box["x"] + box["width"] / 2 + f * p[:, 0] / p[:, 2]
    y = box["y"] + box["height"] / 2 + f * p[:, 1] / p[:, 2]
    return slice(max(int(y.min()) - 80, 0), int(y.max()) + 80), slice(max(int(x.min()) - 80, 0),
                                                                      int(x.max()) + 80)


def _shot(pg, path: Path, region: tuple[slice, slice]) -> np.ndarray:
    """Screenshot saved to ``path``; returns its pixels ``[H, W, 3]`` in ``region``."""
    from PIL import Image

    png = pg.screenshot(path=str(path), timeout=120_000)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.int16)[region]


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ visibly between two crops of the same region."""
    return float((np.abs(a - b).max(axis=-1) > 40).mean())


def test_gltf_target_is_drawn_as_its_skinned_mesh(
        studio: Studio, page, project_dir: Path, tmp_path: Path) -> None:  # noqa: F811 - fixtures
    """A Fox target loaded in the page gets a skinned mesh with the file's vertices, posed per
    frame; it shows on screen, moves when the time changes, and its joints stay clickable."""
    shots = tmp_path / "screenshots"
    shots.mkdir()
    page.set_default_timeout(120_000)  # software WebGL on a busy 2-core machine answers slowly
    page.get_by_label("Play", exact=True).uncheck()
    _wait(lambda: not studio.playing, 10, "playback to pause")
    _tab(page, "Load")
    _fill(page, studio, studio.gui_clip["neutral"], "Neutral file", "neutral.bvh")
    _fill(page, studio, studio.gui_clip["styled"], "Stylized file", "sad.bvh")
    _fill(page, studio, studio.gui_clip["target"], "Target file", "Fox.glb")
    _fill(page, studio, studio.gui_target_anim, "Target animation", "Walk")
    page.get_by_role("button", name="Load clips").click()
    _wait(lambda: set(studio.nodes) == {"neutral", "styled", "target"}, 30, "the clips to load")
    assert not studio.errors

    node = studio.nodes["target"]
    assert studio.nodes["neutral"].mesh is None  # BVH: bones only
    assert node.mesh is not None
    assert len(node.mesh.vertices) == read_skinned_mesh(FOX).num_vertices == 1728
    assert len(node.mesh.bones) == studio.clips["target"].skeleton.num_joints

    studio.seek(0.0)
    centre = node.view.pos[0].mean(axis=0) + np.asarray(node.frame_node.position)
    _look_at(studio, centre, (1.5, 0.8, 2.2))
    region = _region(page, studio)
    bones_0 = _bones(studio)
    still = _shot(page, shots / "fox_t0.png", region)
    studio.seek(0.4)
    time.sleep(1.0)
    assert np.abs(_bones(studio) - bones_0).max() > 1e-3  # the bone poses sent change
    moved = _shot(page, shots / "fox_t04.png", region)
    studio.seek(0.0)
    node.mesh.visible = False
    time.sleep(1.0)
    bare = _shot(page, shots / "fox_bones_only.png", region)
    node.mesh.visible = True
    time.sleep(1.0)
    again = _shot(page, shots / "fox_t0_again.png", region)
    print(f"pixels changed: mesh hidden {_changed(still, bare):.1%}, time 0 -> 0.4 s "
          f"{_changed(still, moved):.1%}, same frame again {_changed(still, again):.1%}")
    assert _changed(still, bare) > 0.05  # the mesh covers part of the region
    assert _changed(still, moved) > 0.02  # and it moves with the clip
    assert _changed(still, again) < 0.5 * _changed(still, moved)

    _click_joint(page, studio, "target", "b_Head_05")  # picking goes through the mesh
    assert studio.draft.target_groups[studio.current["target"]].joints == ["b_Head_05"]
    page.screenshot(path=str(shots / "fox_grouped.png"), timeout=120_000)

    studio._set_clip("result", studio.clips["target"], like=studio.views["target"])
    assert studio.nodes["result"].mesh is not None  # the stylized glTF target: its mesh too
