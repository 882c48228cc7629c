"""``stylegraft demo``: the paper's examples on data bundled with the package.

Sad human → dragon, angry human → the real skinned T-Rex (written back as .glb with its mesh),
proud human → three-headed creature, tired human → snake, angry human → a human with another
skeleton, the spider (the paper's failure case, solved with ``root: rotate``) and a sad Fox
(.glb, mesh kept). Each example is written as an ordinary project YAML beside its outputs, so a
user can open, edit and re-run it with ``stylegraft run``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .creatures import make_creature
from .io import save_motion
from .project import load_project, project_from_dict, save_project

HUMAN_HEAD = {"joints": ["Chest", "Neck", "Head"], "features": ["position"]}
HUMAN_ARM_L = {"joints": ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"], "features": ["position", "amplitude"]}
HUMAN_ARM_R = {"joints": ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"], "features": ["position", "amplitude"]}
HUMAN_SWING_L = {"joints": ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"], "features": ["amplitude"]}
HUMAN_SWING_R = {"joints": ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"], "features": ["amplitude"]}
HUMAN_REACH_L = {"joints": ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"], "features": ["position"]}
HUMAN_REACH_R = {"joints": ["Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"], "features": ["position"]}
HUMAN_TORSO = {"joints": ["Hips", "Spine", "Chest", "Neck", "Head"], "features": ["position"]}


def _chain(prefix: str, first: int, last: int, width: int = 0) -> list[str]:
    return [f"{prefix}{i:0{width}d}" for i in range(first, last + 1)]


@dataclass(frozen=True)
class Example:
    """One demo example: a style clip, a target and the setup of the paper's figure."""

    name: str
    style: str  # Bandai walk style
    target: str  # creature name, or a bundled .glb file name
    source_groups: dict[str, Any]
    target_groups: dict[str, Any]
    mapping: list[dict[str, Any]]
    animation: str | None = None
    solve: dict[str, Any] | None = None
    timing: dict[str, Any] | None = None
    output: str = "bvh"


EXAMPLES = [
    Example(
        "sad-dragon", "sad", "dragon",
        {"head": HUMAN_HEAD, "swing_L": HUMAN_SWING_L, "swing_R": HUMAN_SWING_R, "torso": HUMAN_TORSO},
        {"head": {"joints": _chain("Neck", 8, 14) + ["Head"]},
         "wing_L": {"joints": ["Wing_L_UpperArm", "Wing_L_Forearm", "Wing_L_Hand"], "features": ["amplitude"]},
         "wing_R": {"joints": ["Wing_R_UpperArm", "Wing_R_Forearm", "Wing_R_Hand"], "features": ["amplitude"]},
         "tail": {"joints": _chain("Tail", 1, 16, 2)}},
        [{"source": "head", "target": "head"},
         {"source": "swing_L", "target": "wing_L"},
         {"source": "swing_R", "target": "wing_R"},
         {"source": "torso", "target": "tail", "mode": "delta"}],
    ),
    Example(
        "angry-trex", "angry", "t-rex.glb",
        {"head": HUMAN_HEAD, "arm_L": HUMAN_ARM_L, "arm_R": HUMAN_ARM_R},
        {"head": {"joints": ["Shoulders", "Neck", "Head"]},
         "arm_L": {"joints": ["FrontLeg.L", "FrontUpLeg.L", "FrontLowLeg.L", "FrontFoot.L"]},
         "arm_R": {"joints": ["FrontLeg.R", "FrontUpLeg.R", "FrontLowLeg.R", "FrontFoot.R"]}},
        [{"source": "head", "target": "head"},
         {"source": "arm_L", "target": "arm_L"},
         {"source": "arm_R", "target": "arm_R"}],
        animation="Walk", output="glb",
    ),
    Example(
        "proud-three-headed", "proud", "three-headed",
        {"head": HUMAN_HEAD, "swing_L": HUMAN_SWING_L, "swing_R": HUMAN_SWING_R, "torso": HUMAN_TORSO},
        {"head_L": {"joints": [f"Neck{i}_L" for i in range(3, 7)] + ["Head_L"]},
         "head_M": {"joints": [f"Neck{i}_M" for i in range(3, 7)] + ["Head_M"]},
         "head_R": {"joints": [f"Neck{i}_R" for i in range(3, 7)] + ["Head_R"]},
         "arm_L": {"joints": ["Clavicle_L", "Arm_L_Upper", "Arm_L_Lower"], "features": ["amplitude"]},
         "arm_R": {"joints": ["Clavicle_R", "Arm_R_Upper", "Arm_R_Lower"], "features": ["amplitude"]},
         "torso": {"joints": ["Spine1", "Spine2", "Spine3", "Spine4"]}},
        [{"source": "head", "target": ["head_L", "head_M", "head_R"], "phase": [0.0, 0.25, 0.5]},
         {"source": "swing_L", "target": "arm_L"},
         {"source": "swing_R", "target": "arm_R"},
         {"source": "torso", "target": "torso", "mode": "delta"}],
    ),
    Example(
        "tired-snake", "tired", "snake",
        {"torso": HUMAN_TORSO},
        {"body": {"joints": _chain("Spine", 1, 40, 2) + _chain("Tail", 1, 11, 2)}},
        [{"source": "torso", "target": "body", "mode": "delta"}],
    ),
    Example(
        "angry-human", "angry", "human",
        # The arms carry the anger as angle amplitude (§4.4: anger extends the swing, 1.5-1.9x
        # here). Copying the angry arms' positions instead is 1.71x as jerky as the target's
        # input, because the angry clip itself is 2.37x as jerky as the neutral one.
        {"head": HUMAN_HEAD, "arm_L": HUMAN_SWING_L, "arm_R": HUMAN_SWING_R, "torso": HUMAN_TORSO},
        {"head": {"joints": ["spine_03", "neck_01", "head"]},
         "arm_l": {"joints": ["clavicle_l", "upperarm_l", "lowerarm_l", "hand_l"], "features": ["amplitude"]},
         "arm_r": {"joints": ["clavicle_r", "upperarm_r", "lowerarm_r", "hand_r"], "features": ["amplitude"]},
         "torso": {"joints": ["pelvis", "spine_01", "spine_02", "spine_03"]}},
        [{"source": "head", "target": "head"},
         {"source": "arm_L", "target": "arm_l"},
         {"source": "arm_R", "target": "arm_r"},
         {"source": "torso", "target": "torso", "mode": "delta"}],
    ),
    Example(
        "sad-spider", "sad", "spider",
        {"head": HUMAN_HEAD, "torso": HUMAN_TORSO},
        {"head": {"joints": ["Root", "Head", "Fang_L"]}},
        [{"source": "head", "target": "head"}],
        solve={"root": "rotate", "root_stiffness": 1.0},
    ),
    Example(
        "sad-fox", "sad", "Fox.glb",
        {"head": HUMAN_HEAD, "torso": HUMAN_TORSO},
        {"head": {"joints": ["b_Neck_04", "b_Head_05"]},
         "tail": {"joints": ["b_Tail01_012", "b_Tail02_013", "b_Tail03_014"]}},
        [{"source": "head", "target": "head"},
         {"source": "torso", "target": "tail", "mode": "delta"}],
        animation="Walk", output="glb",
    ),
]


def data_path(*parts: str) -> Path:
    """A file bundled in the package (``stylegraft/data``)."""
    return Path(str(resources.files("stylegraft").joinpath("data", *parts)))


def bandai_clip(style: str) -> Path:
    return data_path("bandai", f"dataset-1_walk_{style}_001.bvh")


def write_example_project(ex: Example, folder: Path) -> Path:
    """Write the example's inputs (generated creatures) and project YAML into ``folder``."""
    folder = folder.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    if ex.target.endswith(".glb"):
        target = data_path("creatures", ex.target)
    else:
        target = folder / f"{ex.target}_neutral.bvh"
        if not target.exists():
            save_motion(make_creature(ex.target), target)
    data = {
        "source": {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(ex.style)),
                   "groups": ex.source_groups},
        "target": {"motion": str(target), "groups": ex.target_groups,
                   **({"animation": ex.animation} if ex.animation else {})},
        "mapping": ex.mapping,
        "timing": ex.timing or {"mode": "cycle"},
        "solve": ex.solve or {},
        "output": str(folder / f"{ex.name}.{ex.output}"),
    }
    project = project_from_dict(data, base_dir=folder, name=ex.name)
    path = folder / f"{ex.name}.yaml"
    save_project(project, path)
    return path


def example_projects(folder: Path, names: list[str] | None = None) -> list[tuple[Example, Any]]:
    """(example, loaded project) for each selected example, written into ``folder``."""
    chosen = [e for e in EXAMPLES if names is None or e.name in names]
    return [(ex, load_project(write_example_project(ex, folder))) for ex in chosen]
