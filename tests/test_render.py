"""Side-by-side skeleton rendering: real content in the frames, colours, framing, video files."""

from __future__ import annotations

import resource
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stylegraft import render
from stylegraft.creatures import make_creature
from stylegraft.errors import StylegraftError
from stylegraft.io import save_motion

HEAD = (255, 0, 0)  # not in the palette: any pixel near it was drawn for the group


@pytest.fixture(scope="module")
def human():
    return make_creature("human", frames=90)


@pytest.fixture(scope="module")
def layout(human):
    """Two clips, two views, the head group coloured on the second clip."""
    colours = render.colour_groups(human.skeleton.names, {"head": ["neck_01", "head"]}, {"head": HEAD})
    clips = [render.Clip(human, "plain"), render.Clip(human, "groups", colours, (("head", HEAD),))]
    return render.make_layout(clips, ["side", "front"], (320, 240))


def skeleton_mask(img: np.ndarray) -> np.ndarray:
    """Pixels that are neither background, grid, nor text grey: bones and joints."""
    px = img.astype(int)
    far = [np.abs(px - np.array(c)).sum(-1) > 40 for c in (render.BACKGROUND, render.GRID, render.GRID_AXIS)]
    return far[0] & far[1] & far[2]


def panel_region(layout, row: int, col: int, img: np.ndarray) -> np.ndarray:
    p = layout.panels[row][col]
    return img[row * p.height : (row + 1) * p.height, col * p.width : (col + 1) * p.width]


def test_skeleton_pixels_move_between_frames(layout):
    """Every panel has skeleton pixels, and they change as the clip plays."""
    a = np.asarray(render.draw_frame(layout, 0))
    b = np.asarray(render.draw_frame(layout, 15))
    for r in range(2):
        for c in range(2):
            ma, mb = skeleton_mask(panel_region(layout, r, c, a)), skeleton_mask(panel_region(layout, r, c, b))
            assert ma.sum() > 300 and mb.sum() > 300
            assert (ma ^ mb).sum() > 0.2 * ma.sum()


def test_group_colour_drawn_only_where_asked(layout):
    """The head group's colour (or its depth-faded tint) appears in the coloured clip only."""
    img = np.asarray(render.draw_frame(layout, 0)).astype(float)
    c, bg = np.array(HEAD, float), np.array(render.BACKGROUND, float)
    # distance of each pixel to the segment colour -> background faded up to DEPTH_FADE
    d = img - c
    t = np.clip((d @ (bg - c)) / ((bg - c) @ (bg - c)), 0, render.DEPTH_FADE)
    near = np.linalg.norm(d - t[..., None] * (bg - c), axis=-1) < 12
    for r in range(2):
        assert panel_region(layout, r, 0, near).sum() == 0
        assert panel_region(layout, r, 1, near).sum() > 20


def test_nothing_drawn_off_screen(layout):
    """All joints of all frames project inside their panel, and panel edges stay clear."""
    for row in layout.panels:
        for p in row:
            r = p.dot_px
            assert p.uv[..., 0].min() >= r and p.uv[..., 0].max() <= p.width - r
            assert p.uv[..., 1].min() >= r and p.uv[..., 1].max() <= p.height - r
    for k in (0, 30, 60, 89):
        img = np.asarray(render.draw_frame(layout, k))
        for r in range(2):
            for c in range(2):
                m = skeleton_mask(panel_region(layout, r, c, img))
                top = render._labels(layout.panels[r][c], 1).size[1]
                edges = [m[top:, :2], m[top:, -2:], m[-2:, :]]
                assert sum(e.sum() for e in edges) == 0


def test_each_character_is_scaled_to_its_panel(human):
    """A clip in centimetres and the same clip in metres fill their panels alike."""
    from dataclasses import replace

    sk = human.skeleton
    assert human.pos_local is None
    small_sk = replace(sk, offsets=sk.offsets / 100, end_site_offsets=sk.end_site_offsets / 100)
    small = replace(human, skeleton=small_sk, root_pos=human.root_pos / 100)
    lay = render.make_layout([render.Clip(human, "cm"), render.Clip(small, "m")], ["side"], (256, 256))
    a, b = lay.panels[0]
    ext = [np.ptp(p.uv[0], axis=0) for p in (a, b)]
    assert np.allclose(ext[0], ext[1], rtol=1e-6)
    assert ext[0].max() > 0.5 * 256


def test_camera_follows_the_root(human):
    """A walking character stays in frame: the root's pixel position barely drifts."""
    lay = render.make_layout([render.Clip(human, "walk")], ["side"], (256, 256))
    p = lay.panels[0][0]
    travel = np.linalg.norm(human.root_pos[-1] - human.root_pos[0])
    assert travel > 0.5 * human.skeleton.height()  # it walks...
    root_px = p.uv[:, 0, 0]
    assert np.ptp(root_px) < 0.25 * p.width  # ...and the camera goes with it


def test_mp4_has_the_clip_frame_count_and_fps(tmp_path, human):
    """The video holds one frame per clip frame at the clip's fps, or resampled with --fps."""
    import imageio_ffmpeg

    path = render.render([render.Clip(human, "a")], tmp_path / "a.mp4", panel_size=(160, 128))
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == human.num_frames
    assert secs == pytest.approx(human.num_frames / human.fps, abs=0.05)
    path = render.render([render.Clip(human, "a")], tmp_path / "b.mp4", fps=10, panel_size=(160, 128))
    assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == int(np.floor(human.duration * 10 + 1e-6)) + 1
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    first = next(reader)
    reader.close()
    assert meta["fps"] == pytest.approx(10) and len(first) == meta["size"][0] * meta["size"][1] * 3


def test_gif_and_contact_sheet(tmp_path, human):
    """A .gif animates every frame; a .png is a grid of evenly spaced frames."""
    clip = render.Clip(human, "a")
    gif = render.render([clip], tmp_path / "a.gif", fps=6, panel_size=(128, 96))
    with Image.open(gif) as im:
        assert im.n_frames == int(np.floor(human.duration * 6 + 1e-6)) + 1
    png = render.render([clip, clip], tmp_path / "a.png", panel_size=(128, 96), sheet_frames=4)
    lay = render.make_layout([clip, clip], ["side"], (128, 96))
    w, h = lay.size
    with Image.open(png) as im:
        cols = im.size[0] // w
        assert im.size[0] % w == 0 and im.size[1] % h == 0
        assert cols * (im.size[1] // h) >= 4


def test_overlapping_groups_smaller_wins():
    """Where groups overlap the more specific group keeps its colour."""
    names = ["Hips", "Spine", "Chest", "Neck", "Head"]
    cols = render.colour_groups(names, {"torso": names, "head": ["Chest", "Neck", "Head"]},
                                {"torso": (1, 1, 1), "head": (2, 2, 2)})
    assert cols == ((1, 1, 1), (1, 1, 1), (2, 2, 2), (2, 2, 2), (2, 2, 2))


def test_target_groups_take_their_source_colour():
    """Two target groups driven by one source group share its colour (the paper's Figure 6)."""
    from stylegraft.demo import EXAMPLES

    ex = next(e for e in EXAMPLES if e.name == "proud-three-headed")
    src, tgt, driver = render.project_colours(_project_without_files(ex))
    assert tgt["head_L"] == tgt["head_M"] == tgt["head_R"] == src["head"]
    assert len({src[g] for g in src}) == len(src)
    assert driver["arm_L"] == "swing_L"


def _project_without_files(ex):
    from stylegraft.project import project_from_dict

    return project_from_dict({
        "source": {"neutral": "n.bvh", "styled": "s.bvh", "groups": ex.source_groups},
        "target": {"motion": "t.bvh", "groups": ex.target_groups},
        "mapping": ex.mapping, "output": "o.bvh"})


def test_bad_requests_raise_one_clear_error(tmp_path, human):
    """Unknown view, suffix or size: a StylegraftError naming the valid choices."""
    clip = render.Clip(human, "a")
    with pytest.raises(StylegraftError, match="side, front"):
        render.parse_views("side,top")
    with pytest.raises(StylegraftError, match=".mp4, .gif, .png"):
        render.render([clip], tmp_path / "a.avi")
    with pytest.raises(StylegraftError, match="WIDTHxHEIGHT"):
        render.parse_size("big")
    with pytest.raises(StylegraftError, match="at least one clip"):
        render.make_layout([], ["side"])


def test_cli_render_colours_by_project(tmp_path):
    """`stylegraft render A B -o x.png --groups P` finds which side each clip belongs to."""
    from typer.testing import CliRunner

    from stylegraft.cli import app
    from stylegraft.demo import EXAMPLES, write_example_project
    from stylegraft.project import load_project

    ex = next(e for e in EXAMPLES if e.name == "angry-human")
    target = tmp_path / "human_neutral.bvh"
    save_motion(make_creature("human", frames=40), target)
    project_file = write_example_project(ex, tmp_path)
    project = load_project(project_file)
    styled = project.resolve(project.source.styled)
    out = tmp_path / "sheet.png"
    res = CliRunner().invoke(app, ["render", str(styled), str(target), "-o", str(out), "--groups",
                                   str(project_file), "--views", "side,front", "--size", "192x160",
                                   "--frames", "2", "--titles", "source,target"])
    assert res.exit_code == 0, res.output
    clips = render.load_clips([styled, target], project)
    assert render.guess_side(project, clips[0].motion, styled) == "source"
    assert render.guess_side(project, clips[1].motion, target) == "target"
    assert sum(c is not None for c in clips[0].joint_colour) >= 8
    assert sum(c is not None for c in clips[1].joint_colour) >= 8
    assert Image.open(out).size[0] % (2 * 192) == 0


def test_render_900_frames_of_two_70_joint_characters(tmp_path):
    """900 frames x two 70-joint characters render to an MP4 with every frame (time is printed, not asserted)."""
    import imageio_ffmpeg

    m = make_creature("three-headed", frames=900)
    assert m.skeleton.num_joints == 70

    def cpu_s() -> float:  # this process and its ffmpeg child, user + system
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    t0, c0 = time.perf_counter(), cpu_s()
    path = render.render([render.Clip(m, "neutral"), render.Clip(m, "again")], tmp_path / "b.mp4")
    wall, cpu = time.perf_counter() - t0, cpu_s() - c0
    assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == 900
    print(f"900-frame render: wall {wall:.1f} s, cpu {cpu:.1f} s")  # measured, never asserted
    assert Path(path).stat().st_size > 100_000


def test_clips_of_one_character_share_the_zoom(human):
    """Neutral and stylized clips of one skeleton are drawn at the same scale, so a size
    difference on screen is a difference in the motion."""
    other = human.with_rotations(human.rot_local[::-1].copy())
    lay = render.make_layout([render.Clip(human, "a"), render.Clip(other, "b")], ["side"], (256, 256))
    a, b = lay.panels[0]
    assert a.cam.focal_px == b.cam.focal_px and np.array_equal(a.cam.eye, b.cam.eye)
