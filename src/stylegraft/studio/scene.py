"""The 3D view: each clip drawn as a bone figure with clickable joints, glTF ones in their skin.

A :class:`ClipView` holds a clip's world joint positions (from :func:`stylegraft.kinematics.forward`)
put into display space — scaled so every character has about the same size, optionally held in
place, and stood at its own slot along the x axis. A :class:`CharacterNode` owns the viser scene
nodes of one slot: bone segments, one batched mesh of joint spheres (a click reports the joint as
the instance index), group-coloured joints, representative-vector arrows and a label; for a glTF
character also its skinned mesh, semi-transparent so the joints' group colours show through, posed
by viser's skinning from the bone transforms of :class:`SkinPose`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
import viser

from .. import quat
from ..groups import body_root
from ..io.gltf import SkinnedMesh
from ..kinematics import forward
from ..motion import Motion
from .state import UNGROUPED, Rgb

SLOT_SPACING = 1.6  # display units between characters
DISPLAY_SIZE = 1.0  # a character's height in display units (half its length if it is flat)
_SPHERE = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
MESH_COLOUR = (214, 190, 160)
MESH_OPACITY = 0.5  # the joints inside, and their group colours, stay visible


@dataclass(frozen=True, eq=False)
class ClipView:
    """One clip in display space: ``pos [F, J, 3]`` joint positions, ``scale`` file units -> display."""

    motion: Motion
    pos: np.ndarray
    scale: float
    radius: float
    turn: np.ndarray  # [3, 3] yaw from the file's world frame to the display frame

    @classmethod
    def of(cls, motion: Motion, in_place: bool = True, scale: float | None = None,
           turn: np.ndarray | None = None) -> ClipView:
        """``scale`` and ``turn`` (a [3, 3] yaw) default to this clip's own: its height becomes
        ``DISPLAY_SIZE`` and its walking direction +z, so characters stand side by side."""
        pos = forward(motion)[1]
        root = body_root(motion)
        body = motion.skeleton.subtree(root)
        if scale is None:
            extent = np.ptp(pos[0, body], axis=0)
            size = max(float(extent[1]), 0.5 * float(extent.max()))  # height, unless very flat
            scale = DISPLAY_SIZE / size if size > 0 else 1.0
        if turn is None:
            turn = _facing_z(pos[:, root])
        disp = (pos * scale) @ turn.T
        if in_place:
            disp[:, :, [0, 2]] -= disp[:, root : root + 1, [0, 2]]
        else:
            disp[:, :, [0, 2]] -= disp[:1, root : root + 1, [0, 2]]
        disp[:, :, 1] -= disp[0, body, 1].min()  # stand on the grid
        above = np.setdiff1d(np.arange(motion.skeleton.num_joints), body)
        disp[:, above] = disp[:, root : root + 1]  # static dummy roots: drawn at the body root
        parents = motion.skeleton.parents
        bones = np.linalg.norm(disp[0, 1:] - disp[0, parents[1:]], axis=-1)
        bones = bones[bones > 1e-6]
        radius = float(np.clip(0.3 * np.median(bones), 0.006, 0.03)) if len(bones) else 0.02
        return cls(motion, disp.astype(np.float32), float(scale), radius, turn)

    def to_display(self, vec_world: np.ndarray) -> np.ndarray:
        """Directions ``[..., 3]`` in the file's world frame -> display frame."""
        return (np.asarray(vec_world) * self.scale) @ self.turn.T

    @property
    def num_frames(self) -> int:
        return self.motion.num_frames

    def frame_at(self, time_s: float) -> int:
        """The frame shown at clip time ``time_s`` (looped)."""
        return round(time_s * self.motion.fps) % self.num_frames


@dataclass(frozen=True, eq=False)
class SkinPose:
    """A skinned mesh in a :class:`ClipView`'s display space, with its bones posed per frame.

    The view maps the file's world to the display by ``to_display`` plus a per-frame shift (the
    in-place hold); applied to the bind vertices and to every joint transform it keeps viser's
    skinning ``pose @ inv(bind)`` equal to the skinned file mesh, displayed.
    """

    vertices: np.ndarray  # [V, 3] bind vertices, display frame (shifted as frame 0)
    faces: np.ndarray  # [T, 3]
    weights: np.ndarray  # [V, J] dense skin weights, one column per skeleton joint
    bind_wxyz: np.ndarray  # [J, 4]
    bind_pos: np.ndarray  # [J, 3]
    wxyz: np.ndarray  # [F, J, 4] bone rotations per frame, display frame
    pos: np.ndarray  # [F, J, 3] bone positions per frame, display frame

    @classmethod
    def of(cls, view: ClipView, mesh: SkinnedMesh) -> SkinPose:
        rot_world, pos_world = forward(view.motion)
        root = body_root(view.motion)
        shift = view.pos[:, root] - view.to_display(pos_world[:, root])  # [F, 3]
        turn = quat.from_matrix(view.turn)
        weights = np.zeros((mesh.num_vertices, view.motion.skeleton.num_joints), np.float32)
        np.add.at(weights, (np.arange(mesh.num_vertices)[:, None], mesh.joints), mesh.weights)
        return cls(
            (view.to_display(mesh.positions) + shift[0]).astype(np.float32), mesh.faces, weights,
            quat.mul(turn, mesh.bind_rot), view.to_display(mesh.bind_pos) + shift[0],
            quat.mul(turn, rot_world).astype(np.float32),
            (view.to_display(pos_world) + shift[:, None]).astype(np.float32))


def _facing_z(root_path: np.ndarray) -> np.ndarray:
    """[3, 3] yaw about +y that turns the clip's overall walking direction to +z."""
    travel = root_path[-1] - root_path[0]
    if np.hypot(travel[0], travel[2]) < 1e-9 * (1.0 + np.abs(root_path).max()):
        return np.eye(3)
    a = np.arctan2(travel[0], travel[2])
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


class CharacterNode:
    """The scene nodes of one character slot."""

    def __init__(self, server: viser.ViserServer, slot: str, title: str, index: int,
                 view: ClipView, on_joint: Callable[[str, int], None],
                 mesh: SkinnedMesh | None = None) -> None:
        self.server = server
        self.slot = slot
        self.view = view
        self.frame = 0
        root = f"/characters/{slot}"
        self.root = root
        parents = view.motion.skeleton.parents
        self._bone_child = np.arange(1, len(parents))
        self._bone_parent = parents[1:]
        j = view.motion.skeleton.num_joints
        self.colours = np.tile(np.array(UNGROUPED, np.uint8), (j, 1))
        self.arrows: list[tuple[int, int, Rgb]] = []
        self.goals: list[tuple[int, np.ndarray, Rgb]] = []  # (base joint, [F, 3] display RV, colour)
        self.frame_node = server.scene.add_frame(root, show_axes=False,
                                                 position=(index * SLOT_SPACING, 0.0, 0.0))
        p = view.pos[0]
        self.bones = server.scene.add_line_segments(
            f"{root}/bones", self._segments(p), (90, 90, 100), thickness=view.radius * 0.5)
        self.joints = server.scene.add_batched_meshes_simple(
            f"{root}/joints", _SPHERE.vertices, _SPHERE.faces,
            batched_wxyzs=np.tile(np.array([1.0, 0, 0, 0], np.float32), (j, 1)),
            batched_positions=p, batched_scales=np.full(j, view.radius, np.float32),
            batched_colors=self.colours, lod="off", cast_shadow=False, receive_shadow=False)
        self.joints.on_click(lambda ev: on_joint(slot, int(ev.instance_index))
                             if ev.instance_index is not None else None)
        self.label = server.scene.add_label(f"{root}/label", title,
                                            position=(0.0, float(view.pos[0, :, 1].max()) + 0.15, 0.0))
        self.rv_node = None
        self.goal_node = None
        self.skin = SkinPose.of(view, mesh) if mesh is not None else None
        self.mesh = None if self.skin is None else server.scene.add_mesh_skinned(
            f"{root}/mesh", self.skin.vertices, self.skin.faces, bone_wxyzs=self.skin.bind_wxyz,
            bone_positions=self.skin.bind_pos, skin_weights=self.skin.weights, color=MESH_COLOUR,
            opacity=MESH_OPACITY, side="double", cast_shadow=False, receive_shadow=False)
        self._pose_mesh()

    def _segments(self, p: np.ndarray) -> np.ndarray:
        return np.stack([p[self._bone_parent], p[self._bone_child]], axis=1)

    def show(self, frame: int) -> None:
        """Pose every node at ``frame``."""
        self.frame = frame % self.view.num_frames
        p = self.view.pos[self.frame]
        self.bones.points = self._segments(p)
        self.joints.batched_positions = p
        self._pose_mesh()
        self._draw_arrows(p)

    def _pose_mesh(self) -> None:
        """Bone transforms of the shown frame (a loop over joints: viser sets bones one by one)."""
        if self.mesh is None or self.skin is None:
            return
        wxyz, pos = self.skin.wxyz[self.frame], self.skin.pos[self.frame]
        for bone, q, t in zip(self.mesh.bones, wxyz, pos):
            bone.wxyz = q
            bone.position = t

    def set_colours(self, colours: np.ndarray, arrows: list[tuple[int, int, Rgb]],
                    goals: list[tuple[int, np.ndarray, Rgb]] | None = None) -> None:
        """Joint colours ``[J, 3]``, RV arrows (base, lead, colour) and aligned-RV goal arrows."""
        self.colours = np.asarray(colours, np.uint8)
        self.joints.batched_colors = self.colours
        scales = np.full(len(colours), self.view.radius, np.float32)
        scales[(self.colours != np.array(UNGROUPED, np.uint8)).any(axis=1)] *= 1.6
        self.joints.batched_scales = scales
        self.arrows = list(arrows)
        self.goals = list(goals or [])
        self._draw_arrows(self.view.pos[self.frame], rebuild=True)

    def _draw_arrows(self, p: np.ndarray, rebuild: bool = False) -> None:
        r = self.view.radius
        pts = np.array([[p[b], p[lead]] for b, lead, _ in self.arrows], np.float32).reshape(-1, 2, 3)
        rebuild_rv = rebuild or (self.rv_node is not None and len(pts) != len(self.rv_node.points))
        self.rv_node = self._arrow_node(self.rv_node, "rv", pts, [c for _, _, c in self.arrows],
                                        rebuild_rv, 0.5 * r, 1.3 * r, 3.0 * r)
        gpts = np.array([[p[b], p[b] + g[self.frame % len(g)]] for b, g, _ in self.goals],
                        np.float32).reshape(-1, 2, 3)
        self.goal_node = self._arrow_node(self.goal_node, "goal", gpts, [c for _, _, c in self.goals],
                                          rebuild, 0.35 * r, 1.0 * r, 3.0 * r)

    def _arrow_node(self, node: Any, name: str, pts: np.ndarray, colours: list[Rgb], rebuild: bool,
                    shaft: float, head: float, head_length: float) -> Any:
        """Move an arrows node to ``pts``; made (again) when missing or when ``rebuild``."""
        if rebuild and node is not None:
            node.remove()
            node = None
        if not len(pts):
            return node
        if node is None:
            return self.server.scene.add_arrows(f"{self.root}/{name}", pts, np.array(colours, np.uint8),
                                                shaft_radius=shaft, head_radius=head, head_length=head_length)
        node.points = pts
        return node

    def joint_position(self, joint: int) -> np.ndarray:
        """World (scene) position of ``joint`` at the shown frame."""
        return self.view.pos[self.frame, joint] + np.asarray(self.frame_node.position)

    def remove(self) -> None:
        if self.mesh is not None:
            self.mesh.remove()
        self.frame_node.remove()
