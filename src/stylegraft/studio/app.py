"""The studio: the paper's interactive setup (Section 6) as a local web page.

One :class:`Studio` serves one project folder through viser (a three.js scene with GUI panels).
The user loads a neutral source, a stylized source and a target clip; clicks joints on the
characters to form groups of body parts; maps source groups to target groups and corrects their
alignment; aligns the clips in time; solves without blocking the page; and saves a project file
that ``stylegraft run`` reads as it is. Everything numerical is done by :mod:`stylegraft.pipeline`,
:mod:`stylegraft.transfer` and :mod:`stylegraft.project`; this module only wires the page to them.

Every user action goes through :meth:`Studio._act`: a :class:`~stylegraft.errors.StylegraftError`
(a broken file, a path outside the folder, an invalid setting) is shown in the page and the
studio keeps running.
"""

from __future__ import annotations

import html
import json
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import viser
from pydantic import ValidationError

from .. import pipeline, quat
from ..contacts import detect_contacts, find_feet_in_motion
from ..errors import ProjectError, StylegraftError
from ..features import Style, sample_rows
from ..groups import make_group, unit
from ..io import load_motion
from ..io.gltf import SkinnedMesh, read_skinned_mesh
from ..metrics import rv_angle_from_start
from ..motion import Motion
from ..project import MappingSpec, Project, load_project, save_project, validation_problems
from ..style_file import save_style
from ..transfer import (
    Character,
    Setup,
    build_problem,
    extract_style,
    sample_source,
    source_time_map,
)
from .paths import Folder, PathRefused
from .scene import SLOT_SPACING, CharacterNode, ClipView
from .state import SIDES, UNGROUPED, Draft, GroupDraft, Side, edit_mapping, edit_spec

SLOTS = ("neutral", "styled", "target", "result")
TITLES = {"neutral": "neutral source", "styled": "stylized source", "target": "target",
          "result": "stylized target"}
SIDE_OF = {"neutral": "source", "styled": "source", "target": "target", "result": "target"}
CLIP_LABELS = {"neutral": "Neutral file", "styled": "Stylized file", "target": "Target file"}
NONE = "(none)"
AUTO = "auto"
TICK_S = 1.0 / 30.0
GOAL_COLOUR = (20, 20, 20)
TARGET_INK, SOURCE_INK = "#1d78e6", "#e63946"
TARGET_FILL, SOURCE_FILL = "rgba(29, 120, 230, 0.3)", "rgba(230, 57, 70, 0.3)"
LANE_HEIGHT = 0.8  # of a contact lane: a planted foot's filled step
T_AXIS = {"label": "t (s)"}
SECONDS = {"x": {"time": False}}  # the x axis is seconds, not a date


def _md(text: str) -> str:
    """Plain text safe inside viser markdown."""
    out = html.escape(str(text), quote=False)
    for ch in "\\`*_[]#|":
        out = out.replace(ch, "\\" + ch)
    return out.replace("\n", "  \n")


@dataclass
class SolveState:
    """What the last solve produced and from which project."""

    project: Project | None = None
    run: pipeline.RunResult | None = None
    style: Style | None = None
    seconds: float = 0.0
    count: int = 0
    error: str | None = None
    running: bool = False
    pending: bool = False
    done: threading.Event = field(default_factory=threading.Event)


class Studio:
    """A running studio on one project folder."""

    def __init__(self, folder: str | Path, project_file: str | None = None,
                 host: str = "127.0.0.1", port: int = 8080) -> None:
        self.folder = Folder(folder)
        self.host = host
        self.server = viser.ViserServer(host=host, port=port, verbose=False,
                                        label="stylegraft studio")
        self.server.scene.set_up_direction("+y")
        self.server.scene.configure_default_lights(cast_shadow=False)  # software WebGL stays usable
        self.server.scene.add_grid("/grid", width=8.0, height=4.0, plane="xz", cell_size=0.25,
                                   position=(1.5 * SLOT_SPACING, 0.0, 0.0))
        self.draft = Draft()
        self.clips: dict[str, Motion] = {}
        self.views: dict[str, ClipView] = {}
        self.nodes: dict[str, CharacterNode] = {}
        self.current: dict[Side, str | None] = {"source": None, "target": None}
        self.side: Side = "source"
        self.mapping_index: int | None = None
        self.time_s = 0.0
        self.playing = True
        self.speed = 1.0
        self.in_place = True
        self.errors: list[str] = []
        self.notes: list[str] = []
        self.solved = SolveState()
        self._lock = threading.RLock()
        self._syncing = False
        self._style_cache: dict[str, Style] = {}
        self._setup_cache: tuple[Project, Setup] | None = None
        self._tmap: Any = None
        self._timing_style: tuple[str, Style] | None = None
        self._characters: dict[str, Character] = {}
        self._contact_cache: dict[str, tuple[list[str], np.ndarray]] = {}
        self._gizmo: Any = None
        self._build_gui()
        self._refresh_gui()
        self.server.on_client_connect(self._on_connect)
        self._stop = threading.Event()
        self._player = threading.Thread(target=self._play_loop, name="studio-playback", daemon=True)
        self._player.start()
        if project_file:
            self._act(lambda: self.open_project(project_file))()

    # -- the server ----------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def stop(self) -> None:
        self._stop.set()
        self._player.join(timeout=2.0)
        self.server.stop()

    def _on_connect(self, client: Any) -> None:
        self.frame_camera(client)

    def frame_camera(self, client: Any) -> None:
        """Look at the characters from the front, all slots in view."""
        middle = 1.5 * SLOT_SPACING
        with client.atomic():
            client.camera.up_direction = (0.0, 1.0, 0.0)
            client.camera.position = (middle, 1.5, 3.9)
            client.camera.look_at = (middle, 0.4, 0.0)

    # -- errors and messages -------------------------------------------------------------------
    def _act(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """Wrap a page action: user errors are shown in the page, the studio keeps running."""

        def run(*args: Any, **kwargs: Any) -> Any:
            try:
                with self._lock:
                    return fn(*args, **kwargs)
            except ValidationError as exc:
                self.show_error("; ".join(validation_problems(exc, MappingSpec)))
            except StylegraftError as exc:
                self.show_error(str(exc))
            except Exception as exc:  # noqa: BLE001 - a bug must not take the studio down
                traceback.print_exc()
                self.show_error(f"unexpected error (a bug, please report it): {exc!r}")
            return None

        return run

    def show_error(self, message: str) -> None:
        self.errors.append(message)
        self.gui_status.content = f"**Error:** {_md(message)}"
        for client in self.server.get_clients().values():
            client.add_notification("Error", message, color="red", auto_close_seconds=8.0)

    def show_note(self, message: str) -> None:
        self.notes.append(message)
        self.gui_status.content = _md(message)

    # -- loading -------------------------------------------------------------------------------
    def load_clip(self, slot: str, rel: str, animation: str | None = None) -> Motion:
        """Load one clip (folder-relative path) into a slot: neutral, styled or target."""
        if slot not in CLIP_LABELS:
            raise StylegraftError(f"unknown clip slot {slot!r}; use neutral, styled or target")
        path = self.folder.resolve(rel, must_exist=True)
        motion = load_motion(path, animation=animation or None)
        rel = self.folder.relative(path)
        setattr(self.draft, slot, rel)
        anim = animation or None
        if slot == "target":
            self.draft.target_animation = anim
        else:
            setattr(self.draft, f"{slot}_animation", anim)
        self._set_clip(slot, motion)
        if slot == "target":
            self._drop_slot("result")
        return motion

    def load_clips(self, neutral: str, styled: str, target: str,
                   target_animation: str | None = None) -> None:
        """Load the three clips; if any fails nothing changes."""
        paths = {s: self.folder.resolve(r, must_exist=True)
                 for s, r in (("neutral", neutral), ("styled", styled), ("target", target))}
        motions = {s: load_motion(p, animation=(target_animation or None) if s == "target" else None)
                   for s, p in paths.items()}
        if motions["neutral"].skeleton.names != motions["styled"].skeleton.names:
            raise StylegraftError(f"{neutral} and {styled} have different skeletons; the neutral and "
                                  "stylized source clips must be takes of the same character")
        old_target = self.draft.target
        for slot, path in paths.items():
            setattr(self.draft, slot, self.folder.relative(path))
        self.draft.target_animation = target_animation or None
        if old_target != self.draft.target:
            self.draft.output = None
        self._forget_groups_not_in(motions)
        for slot, motion in motions.items():
            self._set_clip(slot, motion)
        self._drop_slot("result")
        self.solved = SolveState()
        self._changed()
        self._plot_timing()
        self.show_note(f"loaded {neutral}, {styled} and {target}")

    def _forget_groups_not_in(self, motions: dict[str, Motion]) -> None:
        """Groups whose joints the new skeletons do not have are dropped (with their mappings)."""
        for side, slot in (("source", "neutral"), ("target", "target")):
            names = set(motions[slot].skeleton.names)
            for gname, g in list(self.draft.groups(side).items()):
                if not set(g.joints) <= names:
                    self.draft.remove_group(side, gname)
            if self.current[side] not in self.draft.groups(side):
                self.current[side] = next(iter(self.draft.groups(side)), None)

    def _set_clip(self, slot: str, motion: Motion, like: ClipView | None = None) -> None:
        """Show ``motion`` in ``slot`` (``like``: with that view's scale and turn, for the result)."""
        with self._lock:
            self._set_clip_locked(slot, motion, like)

    def _set_clip_locked(self, slot: str, motion: Motion, like: ClipView | None) -> None:
        self.clips[slot] = motion
        view = ClipView.of(motion, in_place=self.in_place, scale=like.scale if like else None,
                           turn=like.turn if like else None)
        self.views[slot] = view
        old = self.nodes.pop(slot, None)
        if old is not None:
            old.remove()
        self.nodes[slot] = CharacterNode(self.server, slot, TITLES[slot], SLOTS.index(slot), view,
                                         self._on_joint_click, self._skinned_mesh(slot, motion))
        self._tmap = None
        self._timing_style = None
        self._setup_cache = None
        self._characters.pop(slot, None)
        self._contact_cache.pop(slot, None)
        self._recolour()
        self._update_time_range()

    def _skinned_mesh(self, slot: str, motion: Motion) -> SkinnedMesh | None:
        """The mesh of a glTF clip's file (the target's for the result); None draws bones."""
        rel = self.draft.target if slot == "result" else getattr(self.draft, slot)
        if not rel or Path(rel).suffix.lower() not in (".glb", ".gltf"):
            return None
        try:
            mesh = read_skinned_mesh(self.folder.resolve(rel, must_exist=True))
        except StylegraftError as exc:
            self.show_note(f"{TITLES[slot]} drawn as bones: {exc}")
            return None
        return mesh if mesh.joint_names == tuple(motion.skeleton.names) else None

    def _drop_slot(self, slot: str) -> None:
        node = self.nodes.pop(slot, None)
        if node is not None:
            node.remove()
        self.clips.pop(slot, None)
        self.views.pop(slot, None)

    def open_project(self, rel: str) -> None:
        """Open a project file inside the folder: its clips, groups, mapping and settings."""
        path = self.folder.resolve(rel, must_exist=True)
        project = load_project(path)
        draft = Draft.from_project(project, self.folder)
        motions = {
            "neutral": load_motion(project.resolve(project.source.neutral),  # type: ignore[union-attr]
                                   animation=draft.neutral_animation),
            "styled": load_motion(project.resolve(project.source.styled),  # type: ignore[union-attr]
                                  animation=draft.styled_animation),
            "target": load_motion(project.resolve(project.target.motion), animation=draft.target_animation),
        }
        self.draft = draft
        for side in SIDES:
            self.current[side] = next(iter(draft.groups(side)), None)
        self.mapping_index = 0 if draft.mapping else None
        for slot, motion in motions.items():
            self._set_clip(slot, motion)
        self._drop_slot("result")
        self.solved = SolveState()
        self.gui_project_name.value = self.folder.relative(path)
        self._changed()
        self._plot_timing()
        self.show_note(f"opened {self.folder.relative(path)}")

    # -- groups --------------------------------------------------------------------------------
    def _skeleton(self, side: Side):
        slot = "neutral" if side == "source" else "target"
        if slot not in self.clips:
            raise StylegraftError(f"load the {'source' if side == 'source' else 'target'} clips first")
        return self.clips[slot].skeleton

    def new_group(self, side: Side, name: str | None = None) -> str:
        self._skeleton(side)
        name = (name or "").strip() or self.draft.new_group_name(side)
        if name in self.draft.groups(side):
            raise ProjectError(f"{side} group {name!r} already exists; choose another name")
        self.draft.groups(side)[name] = GroupDraft(keep=False)
        self.current[side] = name
        self.side = side
        self._changed()
        return name

    def select_group(self, side: Side, name: str) -> None:
        if name not in self.draft.groups(side):
            raise ProjectError(f"no {side} group {name!r}")
        self.current[side] = name
        self.side = side
        self._changed()

    def delete_group(self, side: Side, name: str) -> None:
        self.draft.remove_group(side, name)
        if self.current[side] == name:
            self.current[side] = next(iter(self.draft.groups(side)), None)
        self.mapping_index = 0 if self.draft.mapping else None
        self._changed()

    def toggle_joint(self, side: Side, joint: str) -> bool:
        """Add a joint to the side's current group or remove it (a new group if there is none)."""
        sk = self._skeleton(side)
        sk.index(joint, where=f"the {side} skeleton")
        name = self.current[side]
        if name is None or name not in self.draft.groups(side):
            name = self.new_group(side)
        added = self.draft.groups(side)[name].toggle(joint)
        self.side = side
        self._changed()
        self.show_note(f"{'added' if added else 'removed'} {joint} {'to' if added else 'from'} "
                       f"{side} group {name}")
        return added

    def _on_joint_click(self, slot: str, joint: int) -> None:
        side: Side = SIDE_OF[slot]  # type: ignore[assignment]
        clip = self.clips.get(slot)
        if clip is None or not 0 <= joint < clip.skeleton.num_joints:
            return
        self._act(self.toggle_joint)(side, clip.skeleton.names[joint])

    def edit_group(self, side: Side, **changes: Any) -> None:
        name = self.current[side]
        if name is None:
            raise ProjectError(f"no {side} group selected; make one first")
        g = self.draft.groups(side)[name]
        for key, value in changes.items():
            setattr(g, key, value)
        self._changed()

    def suggest(self) -> None:
        """Groups and mapping proposed from names and topology (``stylegraft suggest``)."""
        from ..suggest import suggest_project

        for slot in ("neutral", "styled", "target"):
            if slot not in self.clips:
                raise StylegraftError("load the three clips first")
        d = self.draft
        project = suggest_project(self.folder.resolve(d.neutral), self.folder.resolve(d.styled),  # type: ignore[arg-type]
                                  self.folder.resolve(d.target), self.clips["neutral"].skeleton,  # type: ignore[arg-type]
                                  self.clips["target"].skeleton, self.clips["target"],
                                  source_motion=self.clips["neutral"], base_dir=self.folder.root)
        d.source_groups = {n: GroupDraft.of(g) for n, g in project.source.groups.items()}  # type: ignore[union-attr]
        d.target_groups = {n: GroupDraft.of(g) for n, g in project.target.groups.items()}
        d.mapping = list(project.mapping)
        d.timing = project.timing
        d.feet = project.target.feet
        for side in SIDES:
            self.current[side] = next(iter(d.groups(side)), None)
        self.mapping_index = 0 if d.mapping else None
        self._changed()
        self.show_note(f"suggested {len(d.source_groups)} source groups, {len(d.target_groups)} "
                       f"target groups and {len(d.mapping)} mappings")

    # -- mapping -------------------------------------------------------------------------------
    def map_groups(self, source: str, target: str) -> None:
        if source not in self.draft.source_groups:
            raise ProjectError(f"no source group {source!r}; make one in the Groups tab")
        if target not in self.draft.target_groups:
            raise ProjectError(f"no target group {target!r}; make one in the Groups tab")
        if self.draft.target_groups[target].keep:
            raise ProjectError(f"target group {target!r} keeps its original motion; it cannot be mapped")
        self.mapping_index = self.draft.map(source, target)
        self._changed()
        self._plot_timing()
        self.show_note(f"mapped {source} → {target}")

    def unmap_groups(self, source: str, target: str) -> None:
        self.draft.unmap(source, target)
        self.mapping_index = 0 if self.draft.mapping else None
        self._changed()

    def edit_mapping(self, **changes: Any) -> None:
        i = self.mapping_index
        if i is None or i >= len(self.draft.mapping):
            raise ProjectError("no mapping selected; map a source group to a target group first")
        self.draft.mapping[i] = edit_mapping(self.draft.mapping[i], **changes)
        self._changed()

    # -- timing --------------------------------------------------------------------------------
    def edit_timing(self, **changes: Any) -> None:
        self.draft.timing = edit_spec(self.draft.timing, **changes)
        self._tmap = None
        self._changed()

    def _source_timing(self) -> Style:
        """The stylized clip's timing data (extracted without groups), cached per clip pair."""
        key = json.dumps([self.draft.neutral, self.draft.styled, self.draft.timing.neutral])
        if self._timing_style is None or self._timing_style[0] != key:
            style = extract_style(self.clips["neutral"], self.clips["styled"], {}, self.draft.timing,
                                  self.draft.solve.feature_smoothing_s)
            self._timing_style = (key, style)
        return self._timing_style[1]

    def time_map(self):
        """Target time -> stylized source time for the current timing settings."""
        if self._tmap is None:
            if not {"neutral", "styled", "target"} <= set(self.clips):
                raise StylegraftError("load the three clips first")
            self._tmap = source_time_map(self._source_timing(), Character.of(self.clips["target"]),
                                         self.draft.timing)
        return self._tmap

    def auto_align(self) -> None:
        """The automatic alignment: match motion cycles (DTW where there is no cycle)."""
        self.draft.timing = edit_spec(self.draft.timing, mode="cycle")
        self._tmap = None
        tmap = self.time_map()
        scale, offset = tmap.linear_fit()
        duration = self._source_timing().duration
        self.draft.timing = edit_spec(self.draft.timing, scale=float(np.clip(scale, 0.25, 4.0)),
                                      offset=float(offset % max(duration, 1e-9)))
        self._changed()
        self.show_note(f"aligned by motion cycles: about scale {scale:.3f}, offset {offset:.3f} s")

    def _plot_timing(self) -> None:
        """The Timing tab's plots: the target's key curves against the stylized source's through
        the current time map (cheap: it runs on every slider move; FK and contacts are cached)."""
        if not {"neutral", "styled", "target"} <= set(self.clips):
            return
        try:
            tmap = self.time_map()
            src = self._source_timing()
        except StylegraftError as exc:
            self.gui_timing_note.content = _md(f"no timing plot: {exc}")
            return
        times = self.clips["target"].times
        tgt_curve = self._character("target").gait_curve()
        src_curve = sample_rows(src.timing_curve, tmap(times) * src.fps)
        data = (times, tgt_curve[:, 0], src_curve[:, 0], tgt_curve[:, 1], src_curve[:, 1])
        self.gui_plot.data = tuple(np.asarray(d, np.float64) for d in data)
        self._plot_rv_angles(tmap, times)
        self._plot_contacts(tmap, times)
        self.gui_timing_note.content = _md(
            f"{self.draft.timing.mode}: source time ≈ {tmap.linear_fit()[0]:.3f} × target time "
            f"+ {tmap.linear_fit()[1]:.3f} s")

    def _character(self, slot: str) -> Character:
        """A clip's forward kinematics and heading, computed once per loaded clip."""
        if slot not in self._characters:
            self._characters[slot] = Character.of(self.clips[slot])
        return self._characters[slot]

    def _plot_rv_angles(self, tmap: Any, times: np.ndarray) -> None:
        curves = self._rv_angles(tmap, times)
        if curves is None:
            self.gui_rv_plot.title = "RV angle from start: pick a mapping of a positional group"
            self.gui_rv_plot.data = (times, np.zeros_like(times), np.zeros_like(times))
            return
        title, tgt_deg, src_deg = curves
        self.gui_rv_plot.title = title
        self.gui_rv_plot.data = (times, tgt_deg, src_deg)

    def _rv_angles(self, tmap: Any, times: np.ndarray) -> tuple[str, np.ndarray, np.ndarray] | None:
        """The selected mapping's target RV angle from start and its stylized source RV's at the
        same target times (through the time map, with the mapping's phase), in degrees, the way
        the solve samples it (``transfer.sample_source``); None without a positional mapping."""
        i = self.mapping_index
        if i is None or i >= len(self.draft.mapping):
            return None
        m = self.draft.mapping[i]
        try:
            project = self.project()
            style = self._style_for(project)
        except StylegraftError:  # an incomplete setup has nothing to plot yet
            return None
        gs = style.groups.get(m.source)
        spec = project.target.groups[m.target[0]]
        g = make_group(self.clips["target"].skeleton, m.target[0], spec.joints, spec.features,
                       spec.base, spec.lead)
        if gs is None or gs.position is None or not g.has_rv:
            return None
        src = unit(sample_source(gs.position.direction, tmap, times + m.phase_of(0), style.fps))
        tgt = self._character("target").rv(int(g.base), int(g.lead))  # type: ignore[arg-type]
        return (f"RV angle from start: {m.source} → {m.target[0]}",
                np.degrees(rv_angle_from_start(tgt)), np.degrees(rv_angle_from_start(src)))

    def _contacts(self, slot: str) -> tuple[list[str], np.ndarray]:
        """A clip's foot names and ``[F, feet]`` detected contacts (the target's listed feet if
        the project lists them), cached per loaded clip."""
        if slot not in self._contact_cache:
            c = self._character(slot)
            sk = c.motion.skeleton
            listed = slot == "target" and isinstance(self.draft.feet, list)
            feet = [sk.index(n) for n in self.draft.feet] if listed \
                else find_feet_in_motion(c.motion, pos_world=c.pos_world)
            self._contact_cache[slot] = ([sk.names[f] for f in feet],
                                         detect_contacts(c.pos_world, feet, c.motion.fps))
        return self._contact_cache[slot]

    def _plot_contacts(self, tmap: Any, times: np.ndarray) -> None:
        """Each foot's contacts as a filled step in its own lane: the target's feet below, the
        stylized source's (at the source times the time map gives) above."""
        tgt_feet, tgt = self._contacts("target")
        src_feet, src = self._contacts("styled")
        fps = self.clips["styled"].fps
        frames = np.clip(np.rint(tmap(times) * fps).astype(int), 0, len(src) - 1)
        down = np.concatenate([tgt, src[frames], np.zeros((len(times), 1))], axis=1)
        series = self._lane_series(tgt_feet, src_feet)
        if [s.get("label") for s in self.gui_contacts.series[1:]] != [s["label"] for s in series]:
            order = self.gui_contacts.order  # the feet changed: a plot with their lanes in its place
            self.gui_contacts.remove()
            with self._timing_tab:
                self.gui_contacts = self._contact_plot(tgt_feet, src_feet, order)
        lanes = np.arange(len(series), dtype=np.float64)
        self.gui_contacts.data = (times, *(lanes + LANE_HEIGHT * down[:, :len(series)]).T)

    @staticmethod
    def _lane_series(tgt_feet: list[str], src_feet: list[str]) -> list[dict[str, Any]]:
        lanes = [(f"target {n}", TARGET_INK, TARGET_FILL) for n in tgt_feet] \
            + [(f"source {n}", SOURCE_INK, SOURCE_FILL) for n in src_feet]
        return [{"label": name, "stroke": ink, "fill": fill, "fillTo": float(k), "scale": "lanes"}
                for k, (name, ink, fill) in enumerate(lanes)] or [{"label": "no feet", "scale": "lanes"}]

    def _contact_plot(self, tgt_feet: list[str], src_feet: list[str], order: float | None = None) -> Any:
        series = self._lane_series(tgt_feet, src_feet)
        n = len(series)
        empty = np.zeros(2)
        return self.server.gui.add_uplot(
            (np.array([0.0, 1.0]), *([empty] * n)), (T_AXIS, *series),
            scales={**SECONDS, "lanes": {"auto": False, "range": (-0.2, n - 0.1)}},
            axes=({}, {"scale": "lanes", "show": False}),
            title="foot contacts: target (blue) vs time-mapped stylized source (red)",
            aspect=2.4, order=order)

    def _clip_time(self, slot: str, t: float) -> float:
        if SIDE_OF[slot] == "target":
            return t
        if self._tmap is None and self.draft.timing.mode != "scale":
            return t
        try:
            return float(self.time_map()(np.array([t]))[0])
        except StylegraftError:
            return t

    # -- solving -------------------------------------------------------------------------------
    def project(self) -> Project:
        """The current setup as a validated project (the schema ``stylegraft run`` reads)."""
        return self.draft.to_project(self.folder)

    def _style_for(self, project: Project) -> Style:
        src = project.source
        key = json.dumps([src.model_dump(mode="json") if src else None,  # type: ignore[union-attr]
                          project.timing.neutral, project.solve.feature_smoothing_s])
        if key not in self._style_cache:
            self._style_cache = {key: pipeline.extract_project_style(project)}
        return self._style_cache[key]

    def _target_for(self, project: Project) -> Motion:
        return self.clips["target"]

    def solve(self, wait: bool = False, timeout: float = 300.0) -> SolveState:
        """Start a solve of the current setup in the background (``wait``: until it is done)."""
        project = self.project()
        state = self.solved
        if state.running:
            state.pending = True
            self.show_note("a solve is running; the edit will be solved when it ends")
            return state
        state.running = True
        state.done.clear()
        self.gui_progress.visible = True
        self.gui_progress.value = 0.0
        self.gui_solve.disabled = True
        thread = threading.Thread(target=self._solve_job, args=(project,), name="studio-solve",
                                  daemon=True)
        thread.start()
        if wait:
            state.done.wait(timeout)
        return state

    def _solve_job(self, project: Project, reuse: bool = True) -> None:
        """Solve ``project``; with ``reuse``, an edit of the last solved setup only re-solves
        the blocks it touched (``pipeline.transfer_style``'s ``previous``: the same motion)."""
        state = self.solved
        t0 = time.perf_counter()
        try:
            self.gui_report.content = "solving…"
            style = self._style_for(project)
            self.gui_progress.value = 10.0

            def progress(done: int, total: int) -> None:
                self.gui_progress.value = 10.0 + 90.0 * done / max(total, 1)

            previous = state.run if reuse and state.style is style else None
            run = pipeline.transfer_style(style, self._target_for(project), project, progress, previous)
            with self._lock:
                state.project, state.run, state.style = project, run, style
                state.seconds = time.perf_counter() - t0
                state.count += 1
                state.error = None
                self._set_clip("result", run.motion, like=self.views["target"])
                self.gui_report.content = self._report_markdown(run, state.seconds)
                self.show_note(f"solved in {state.seconds:.2f} s")
        except Exception as exc:  # noqa: BLE001 - shown in the page; the studio keeps running
            if not isinstance(exc, StylegraftError):
                traceback.print_exc()
            state.error = str(exc)
            self.gui_report.content = f"**Solve failed:** {_md(exc)}"
            self.show_error(f"solve failed: {exc}")
        finally:
            state.running = False
            self.gui_progress.value = 100.0
            self.gui_progress.visible = False
            self.gui_solve.disabled = False
            state.done.set()
            if state.pending:
                state.pending = False
                self._act(self.solve)()

    @staticmethod
    def _report_markdown(run: pipeline.RunResult, seconds: float) -> str:
        r = run.report
        o = r["overall"]
        how = " (only the blocks the edit touched)" if run.solved is not None and run.solved.partial else ""
        lines = [
            f"**Solved**{how} in {seconds:.2f} s — converged: {o.get('converged')}, levels: {o.get('levels')}",
            "",
            "| measure | value |", "|---|---|",
            f"| positional error mean | {o['positional_error_mean_rel']:.2%} |",
            f"| positional error max | {o['positional_error_max_rel']:.2%} |",
            f"| amplitude ratio error | {o['amplitude_ratio_error_rel']:.1%} |",
            f"| bone length error | {o['bone_length_error_rel']:.1e} |",
            f"| jitter ratio | {o['jitter_ratio']:.2f} |",
            f"| foot sliding before → after | {o['foot_sliding_before']:.2f} → {o['foot_sliding_after']:.2f} |",
            "", "| group | pos err mean | pos err max | amp req / got |", "|---|---|---|---|",
        ]
        for g in r.get("groups", []):
            p, a = g.get("position"), g.get("amplitude")
            lines.append(
                f"| {_md(g['source'])} → {_md(g['target'])} | "
                f"{format(p['mean_rel'], '.2%') if p else '-'} | {format(p['max_rel'], '.2%') if p else '-'} | "
                f"{format(a['requested_ratio'], '.2f') + ' / ' + format(a['achieved_ratio'], '.2f') if a else '-'} |")
        for u in r.get("unreached", []):
            lines.append(f"\nnot reached: {_md(u['constraint'])}")
        return "\n".join(lines)

    # -- saving --------------------------------------------------------------------------------
    def save(self, project_name: str = "project.yaml", output: str | None = None,
             style_name: str | None = None, preview: bool = False) -> list[Path]:
        """Write the project YAML, the restyled output with its report, and the style file
        (``preview``: also the side-by-side video and HTML report of ``stylegraft run``)."""
        if not project_name.lower().endswith((".yaml", ".yml")):
            raise ProjectError(f"{project_name!r}: a project file ends in .yaml or .yml")
        project_path = self.folder.resolve(project_name)
        if output:
            self.folder.resolve(output)
            self.draft.output = output
        project = self.project()
        state = self.solved
        if state.running:
            raise StylegraftError("a solve is running; save again when it has finished")
        if state.run is None or state.project != project or state.run.solved.partial:
            state.running = True
            state.done.clear()
            # in this thread, and in full: the saved output and report are those of `stylegraft run`
            self._solve_job(project, reuse=False)
            if state.run is None or state.project != project:
                raise StylegraftError(f"the solve failed: {state.error or 'see the Run tab'}")
        self.folder.check(project.report_path(), what="report")
        save_project(project, project_path)
        written = [project_path]
        written += pipeline.write_outputs(state.run, project, project.resolve(project.target.motion))  # type: ignore[arg-type]
        style_path = self.folder.resolve(style_name or Path(project_name).with_suffix(".style.json").as_posix())
        save_style(state.style, style_path)  # type: ignore[arg-type]
        written.append(style_path)
        if preview:
            from ..html_report import FAST, preview_paths, write_previews

            for p in preview_paths(project):
                self.folder.check(p, what="preview")
            written += write_previews(state.run, project, FAST)
        rels = [self.folder.relative(p) for p in written]
        self.gui_saved.content = "Saved: " + ", ".join(f"`{r}`" for r in rels)
        self.show_note("saved " + ", ".join(rels))
        return written

    # -- derived display -----------------------------------------------------------------------
    def _changed(self) -> None:
        """After an edit: colours, arrows and the panel follow the draft."""
        self._setup_cache = None
        self._recolour()
        self._refresh_gui()
        if self.gui_live.value and self.solved.count and not self.solved.running:
            try:
                project = self.project()
            except StylegraftError:
                return
            if project != self.solved.project:  # selecting a group or mapping changes nothing to solve
                self.solve()

    def _recolour(self) -> None:
        with self._lock:
            self._recolour_locked()

    def _recolour_locked(self) -> None:
        colours = self.draft.colours()
        for slot, node in self.nodes.items():
            side: Side = SIDE_OF[slot]  # type: ignore[assignment]
            sk = node.view.motion.skeleton
            cols = np.tile(np.array(UNGROUPED, np.uint8), (sk.num_joints, 1))
            arrows = []
            groups = self.draft.groups(side)
            current = self.current[side]
            order = [n for n in groups if n != current] + ([current] if current in groups else [])
            for name in order:  # the current group is drawn last: its colour shows where groups overlap
                g = groups[name]
                rgb = colours[(side, name)]
                idx = [sk.index(j) for j in g.joints if j in sk.names]
                cols[idx] = rgb
                if "position" in g.features and not g.keep and len(idx) >= 2:
                    try:
                        grp = make_group(sk, name, g.joints, g.features, g.base, g.lead)
                    except StylegraftError:
                        continue
                    if grp.has_rv:
                        arrows.append((int(grp.base), int(grp.lead), rgb))  # type: ignore[arg-type]
            goals = self._goals() if slot == "target" else []
            node.set_colours(cols, arrows, goals)
        self._place_gizmo()

    def _alignment_setup(self) -> Setup | None:
        """The built problem of the current setup (for the aligned-RV overlay), or None."""
        try:
            project = self.project()
        except StylegraftError:
            return None
        if self._setup_cache is None or self._setup_cache[0] != project:
            style = self._style_for(project)
            setup = build_problem(style, self.clips["target"], project.target, project.mapping,
                                  project.timing, project.solve)
            self._setup_cache = (project, setup)
        return self._setup_cache[1]

    def _selected_links(self) -> list[Any]:
        if not getattr(self, "gui_show_align", None) or not self.gui_show_align.value:
            return []
        if self.mapping_index is None or self.mapping_index >= len(self.draft.mapping):
            return []
        try:
            setup = self._alignment_setup()
        except StylegraftError as exc:
            self.show_error(f"cannot show the alignment: {exc}")
            return []
        if setup is None:
            return []
        m = self.draft.mapping[self.mapping_index]
        return [lk for lk in setup.links if lk.source == m.source and lk.target in m.target
                and lk.position is not None]

    def _goals(self) -> list[tuple[int, np.ndarray, tuple[int, int, int]]]:
        view = self.views.get("target")
        if view is None:
            return []
        return [(int(lk.group.base), view.to_display(lk.position.target_world), GOAL_COLOUR)
                for lk in self._selected_links()]

    def _place_gizmo(self) -> None:
        links = self._selected_links()
        if not links or "target" not in self.nodes:
            if self._gizmo is not None:
                self._gizmo.remove()
                self._gizmo = None
            return
        m = self.draft.mapping[self.mapping_index]  # type: ignore[index]
        wxyz = quat.from_euler(np.radians(np.asarray(m.rotate, float)), "XYZ")
        where = self.nodes["target"].joint_position(int(links[0].group.base))
        if self._gizmo is None:
            self._gizmo = self.server.scene.add_transform_controls(
                "/alignment_gizmo", scale=0.25, disable_axes=True, disable_sliders=True,
                depth_test=False, wxyz=wxyz, position=where)
            self._gizmo.on_update(self._on_gizmo)
        else:
            self._syncing = True
            try:
                self._gizmo.wxyz = wxyz
                self._gizmo.position = where
            finally:
                self._syncing = False

    def _on_gizmo(self, event: Any) -> None:
        if self._syncing or event.client is None:
            return
        if getattr(event, "phase", "end") not in ("end", None):
            return
        angles = np.degrees(quat.to_euler(np.asarray(self._gizmo.wxyz, float), "XYZ"))
        self._act(self.edit_mapping)(rotate=[round(float(a), 2) for a in angles])

    # -- playback ------------------------------------------------------------------------------
    def duration(self) -> float:
        if "target" in self.clips:
            return self.clips["target"].duration
        return max((m.duration for m in self.clips.values()), default=1.0)

    def _update_time_range(self) -> None:
        d = max(self.duration(), TICK_S)
        self._syncing = True
        try:
            self.gui_time.max = round(d, 4)
            self.gui_time.step = 1.0 / 30.0
        finally:
            self._syncing = False

    def seek(self, time_s: float) -> None:
        with self._lock:
            self.time_s = float(time_s) % max(self.duration() + TICK_S, TICK_S)
            self._show_frames()

    def _show_frames(self) -> None:
        with self.server.atomic():
            for slot, node in self.nodes.items():
                node.show(node.view.frame_at(self._clip_time(slot, self.time_s)))

    def _play_loop(self) -> None:
        last = time.perf_counter()
        while not self._stop.is_set():
            now = time.perf_counter()
            dt, last = now - last, now
            if self.playing and self.nodes:
                with self._lock:
                    self.time_s = (self.time_s + dt * self.speed) % max(self.duration() + TICK_S, TICK_S)
                    try:
                        self._show_frames()
                        self._syncing = True
                        self.gui_time.value = round(min(self.time_s, self.gui_time.max), 3)
                    except Exception:  # noqa: BLE001 - a dropped frame must not stop playback
                        traceback.print_exc()
                    finally:
                        self._syncing = False
            self._stop.wait(TICK_S)

    # -- the panel -----------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large")
        self.gui_status = gui.add_markdown(f"Project folder: `{self.folder.root.name}`")
        with gui.add_folder("Playback"):
            self.gui_play = gui.add_checkbox("Play", True)
            self.gui_time = gui.add_slider("Time (s)", 0.0, 1.0, 1.0 / 30.0, 0.0)
            self.gui_speed = gui.add_slider("Speed", 0.1, 3.0, 0.1, 1.0)
            self.gui_in_place = gui.add_checkbox("In place", True)
        self.gui_play.on_update(lambda e: setattr(self, "playing", bool(self.gui_play.value)))
        self.gui_speed.on_update(lambda e: setattr(self, "speed", float(self.gui_speed.value)))
        self.gui_time.on_update(self._on_time)
        self.gui_in_place.on_update(self._act(lambda e=None: self._set_in_place(self.gui_in_place.value)))
        tabs = gui.add_tab_group()
        with tabs.add_tab("Load"):
            self._build_load_tab(gui)
        with tabs.add_tab("Groups"):
            self._build_groups_tab(gui)
        with tabs.add_tab("Mapping"):
            self._build_mapping_tab(gui)
        self._timing_tab = tabs.add_tab("Timing")
        with self._timing_tab:
            self._build_timing_tab(gui)
        with tabs.add_tab("Run"):
            self._build_run_tab(gui)
        with tabs.add_tab("Save"):
            self._build_save_tab(gui)

    def _on_time(self, event: Any) -> None:
        if self._syncing or event.client is None:
            return
        self.seek(float(self.gui_time.value))

    def _set_in_place(self, value: bool) -> None:
        self.in_place = bool(value)
        for slot in [s for s in SLOTS if s in self.clips]:
            self._set_clip(slot, self.clips[slot], like=self.views.get("target") if slot == "result" else None)
        self._show_frames()

    def _build_load_tab(self, gui: Any) -> None:
        self.gui_files = gui.add_dropdown("Folder file", (NONE,))
        self.gui_use_as = gui.add_button_group("Use file as", ("neutral", "stylized", "target"))
        self.gui_clip: dict[str, Any] = {slot: gui.add_text(label, "") for slot, label in CLIP_LABELS.items()}
        self.gui_target_anim = gui.add_text("Target animation", "", hint="glTF only: name or index")
        self.gui_load = gui.add_button("Load clips")
        self.gui_projects = gui.add_dropdown("Project file", (NONE,))
        self.gui_open = gui.add_button("Open project")
        self.gui_rescan = gui.add_button("Rescan folder")

        def use_as(event: Any) -> None:
            slot = {"neutral": "neutral", "stylized": "styled", "target": "target"}[event.target.value]
            if self.gui_files.value != NONE:
                self.gui_clip[slot].value = self.gui_files.value

        self.gui_use_as.on_click(use_as)
        self.gui_load.on_click(self._act(lambda e: self.load_clips(
            self.gui_clip["neutral"].value, self.gui_clip["styled"].value,
            self.gui_clip["target"].value, self.gui_target_anim.value.strip() or None)))
        self.gui_open.on_click(self._act(lambda e: self.open_project(self.gui_projects.value)
                                         if self.gui_projects.value != NONE
                                         else self.show_error("no project file picked")))
        self.gui_rescan.on_click(self._act(lambda e: self._refresh_gui()))

    def _build_groups_tab(self, gui: Any) -> None:
        gui.add_markdown("Click joints on a character to add them to (or remove them from) the "
                         "current group of its side. Colours follow the paper's Figure 6: a target "
                         "group takes the colour of the source group mapped onto it.")
        self.gui_side = gui.add_dropdown("Side", SIDES, initial_value="source")
        self.gui_group = gui.add_dropdown("Group", (NONE,))
        self.gui_group_name = gui.add_text("New group name", "")
        self.gui_new_group = gui.add_button("New group")
        self.gui_delete_group = gui.add_button("Delete group", color="red")
        self.gui_joint = gui.add_dropdown("Joint", (NONE,))
        self.gui_toggle = gui.add_button("Add/remove joint")
        self.gui_group_joints = gui.add_markdown("")
        self.gui_pos = gui.add_checkbox("Position feature", True)
        self.gui_amp = gui.add_checkbox("Amplitude feature", False)
        self.gui_base = gui.add_dropdown("RV base", (AUTO,))
        self.gui_lead = gui.add_dropdown("RV lead", (AUTO,))
        self.gui_use_window = gui.add_checkbox("Time window", False)
        self.gui_window = gui.add_vector2("Window (s)", (0.0, 1.0), step=0.05)
        self.gui_stiffness = gui.add_number("Group stiffness", 1.0, min=0.01, step=0.1)
        self.gui_stiff_joint = gui.add_dropdown("Stiffness joint", (NONE,))
        self.gui_joint_stiffness = gui.add_number("Joint stiffness", 1.0, min=0.01, step=0.1)
        self.gui_set_stiff = gui.add_button("Set joint stiffness")
        self.gui_keep = gui.add_checkbox("Keep original motion", False)
        self.gui_suggest = gui.add_button("Suggest groups and mapping")

        def side_changed(e: Any) -> None:
            if not self._syncing:
                self.side = self.gui_side.value
                self._refresh_gui()

        def group_changed(e: Any) -> None:
            if not self._syncing and self.gui_group.value != NONE:
                self.select_group(self.side, self.gui_group.value)

        def features(e: Any) -> None:
            if self._syncing:
                return
            feats = [f for f, on in (("position", self.gui_pos.value), ("amplitude", self.gui_amp.value)) if on]
            if not feats:
                raise ProjectError("a group needs at least one feature: position and/or amplitude")
            self.edit_group(self.side, features=feats)

        def rv(e: Any) -> None:
            if not self._syncing:
                self.edit_group(self.side, base=None if self.gui_base.value == AUTO else self.gui_base.value,
                                lead=None if self.gui_lead.value == AUTO else self.gui_lead.value)

        def window(e: Any) -> None:
            if not self._syncing:
                w = tuple(float(x) for x in self.gui_window.value)
                if self.gui_use_window.value and not 0 <= w[0] < w[1]:
                    raise ProjectError(f"the window {list(w)} is empty; the end must come after the start")
                self.edit_group(self.side, window=w if self.gui_use_window.value else None)

        def stiffness(e: Any) -> None:
            if not self._syncing:
                if not self.gui_stiffness.value > 0:
                    raise ProjectError("stiffness must be > 0")
                self.edit_group(self.side, stiffness=float(self.gui_stiffness.value))

        def joint_stiffness(e: Any) -> None:
            name = self.current[self.side]
            joint = self.gui_stiff_joint.value
            if name is None or joint == NONE:
                raise ProjectError("pick a group and one of its joints first")
            g = self.draft.groups(self.side)[name]
            if not self.gui_joint_stiffness.value > 0:
                raise ProjectError("stiffness must be > 0")
            stiff = dict(g.stiffness) if isinstance(g.stiffness, dict) else {j: float(g.stiffness) for j in g.joints}
            stiff[joint] = float(self.gui_joint_stiffness.value)
            self.edit_group(self.side, stiffness=stiff)

        def keep(e: Any) -> None:
            if not self._syncing:
                if self.side != "target" and self.gui_keep.value:
                    self.gui_keep.value = False
                    raise ProjectError("keep only applies to target groups")
                self.edit_group(self.side, keep=bool(self.gui_keep.value))

        act = self._act
        self.gui_side.on_update(act(side_changed))
        self.gui_group.on_update(act(group_changed))
        self.gui_new_group.on_click(act(lambda e: self.new_group(self.side, self.gui_group_name.value)))
        self.gui_delete_group.on_click(act(lambda e: self.delete_group(self.side, self.current[self.side])
                                           if self.current[self.side] else None))
        self.gui_toggle.on_click(act(lambda e: self.toggle_joint(self.side, self.gui_joint.value)
                                     if self.gui_joint.value != NONE else None))
        for h in (self.gui_pos, self.gui_amp):
            h.on_update(act(features))
        for h in (self.gui_base, self.gui_lead):
            h.on_update(act(rv))
        for h in (self.gui_use_window, self.gui_window):
            h.on_update(act(window))
        self.gui_stiffness.on_update(act(stiffness))
        self.gui_set_stiff.on_click(act(joint_stiffness))
        self.gui_keep.on_update(act(keep))
        self.gui_suggest.on_click(act(lambda e: self.suggest()))

    def _build_mapping_tab(self, gui: Any) -> None:
        self.gui_map_source = gui.add_dropdown("Source group", (NONE,))
        self.gui_map_target = gui.add_dropdown("Target group", (NONE,))
        self.gui_map = gui.add_button("Map")
        self.gui_unmap = gui.add_button("Unmap")
        self.gui_mappings = gui.add_markdown("")
        self.gui_mapping = gui.add_dropdown("Mapping", (NONE,))
        self.gui_mirror = gui.add_checkbox("Mirror", False)
        self.gui_mode = gui.add_dropdown("Mode", ("replace", "delta"), initial_value="replace")
        self.gui_align = gui.add_dropdown("Align", ("neutral", "rest"), initial_value="neutral")
        self.gui_posture = gui.add_dropdown("Posture", ("clip", "sampled"), initial_value="clip",
                                            hint="held posture: the whole stylized clip's, or the sampled frames'")
        self.gui_phase = gui.add_number("Phase (s)", 0.0, step=0.05)
        self.gui_weight = gui.add_number("Weight", 1.0, min=0.01, step=0.1)
        self.gui_rotate = gui.add_vector3("Rotate (deg)", (0.0, 0.0, 0.0), step=1.0)
        self.gui_show_align = gui.add_checkbox("Show alignment", False,
                                               hint="aligned source RV (dark) over the target's, with a rotation gizmo")

        def pick(e: Any) -> None:
            if not self._syncing and self.gui_mapping.value != NONE:
                self.mapping_index = int(self.gui_mapping.value.split(":")[0])
                self._changed()
                self._plot_timing()

        def edit(e: Any) -> None:
            if not self._syncing:
                self.edit_mapping(mirror=bool(self.gui_mirror.value), mode=self.gui_mode.value,
                                  align=self.gui_align.value, posture=self.gui_posture.value,
                                  phase=float(self.gui_phase.value),
                                  weight=float(self.gui_weight.value),
                                  rotate=[float(x) for x in self.gui_rotate.value])
                self._plot_timing()  # the phase shifts the source curve

        act = self._act
        self.gui_map.on_click(act(lambda e: self.map_groups(self.gui_map_source.value, self.gui_map_target.value)))
        self.gui_unmap.on_click(act(lambda e: self.unmap_groups(self.gui_map_source.value, self.gui_map_target.value)))
        self.gui_mapping.on_update(act(pick))
        for h in (self.gui_mirror, self.gui_mode, self.gui_align, self.gui_posture, self.gui_phase,
                  self.gui_weight, self.gui_rotate):
            h.on_update(act(edit))
        self.gui_show_align.on_update(act(lambda e: self._recolour()))

    def _build_timing_tab(self, gui: Any) -> None:
        self.gui_timing_mode = gui.add_dropdown("Timing mode", ("dtw", "cycle", "scale"), initial_value="dtw")
        self.gui_scale = gui.add_slider("Scale", 0.25, 4.0, 0.01, 1.0)
        self.gui_offset = gui.add_slider("Offset (s)", 0.0, 10.0, 0.01, 0.0)
        self.gui_cyclic = gui.add_dropdown("Cyclic", ("auto", "true", "false"), initial_value="auto")
        self.gui_neutral_timing = gui.add_dropdown("Neutral alignment", ("dtw", "cycle", "scale"), initial_value="dtw")
        self.gui_auto_align = gui.add_button("Auto align")
        self.gui_plot_btn = gui.add_button("Plot timing")
        self.gui_timing_note = gui.add_markdown("")
        empty = np.zeros(2)
        self.gui_rv_plot = gui.add_uplot(
            (np.array([0.0, 1.0]), empty, empty),
            (T_AXIS, {"label": "target RV (deg)", "stroke": TARGET_INK, "width": 2},
             {"label": "source RV (deg)", "stroke": SOURCE_INK, "width": 2, "dash": [6, 3]}),
            scales=SECONDS, title="RV angle from start: pick a mapping", aspect=1.8)
        self.gui_contacts = self._contact_plot([], [])
        self.gui_plot = gui.add_uplot(
            (np.array([0.0, 1.0]), empty, empty, empty, empty),
            (T_AXIS, {"label": "target height", "stroke": TARGET_INK},
             {"label": "source height", "stroke": SOURCE_INK},
             {"label": "target speed", "stroke": "#8fb8ec", "dash": [4, 4]},
             {"label": "source speed", "stroke": "#f0a0a6", "dash": [4, 4]}),
            scales=SECONDS, title="gait: target vs time-mapped stylized source", aspect=1.8)

        def edit(e: Any) -> None:
            if not self._syncing:
                cyc = {"auto": "auto", "true": True, "false": False}[self.gui_cyclic.value]
                slid = e.target in (self.gui_scale, self.gui_offset)  # the sliders are mode scale's
                self.edit_timing(mode="scale" if slid else self.gui_timing_mode.value,
                                 scale=float(self.gui_scale.value),
                                 offset=float(self.gui_offset.value), cyclic=cyc,
                                 neutral=self.gui_neutral_timing.value)
                self._plot_timing()

        act = self._act
        for h in (self.gui_timing_mode, self.gui_scale, self.gui_offset, self.gui_cyclic, self.gui_neutral_timing):
            h.on_update(act(edit))
        self.gui_auto_align.on_click(act(lambda e: (self.auto_align(), self._plot_timing())))
        self.gui_plot_btn.on_click(act(lambda e: self._plot_timing()))

    def _build_run_tab(self, gui: Any) -> None:
        self.gui_feet = gui.add_dropdown("Feet", ("auto", "none"), initial_value="auto")
        self.gui_root = gui.add_dropdown("Root", ("locked", "rotate"), initial_value="locked")
        self.gui_scope = gui.add_dropdown("Scope", ("group", "body"), initial_value="group")
        self.gui_levels = gui.add_slider("Levels", 1, 10, 1, 6)
        self.gui_outside = gui.add_number("Stiffness outside groups", 10.0, min=0.01, step=1.0)
        self.gui_solve = gui.add_button("Solve", color="green")
        self.gui_progress = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.gui_live = gui.add_checkbox("Re-solve after edits", False)
        self.gui_report = gui.add_markdown("Not solved yet.")

        def edit(e: Any) -> None:
            if self._syncing:
                return
            self.draft.solve = edit_spec(self.draft.solve, root=self.gui_root.value, scope=self.gui_scope.value,
                                         levels=int(self.gui_levels.value),
                                         stiffness_outside=float(self.gui_outside.value))
            if isinstance(self.draft.feet, str) or self.gui_feet.value == "none":
                self.draft.feet = self.gui_feet.value
            self._changed()

        act = self._act
        for h in (self.gui_feet, self.gui_root, self.gui_scope, self.gui_levels, self.gui_outside):
            h.on_update(act(edit))
        self.gui_solve.on_click(act(lambda e: self.solve()))

    def _build_save_tab(self, gui: Any) -> None:
        self.gui_project_name = gui.add_text("Project file name", "project.yaml")
        self.gui_output = gui.add_text("Output file", "")
        self.gui_style_name = gui.add_text("Style file", "")
        self.gui_preview = gui.add_checkbox("Preview video and HTML report", False)
        self.gui_save = gui.add_button("Save")
        self.gui_saved = gui.add_markdown("")
        self.gui_save.on_click(self._act(lambda e: self.save(
            self.gui_project_name.value.strip(), self.gui_output.value.strip() or None,
            self.gui_style_name.value.strip() or None, bool(self.gui_preview.value))))

    def _refresh_gui(self) -> None:
        """Options and values of the panel from the draft (without firing the edit callbacks)."""
        self._syncing = True
        try:
            self._refresh_load()
            self._refresh_groups()
            self._refresh_mapping()
            self._refresh_settings()
        finally:
            self._syncing = False

    def _refresh_load(self) -> None:
        files = self.folder.motion_files()
        self.gui_files.options = tuple(files) or (NONE,)
        projects = self.folder.project_files()
        self.gui_projects.options = tuple(projects) or (NONE,)
        for slot, handle in self.gui_clip.items():
            rel = getattr(self.draft, slot)
            if rel:
                handle.value = rel
        if self.draft.target_animation:
            self.gui_target_anim.value = self.draft.target_animation

    def _refresh_groups(self) -> None:
        side = self.side
        self.gui_side.value = side
        groups = self.draft.groups(side)
        name = self.current[side]
        self.gui_group.options = tuple(groups) or (NONE,)
        self.gui_group.value = name if name in groups else (next(iter(groups), NONE))
        slot = "neutral" if side == "source" else "target"
        joints = self.clips[slot].skeleton.names if slot in self.clips else ()
        self.gui_joint.options = tuple(joints) or (NONE,)
        g = groups.get(name) if name else None
        if g is None:
            self.gui_group_joints.content = "No group selected."
            return
        colour = self.draft.colours()[(side, name)]  # type: ignore[index]
        swatch = f"<span style='color: rgb{colour}'>■</span>"
        listing = ", ".join(_md(j) for j in g.joints) or "no joints yet: click joints on the character"
        self.gui_group_joints.content = f"{swatch} **{_md(side)} group {_md(name)}**: {listing}"
        self.gui_pos.value = "position" in g.features
        self.gui_amp.value = "amplitude" in g.features
        options = (AUTO, *g.joints)
        self.gui_base.options = options
        self.gui_lead.options = options
        self.gui_base.value = g.base if g.base in g.joints else AUTO
        self.gui_lead.value = g.lead if g.lead in g.joints else AUTO
        self.gui_use_window.value = g.window is not None
        if g.window is not None:
            self.gui_window.value = tuple(float(x) for x in g.window)
        self.gui_stiffness.value = float(g.stiffness) if not isinstance(g.stiffness, dict) else 1.0
        self.gui_stiff_joint.options = tuple(g.joints) or (NONE,)
        if g.joints:
            self.gui_joint_stiffness.value = g.stiffness_of(self.gui_stiff_joint.value) \
                if self.gui_stiff_joint.value in g.joints else g.stiffness_of(g.joints[0])
        self.gui_keep.value = g.keep

    def _refresh_mapping(self) -> None:
        d = self.draft
        self.gui_map_source.options = tuple(d.source_groups) or (NONE,)
        self.gui_map_target.options = tuple(d.target_groups) or (NONE,)
        if self.current["source"] in d.source_groups:
            self.gui_map_source.value = self.current["source"]
        if self.current["target"] in d.target_groups:
            self.gui_map_target.value = self.current["target"]
        labels = [f"{i}: {m.source} → {', '.join(m.target)}" for i, m in enumerate(d.mapping)]
        self.gui_mappings.content = ("**Mappings**  \n" + "  \n".join(_md(x) for x in labels)) if labels \
            else "No mappings yet."
        self.gui_mapping.options = tuple(labels) or (NONE,)
        i = self.mapping_index
        if i is None or i >= len(d.mapping):
            return
        self.gui_mapping.value = labels[i]
        m = d.mapping[i]
        self.gui_mirror.value = m.mirror
        self.gui_mode.value = m.mode
        self.gui_align.value = m.align
        self.gui_posture.value = m.posture
        self.gui_phase.value = float(m.phase if not isinstance(m.phase, list) else m.phase[0])
        self.gui_weight.value = float(m.weight)
        self.gui_rotate.value = tuple(float(x) for x in m.rotate)

    def _refresh_settings(self) -> None:
        t, s = self.draft.timing, self.draft.solve
        self.gui_timing_mode.value = t.mode
        self.gui_scale.value = float(np.clip(t.scale, 0.25, 4.0))
        self.gui_offset.value = float(np.clip(t.offset, 0.0, 10.0))
        self.gui_cyclic.value = {True: "true", False: "false"}.get(t.cyclic, "auto")  # type: ignore[arg-type]
        self.gui_neutral_timing.value = t.neutral
        self.gui_root.value = s.root
        self.gui_scope.value = s.scope
        self.gui_levels.value = s.levels
        self.gui_outside.value = float(s.stiffness_outside)
        self.gui_feet.value = self.draft.feet if isinstance(self.draft.feet, str) else "auto"
        if self.draft.target and not self.gui_output.value:
            self.gui_output.value = self.draft.default_output()


def serve(path: str | Path | None = None, host: str = "127.0.0.1", port: int = 8080) -> Studio:
    """Start a studio on a project folder, or on a project file (its folder, the file opened)."""
    path = Path(path or ".")
    if path.suffix.lower() in (".yaml", ".yml"):
        if not path.is_file():
            raise PathRefused(f"{path}: no such project file")
        return Studio(path.resolve().parent, project_file=path.name, host=host, port=port)
    return Studio(path, host=host, port=port)
