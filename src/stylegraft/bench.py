"""``stylegraft bench``: the paper's Table 1 reproduced on the test creatures, and scaling series.

Each Table 1 row is one :class:`Case`: a creature (:func:`~stylegraft.creatures.make_creature`)
with exactly the paper's joint count, frame count, number of groups (GBPs) and number of distinct
joints inside them, a bundled Bandai style (sad, angry, proud, tired, angry) and a mapping from
human source groups. A run is the whole transfer without file I/O, timed per stage:

* ``extract``: :func:`~stylegraft.transfer.extract_style` (§4, source features),
* ``constraints``: :func:`~stylegraft.transfer.build_problem` (§5.1–5.2, feet),
* ``solve``: :func:`~stylegraft.transfer.transfer` (§5.3).

The clips are parsed and the creature generated once, before any timing. ``seconds`` is the
median over the repeats of the sum of the three stages; the stage medians are reported too. The
constraint error comes from :func:`~stylegraft.report.quality_report` of the last run: the worst
group's mean and the worst frame's positional error, relative to the target RV length.

``edit_loop_seconds`` measures the studio's edit loop: the style and the built problem are kept,
one target group's stiffness is changed in ``setup.problem.stiffness`` and only the solve runs.

``scaling`` runs each point in a fresh Python process so that its peak resident memory
(``ru_maxrss`` of that process) belongs to that point alone.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from . import quat
from .creatures import make_creature
from .demo import (
    HUMAN_HEAD,
    HUMAN_REACH_L,
    HUMAN_REACH_R,
    HUMAN_SWING_L,
    HUMAN_SWING_R,
    HUMAN_TORSO,
    bandai_clip,
)
from .features import Style
from .io import load_motion
from .motion import Motion
from .project import Project, project_from_dict
from .report import quality_report
from .skeleton import Skeleton
from .solve import SolveResult
from .transfer import Setup, build_problem, extract_style, retransfer, transfer

ERROR_MEAN_TARGET = 0.01  # the pipeline's constraint targets (solve.tolerance, max_tolerance)
ERROR_MAX_TARGET = 0.03


def _chain(prefix: str, first: int, last: int, width: int = 0, suffix: str = "") -> list[str]:
    return [f"{prefix}{i:0{width}d}{suffix}" for i in range(first, last + 1)]


def _wing(side: str) -> list[str]:
    """The dragon's wing arm and the roots of its four membrane fingers (all swing > 5 deg)."""
    return [f"Wing_{side}_{b}" for b in ("Clavicle", "UpperArm", "Forearm", "Hand")] + [
        f"Wing_{side}_Finger{i}_1" for i in range(1, 5)]


@dataclass(frozen=True)
class Case:
    """One row of the paper's Table 1 on a test creature."""

    name: str
    creature: str
    style: str  # Bandai walk style of the source
    paper_seconds: float
    source_groups: dict[str, Any]
    target_groups: dict[str, Any]
    mapping: list[dict[str, Any]]
    table1: tuple[int, int, int, int]  # joints, frames, groups, group joints as in the paper
    solve: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=lambda: {"mode": "cycle"})


CASES: list[Case] = [
    # Sad human -> dragon (Fig. 6a): the head held like the source's; the wings flap with the
    # source arm's swing range and offset, the right wing mirrored ("two groups on the dragon
    # have the same colour because they correspond to the same source group").
    Case(
        "dragon", "dragon", "sad", 30 * 60.0,
        {"head": HUMAN_HEAD, "swing_L": HUMAN_SWING_L},
        {"head": {"joints": _chain("Neck", 6, 14) + ["Head"]},
         "wing_L": {"joints": _wing("L"), "features": ["amplitude"]},
         "wing_R": {"joints": _wing("R"), "features": ["amplitude"]}},
        [{"source": "head", "target": "head"},
         {"source": "swing_L", "target": "wing_L"},
         {"source": "swing_L", "target": "wing_R", "mirror": True}],
        (177, 1200, 3, 26),
    ),
    # Angry human -> T-Rex (Fig. 6b): head and arm motion; the tail takes the torso.
    Case(
        "trex", "trex", "angry", 5 * 60.0,
        {"head": HUMAN_HEAD, "swing_L": HUMAN_SWING_L, "torso": HUMAN_TORSO},
        {"head": {"joints": ["Neck1", "Neck2", "Neck3", "Head"]},
         "arms": {"joints": [f"Arm_{s}_{b}" for s in "LR" for b in ("Upper", "Lower", "Hand")],
                  "features": ["amplitude"]},
         "tail": {"joints": _chain("Tail", 1, 12, 2)}},
        [{"source": "head", "target": "head"},
         {"source": "swing_L", "target": "arms"},
         {"source": "torso", "target": "tail", "mode": "delta"}],
        (43, 1200, 3, 22),
    ),
    # Proud human -> three-headed creature (Fig. 6c): the source head on all three heads out of
    # phase, arm swing on both arms, the torso on the creature's torso and tail.
    Case(
        "three-headed", "three-headed", "proud", 20 * 60.0,
        {"head": HUMAN_HEAD, "swing_L": HUMAN_SWING_L, "swing_R": HUMAN_SWING_R, "torso": HUMAN_TORSO},
        {"head_L": {"joints": ["Neck6_L", "Head_L"]},
         "head_M": {"joints": ["Neck6_M", "Head_M"]},
         "head_R": {"joints": ["Neck6_R", "Head_R"]},
         "arm_L": {"joints": ["Arm_L_Upper", "Arm_L_Lower"], "features": ["amplitude"]},
         "arm_R": {"joints": ["Arm_R_Upper", "Arm_R_Lower"], "features": ["amplitude"]},
         "torso": {"joints": ["Spine2", "Spine3", "Spine4"]},
         "tail": {"joints": _chain("Tail", 1, 3, 2)}},
        [{"source": "head", "target": ["head_L", "head_M", "head_R"], "phase": [0.0, 0.25, 0.5]},
         {"source": "swing_L", "target": "arm_L"},
         {"source": "swing_R", "target": "arm_R"},
         {"source": "torso", "target": ["torso", "tail"], "mode": "delta"}],
        (70, 900, 7, 16),
    ),
    # Tired human -> snake (Fig. 6d): the torso's sway on the whole body: nine joints spread
    # from the neck to the tail, so the representative vector spans the body and every spine
    # joint between them bends.
    Case(
        "snake", "snake", "tired", 60.0,
        {"torso": HUMAN_TORSO},
        {"body": {"joints": [f"Spine{i:02d}" for i in range(2, 38, 5)] + ["Tail03"]}},
        [{"source": "torso", "target": "body", "mode": "delta"}],
        (53, 1000, 1, 9),
    ),
    # Angry human -> a human with another skeleton: head, both arms (to the hand's first finger
    # joint) and torso.
    Case(
        "human", "human", "angry", 10 * 60.0,
        {"head": HUMAN_HEAD, "arm_L": HUMAN_REACH_L, "arm_R": HUMAN_REACH_R, "torso": HUMAN_TORSO},
        {"head": {"joints": ["spine_03", "neck_01", "head"]},
         "arm_l": {"joints": ["clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "index_01_l"],
                   "base": "clavicle_l", "lead": "hand_l"},
         "arm_r": {"joints": ["clavicle_r", "upperarm_r", "lowerarm_r", "hand_r", "index_01_r"],
                   "base": "clavicle_r", "lead": "hand_r"},
         "torso": {"joints": ["pelvis", "spine_01", "spine_02", "spine_03"]}},
        [{"source": "head", "target": "head"},
         {"source": "arm_L", "target": "arm_l"},
         {"source": "arm_R", "target": "arm_r"},
         {"source": "torso", "target": "torso", "mode": "delta"}],
        (30, 900, 4, 16),
    ),
]


def case_names() -> list[str]:
    return [c.name for c in CASES]


def get_case(name: str) -> Case:
    for c in CASES:
        if c.name == name:
            return c
    from .errors import StylegraftError, unknown_name

    raise StylegraftError(unknown_name("bench case", name, case_names()))


def case_project(case: Case, target_groups: dict[str, Any] | None = None,
                 source_groups: dict[str, Any] | None = None,
                 mapping: list[dict[str, Any]] | None = None) -> Project:
    """The case as a validated project (paths name the bundled clips; the target is in memory)."""
    data = {
        "source": {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(case.style)),
                   "groups": source_groups or case.source_groups},
        "target": {"motion": f"{case.creature}.bvh", "groups": target_groups or case.target_groups},
        "mapping": mapping or case.mapping,
        "timing": case.timing,
        "solve": case.solve,
        "output": f"{case.name}-bench.bvh",
    }
    return project_from_dict(data, name=f"bench {case.name}")


@lru_cache(maxsize=8)
def source_clips(style: str) -> tuple[Motion, Motion]:
    """(neutral, stylized) Bandai walks, parsed once per process (file I/O is not timed)."""
    return load_motion(bandai_clip("normal")), load_motion(bandai_clip(style))


# -- one transfer --------------------------------------------------------------------------
@dataclass
class Run:
    """One timed transfer: wall-clock seconds per stage, process CPU seconds, and its results."""

    stages: dict[str, float]
    cpu_seconds: float
    setup: Setup
    result: SolveResult
    style: Style
    maxrss_mb: dict[str, float] = field(default_factory=dict)  # process high-water after each stage
    cpu_stages: dict[str, float] = field(default_factory=dict)


def run_once(project: Project, neutral: Motion, styled: Motion, target: Motion,
             between: Callable[[str], None] | None = None) -> Run:
    """The whole transfer in memory, each stage timed with ``perf_counter`` (wall) and
    ``process_time`` (CPU of this process, all threads). ``between(stage)`` runs after each
    stage, outside the timing (the memory probes use it)."""
    src = project.source
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    rss: dict[str, float] = {}

    def timed(stage: str, fn: Callable[[], Any]) -> Any:
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        wall[stage], cpu[stage] = time.perf_counter() - t0, time.process_time() - c0
        rss[stage] = _maxrss_mb()
        if between:
            between(stage)
        return out

    style = timed("extract", lambda: extract_style(neutral, styled, src.groups, project.timing,
                                                   project.solve.feature_smoothing_s))
    setup = timed("constraints", lambda: build_problem(style, target, project.target, project.mapping,
                                                       project.timing, project.solve))
    result = timed("solve", lambda: transfer(setup, project.solve))
    return Run(wall, sum(cpu.values()), setup, result, style, rss, cpu)


def _median_stages(runs: list[Run], attr: str = "stages") -> dict[str, float]:
    first = getattr(runs[0], attr)
    return {k: statistics.median(getattr(r, attr)[k] for r in runs) for k in first}


def errors_of(run: Run) -> dict[str, Any]:
    """The constraint error reached and the other quality numbers of one run.

    ``mean_error``: the worst group's mean positional error, ``max_error``: the worst frame of
    any group; both relative to that group's target RV length (``quality_report``).
    """
    t0 = time.perf_counter()
    rep = quality_report(run.setup, run.result, run.stages)
    o = rep["overall"]
    return {
        "mean_error": o["positional_error_mean_rel"],
        "max_error": o["positional_error_max_rel"],
        "amplitude_error": o["amplitude_ratio_error_rel"],
        "converged": o["converged"],
        "levels": o["levels"],
        "unreached": [u["constraint"] for u in rep["unreached"]],
        "constraints": len(run.setup.problem.constraints),
        "report_seconds": time.perf_counter() - t0,
        "_target": rep["target"],
    }


def _summary(runs: list[Run]) -> dict[str, Any]:
    totals = [sum(r.stages.values()) for r in runs]
    return {"seconds": statistics.median(totals), "seconds_min": min(totals),
            "cpu_seconds": statistics.median(r.cpu_seconds for r in runs), "repeats": len(runs),
            "stages": _median_stages(runs), "cpu_stages": _median_stages(runs, "cpu_stages")}


def bench_case(case: Case, repeats: int = 5, edit_repeats: int | None = None) -> dict[str, Any]:
    """One Table 1 row: medians over ``repeats`` whole transfers, the error reached, the
    speed-up against the paper and (``edit_repeats`` > 0) the edit loop on the last setup."""
    project = case_project(case)
    neutral, styled = source_clips(case.style)
    target = make_creature(case.creature)
    runs = [run_once(project, neutral, styled, target) for _ in range(max(1, repeats))]
    summary = _summary(runs)
    err = errors_of(runs[-1])
    tgt = err.pop("_target")
    row = {
        "case": case.name,
        "style": case.style,
        "joints": tgt["joints"],
        "frames": tgt["frames"],
        "groups": tgt["groups"],
        "group_joints": tgt["group_joints"],
        "paper": dict(zip(("joints", "frames", "groups", "group_joints"), case.table1)),
        **summary,
        "paper_seconds": case.paper_seconds,
        "speedup": case.paper_seconds / summary["seconds"],
        **err,
        "edit_loop": None,
        "load_average": _load(),
    }
    if edit_repeats is None or edit_repeats > 0:
        row["edit_loop"] = _edit_loop(case, runs[-1].setup, project, runs[-1].result,
                                      None, edit_repeats or repeats)
    return row


def table_rows(repeats: int = 5, names: list[str] | None = None, edit_repeats: int | None = None,
               on_case: Callable[[str], None] | None = None,
               edit_cases: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """Every Table 1 row (or the named ones), each with its edit loop (only those in
    ``edit_cases`` if given; the others' ``edit_loop`` is None)."""
    for n in names or []:
        get_case(n)
    rows = []
    for case in CASES:
        if names and case.name not in names:
            continue
        if on_case:
            on_case(case.name)
        edits = edit_repeats if edit_cases is None or case.name in edit_cases else 0
        rows.append(bench_case(case, repeats, edits))
    return rows


# -- the studio's edit loop ------------------------------------------------------------------
EDIT_GROUP = {"dragon": "head", "trex": "head", "three-headed": "torso", "snake": "body",
              "human": "arm_l"}


def edit_loop_seconds(case: str = "trex", group: str | None = None, repeats: int = 5) -> dict[str, Any]:
    """The studio's edit loop: one target group's stiffness changed, the transfer solved again.

    The style (features) and the built :class:`~stylegraft.transfer.Setup` (constraints, time
    map, feet) are built once and kept, since neither depends on stiffness; each edit writes new
    values into ``setup.problem.stiffness`` for the group's joints and calls ``retransfer``, which
    solves only the blocks those joints belong to (the result equals a full ``transfer``).
    The edits alternate between the group's own stiffness and a profile stiffest at the group's
    base (4x there, 1x at its end): a uniform scaling of a group that is solved on its own would
    leave the least-norm solution unchanged, this one does change it (``output_change_deg``: the
    largest joint-rotation change between consecutive edits' outputs). ``seconds``: the median
    time of one edit (stiffness write + solve), ``cpu_ms`` its CPU time; ``with_report_seconds``
    adds the quality report the studio shows after each solve.
    """
    c = get_case(case)
    project = case_project(c)
    neutral, styled = source_clips(c.style)
    target = make_creature(c.creature)
    style = extract_style(neutral, styled, project.source.groups, project.timing,
                          project.solve.feature_smoothing_s)
    setup = build_problem(style, target, project.target, project.mapping, project.timing, project.solve)
    first = transfer(setup, project.solve)  # the solve before any edit
    return _edit_loop(c, setup, project, first, group, repeats)


def _edit_loop(case: Case, setup: Setup, project: Project, first_result: SolveResult, group: str | None,
               repeats: int) -> dict[str, Any]:
    group = group or EDIT_GROUP.get(case.name) or next(iter(case.target_groups))
    joints = setup.groups[group].joints
    uniform = setup.problem.stiffness[joints].copy()
    graded = uniform * np.linspace(4.0, 1.0, len(joints))
    times, cpu, with_report, change = [], [], [], 0.0
    solved, previous = first_result, first_result.motion
    try:
        for i in range(max(1, repeats)):
            c0, t0 = time.process_time(), time.perf_counter()
            setup.problem.stiffness[joints] = graded if i % 2 == 0 else uniform
            result = retransfer(setup, project.solve, solved, joints)
            solved = result
            t1 = time.perf_counter()
            cpu.append(time.process_time() - c0)
            quality_report(setup, result, {})
            t2 = time.perf_counter()
            times.append(t1 - t0)
            with_report.append(t2 - t0)
            change = max(change, _max_angle_deg(previous.rot_local, result.motion.rot_local))
            previous = result.motion
    finally:
        setup.problem.stiffness[joints] = uniform
    return {"case": case.name, "group": group, "joints_edited": len(joints),
            "seconds": statistics.median(times), "ms": 1e3 * statistics.median(times),
            "cpu_ms": 1e3 * statistics.median(cpu),
            "with_report_seconds": statistics.median(with_report), "repeats": len(times),
            "output_change_deg": change}


def _max_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    dot = np.abs(np.sum(a * b, axis=-1))
    return float(np.degrees(2.0 * np.arccos(np.clip(dot, -1.0, 1.0))).max())


# -- a synthetic creature of any size ----------------------------------------------------------
LIMB_LENGTH = 6  # joints per limb chain of the synthetic creature


def synthetic_layout(joints: int) -> dict[str, int]:
    """How ``joints`` joints are spent: spine, neck+head (4), limb pairs, tail (the rest)."""
    if joints < 20:
        raise ValueError(f"a synthetic creature needs at least 20 joints, got {joints}")
    spine = int(np.clip(joints // 40, 3, 12))
    rest = joints - 1 - spine - 4 - 4  # root, spine, neck+head, at least 4 tail joints
    pairs = rest // (2 * LIMB_LENGTH)
    tail = joints - 1 - spine - 4 - 2 * LIMB_LENGTH * pairs
    return {"spine": spine, "pairs": pairs, "tail": tail}


def synthetic_creature(joints: int, frames: int = 1200, fps: float = 30.0) -> Motion:
    """A plausible many-limbed creature with exactly ``joints`` joints and a smooth walk cycle.

    A horizontal spine (a centipede-like body) on a root at 100 cm, a neck and head in front, a
    tail behind and pairs of 6-joint limbs fanned along the spine; every joint turns by
    sinusoids of the 1.2 s gait phase, each limb pair out of phase with the next (a travelling
    wave), the swing decaying towards the limb tips; the root travels at 60 cm/s with a bob.
    """
    lay = synthetic_layout(joints)
    names, parents, offsets = ["Hips"], [-1], [(0.0, 100.0, 0.0)]

    def add(name: str, parent: int, off) -> int:
        names.append(name)
        parents.append(parent)
        offsets.append(tuple(float(x) for x in off))
        return len(names) - 1

    spine = []
    for i in range(lay["spine"]):
        spine.append(add(f"Spine{i + 1}", spine[-1] if spine else 0, (0.0, 0.0, 15.0)))
    p = spine[-1]
    for i in range(3):
        p = add(f"Neck{i + 1}", p, (0.0, 8.0, 10.0))
    add("Head", p, (0.0, 5.0, 10.0))
    p = 0
    for i in range(lay["tail"]):
        p = add(f"Tail{i + 1:02d}", p, (0.0, -1.0, -15.0))
    limbs = []  # (pair index, side, [joint indices])
    per_spine = -(-lay["pairs"] // lay["spine"])
    for k in range(lay["pairs"]):
        at = spine[k % lay["spine"]]
        slot = k // lay["spine"]
        fan = np.radians(-30.0 + 60.0 * slot / max(1, per_spine - 1)) if per_spine > 1 else 0.0
        for side, tag in ((1.0, "L"), (-1.0, "R")):
            p = at
            chain = []
            for d in range(LIMB_LENGTH):
                if d == 0:
                    off = (side * 12.0 * np.cos(fan), 12.0 * np.sin(fan), 0.0)
                else:
                    off = (side * 8.0, -11.0, 0.0)
                p = add(f"Limb{k + 1}_{tag}_{d + 1}", p, off)
                chain.append(p)
            limbs.append((k, side, chain))
    assert len(names) == joints, (len(names), joints)
    sk = Skeleton(tuple(names), np.array(parents), np.array(offsets))
    t = np.arange(frames) / fps
    phi = 2.0 * np.pi * t / 1.2
    rv = np.zeros((frames, joints, 3))
    rv[:, 0, 1] = np.radians(3.0) * np.sin(phi)
    for i, j in enumerate(spine):
        rv[:, j, 1] = np.radians(4.0) * np.sin(phi - 0.4 * i)
        rv[:, j, 0] = np.radians(1.5) * np.sin(2 * phi - 0.4 * i)
    for i, j in enumerate(range(spine[-1] + 1, spine[-1] + 5)):
        rv[:, j, 0] = np.radians(5.0) * np.sin(2 * phi - 0.5 * i)
    tail_first = spine[-1] + 5
    for i in range(lay["tail"]):
        rv[:, tail_first + i, 1] = np.radians(2.0 + 0.5 * i) * np.sin(phi - 0.5 * i)
    for k, side, chain in limbs:
        for d, j in enumerate(chain):
            ph = phi + 0.6 * k + (0.0 if side > 0 else np.pi) - 0.3 * d
            decay = 0.8 ** d
            rv[:, j, 0] = np.radians(10.0) * decay * np.sin(ph)
            rv[:, j, 2] = side * np.radians(4.0) * decay * np.cos(ph)
    root = np.stack([np.zeros(frames), 100.0 + 2.0 * np.sin(2 * phi), 60.0 * t], axis=1)
    return Motion(sk, fps, root, quat.from_rotvec(rv), name=f"synthetic-{joints}")


SYNTHETIC_STYLE = "sad"


def synthetic_project(joints: int) -> Project:
    """Groups on every limb (the source arms' positions, limb pairs 0.1 s out of phase), the
    head (the source head) and the tail (the source torso, as a change); sad style, feet off."""
    lay = synthetic_layout(joints)
    groups: dict[str, Any] = {
        "head": {"joints": ["Neck1", "Neck2", "Neck3", "Head"]},
        "tail": {"joints": [f"Tail{i + 1:02d}" for i in range(lay["tail"])]},
    }
    left, right = [], []
    for k in range(lay["pairs"]):
        for tag, names in (("L", left), ("R", right)):
            g = f"limb{k + 1}_{tag}"
            groups[g] = {"joints": [f"Limb{k + 1}_{tag}_{d + 1}" for d in range(LIMB_LENGTH)]}
            names.append(g)
    phases = [round(0.1 * (k % 10), 3) for k in range(lay["pairs"])]
    mapping: list[dict[str, Any]] = [{"source": "head", "target": "head"},
                                     {"source": "torso", "target": "tail", "mode": "delta"}]
    if lay["pairs"]:
        mapping += [{"source": "arm_L", "target": left, "phase": phases},
                    {"source": "arm_R", "target": right, "phase": phases}]
    data = {
        "source": {"neutral": str(bandai_clip("normal")), "styled": str(bandai_clip(SYNTHETIC_STYLE)),
                   "groups": {"head": HUMAN_HEAD, "arm_L": HUMAN_REACH_L, "arm_R": HUMAN_REACH_R,
                              "torso": HUMAN_TORSO}},
        "target": {"motion": f"synthetic-{joints}.bvh", "groups": groups, "feet": "none"},
        "mapping": mapping,
        "timing": {"mode": "scale"},
        "output": f"synthetic-{joints}-bench.bvh",
    }
    return project_from_dict(data, name=f"bench synthetic-{joints}")


# -- scaling series ------------------------------------------------------------------------------
SCALING_FRAMES = (1_000, 10_000, 100_000)  # the dragon case at these frame counts
SCALING_JOINTS = (50, 200, 1000)  # the synthetic creature at 1200 frames
SYNTHETIC_FRAMES = 1200


def _load() -> list[float] | None:
    """1, 5 and 15 minute load averages: on a shared machine, how contended the timing was."""
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def _maxrss_mb() -> float:
    """Peak resident memory of this process so far (``ru_maxrss``; KiB on Linux)."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / (1024.0 * 1024.0) if sys.platform == "darwin" else kb / 1024.0


def scaling_point(kind: str, size: int, repeats: int = 1) -> dict[str, Any]:
    """One point of a scaling series, in this process: ``kind`` is ``frames`` (the dragon case
    at ``size`` frames) or ``joints`` (the synthetic creature with ``size`` joints).

    Meant to run in a fresh process (see :func:`scaling_series`): ``peak_rss_mb`` is the
    process's high-water resident memory after the transfer, ``baseline_rss_mb`` the high-water
    mark before it (interpreter, libraries, parsed clips and the generated input motion), and
    ``transfer_rss_mb`` their difference: what the transfer added at its peak.
    """
    if kind == "frames":
        case = get_case("dragon")
        project = case_project(case)
        neutral, styled = source_clips(case.style)
        t0 = time.perf_counter()
        target = make_creature("dragon", frames=size)
    elif kind == "joints":
        project = synthetic_project(size)
        neutral, styled = source_clips(SYNTHETIC_STYLE)
        t0 = time.perf_counter()
        target = synthetic_creature(size, SYNTHETIC_FRAMES)
    else:
        raise ValueError(f"unknown scaling kind {kind!r}; use frames or joints")
    generate_s = time.perf_counter() - t0
    # Warm up (lazy imports, first-call costs) on a 120-frame cut so the timed run is steady.
    run_once(project, neutral, styled, target.slice(0, min(120, target.num_frames)))
    baseline = _maxrss_mb()
    runs = [run_once(project, neutral, styled, target) for _ in range(max(1, repeats))]
    peak = _maxrss_mb()
    traced = traced_memory(project, neutral, styled, target)
    summary = _summary(runs)
    err = errors_of(runs[-1])
    tgt = err.pop("_target")
    frames, joints, seconds = tgt["frames"], tgt["joints"], summary["seconds"]
    name = f"dragon@{size}f" if kind == "frames" else f"synthetic@{size}j"
    return {
        "case": name, "series": kind, "joints": joints, "frames": frames, "groups": tgt["groups"],
        "group_joints": tgt["group_joints"], **summary, "paper_seconds": None, "speedup": None,
        "us_per_frame": 1e6 * seconds / frames, "ms_per_joint": 1e3 * seconds / joints,
        "cpu_us_per_frame": 1e6 * summary["cpu_seconds"] / frames,
        "cpu_ms_per_joint": 1e3 * summary["cpu_seconds"] / joints,
        "us_per_joint_frame": 1e6 * seconds / (frames * joints),
        "generate_seconds": generate_s, "peak_rss_mb": peak, "baseline_rss_mb": baseline,
        "transfer_rss_mb": peak - baseline, "maxrss_after_stage_mb": runs[-1].maxrss_mb,
        "traced_peak_mb": traced["peak_mb"], "traced_stage_peak_mb": traced["stages"],
        "memory_method": "peak_rss_mb: ru_maxrss of a fresh process (high-water resident memory); "
                         "traced_peak_mb: tracemalloc peak of one extra (untimed) transfer",
        **err, "edit_loop": None, "load_average": _load(),
    }


def traced_memory(project: Project, neutral: Motion, styled: Motion, target: Motion) -> dict[str, Any]:
    """Peak memory allocated by one transfer (``tracemalloc``: Python objects and numpy
    buffers), overall and per stage (above what was allocated when the stage began). An extra,
    untimed run: tracing slows allocation-heavy code."""
    import gc
    import tracemalloc

    gc.collect()
    tracemalloc.start()
    start = tracemalloc.get_traced_memory()[0]
    stages: dict[str, float] = {}
    overall = 0.0
    begin = start

    def probe(stage: str) -> None:
        nonlocal overall, begin
        peak = tracemalloc.get_traced_memory()[1]
        stages[stage] = (peak - begin) / 2**20
        overall = max(overall, (peak - start) / 2**20)
        tracemalloc.reset_peak()
        begin = tracemalloc.get_traced_memory()[0]

    try:
        run_once(project, neutral, styled, target, between=probe)
    finally:
        tracemalloc.stop()
    return {"peak_mb": overall, "stages": stages}


def _child_main(argv: list[str]) -> None:
    kind, size, repeats = argv[0], int(argv[1]), int(argv[2])
    sys.stdout.write(json.dumps(scaling_point(kind, size, repeats), default=float) + "\n")


def scaling_series(frames: tuple[int, ...] = SCALING_FRAMES, joints: tuple[int, ...] = SCALING_JOINTS,
                   repeats: int = 3, on_point=None) -> list[dict[str, Any]]:
    """The dragon at each frame count and the synthetic creature at each joint count, each
    point in a fresh Python process (its own peak memory). Points with more than 1M
    joint-frames run once, the others ``repeats`` times (median)."""
    points = [("frames", n) for n in frames] + [("joints", n) for n in joints]
    rows = []
    for kind, size in points:
        if on_point:
            on_point(f"{kind} {size}")
        work = size * 177 if kind == "frames" else size * SYNTHETIC_FRAMES
        reps = repeats if work <= 1_000_000 else 1
        code = "import sys; from stylegraft import bench; bench._child_main(sys.argv[1:])"
        proc = subprocess.run([sys.executable, "-c", code, kind, str(size), str(reps)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"scaling point {kind}={size} failed:\n{proc.stderr[-4000:]}")
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return rows


# -- the whole benchmark -------------------------------------------------------------------------
def machine_info() -> dict[str, Any]:
    """What the numbers were measured on."""
    import scipy

    model = platform.processor() or platform.machine()
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    ram_gb = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    ram_gb = round(int(line.split()[1]) / 1024 ** 2, 1)
    except OSError:
        pass
    try:
        import numba

        numba_version: str | None = numba.__version__
    except ImportError:
        numba_version = None
    return {"cpu": model, "cores": os.cpu_count(), "ram_gb": ram_gb,
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba_version,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"), "platform": platform.platform(),
            "load_average": _load()}


def run_bench(quick: bool = False, scaling: bool = False,
              on_step: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """``stylegraft bench``: one row per Table 1 case (its ``edit_loop`` inside), then, with
    ``scaling``, one row per scaling point. ``quick``: 3 repeats instead of 5, the edit loop
    on the T-Rex only, the scaling points (if asked) once each."""
    repeats = 3 if quick else 5
    rows = table_rows(repeats, on_case=on_step, edit_repeats=3 if quick else None,
                      edit_cases=("trex",) if quick else None)
    if scaling:
        rows += scaling_series(repeats=1 if quick else 3, on_point=on_step)
    return rows


# -- presentation ----------------------------------------------------------------------------------
def _fmt_s(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x * 1e3:.0f} ms" if x < 1 else f"{x:.2f} s"


def _fmt_paper(x: float | None) -> str:
    if x is None:
        return "-"
    return "< 1 min" if x <= 60 else f"{x / 60:.0f} min"


TABLE_COLUMNS = ("case", "joints", "frames", "groups", "group joints", "paper", "seconds",
                 "extract", "constraints", "solve", "CPU s", "speed-up", "mean err", "max err",
                 "levels", "edit loop")
SCALING_COLUMNS = ("case", "joints", "frames", "group joints", "seconds", "CPU s", "µs / frame",
                   "CPU µs / frame", "ms / joint", "CPU ms / joint", "peak RSS", "traced peak",
                   "mean err", "max err", "levels")


def table_cells(r: dict[str, Any]) -> list[str]:
    st = r["stages"]
    el = r.get("edit_loop")
    return [r["case"], str(r["joints"]), str(r["frames"]), str(r["groups"]), str(r["group_joints"]),
            _fmt_paper(r["paper_seconds"]), _fmt_s(r["seconds"]), _fmt_s(st["extract"]),
            _fmt_s(st["constraints"]), _fmt_s(st["solve"]), f"{r['cpu_seconds']:.2f}",
            f"{r['speedup']:,.0f}×", f"{r['mean_error']:.2%}", f"{r['max_error']:.2%}",
            str(r["levels"]), f"{el['ms']:.0f} ms" if el else "-"]


def scaling_cells(r: dict[str, Any]) -> list[str]:
    return [r["case"], str(r["joints"]), str(r["frames"]), str(r["group_joints"]), _fmt_s(r["seconds"]),
            f"{r['cpu_seconds']:.2f}", f"{r['us_per_frame']:.0f}", f"{r['cpu_us_per_frame']:.0f}",
            f"{r['ms_per_joint']:.2f}", f"{r['cpu_ms_per_joint']:.2f}", f"{r['peak_rss_mb']:.0f} MB",
            f"{r['traced_peak_mb']:.0f} MB", f"{r['mean_error']:.2%}", f"{r['max_error']:.2%}",
            str(r["levels"])]


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as Markdown tables (Table 1, then the scaling series if present)."""
    def table(cols, lines):
        out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(c) + " |" for c in lines]
        return "\n".join(out)

    t1 = [table_cells(r) for r in rows if r.get("series") is None]
    sc = [scaling_cells(r) for r in rows if r.get("series") is not None]
    parts = [table(TABLE_COLUMNS, t1)] if t1 else []
    if sc:
        parts.append(table(SCALING_COLUMNS, sc))
    return "\n\n".join(parts) + "\n"


CONSOLE_COLUMNS = ("case", "joints", "frames", "GBPs", "GBP joints", "paper", "time", "CPU",
                   "extract / constr. / solve", "speed-up", "error mean / max", "edit loop")


def print_tables(rows: list[dict[str, Any]], console: Any) -> None:
    """Rich tables of the rows on ``console`` (the CLI's human output)."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    # Whole rows in pipes and logs (rich assumes 80 columns there); a narrow terminal wraps them.
    console = Console(file=console.file, width=max(console.width, 175))
    m = machine_info()
    t1 = [r for r in rows if r.get("series") is None]
    reps = t1[0]["repeats"] if t1 else 0
    t = Table(*CONSOLE_COLUMNS, title=f"stylegraft bench: the paper's Table 1 (median of {reps} runs)",
              box=box.SIMPLE_HEAD, pad_edge=False)
    for r in t1:
        c = table_cells(r)
        st = r["stages"]
        t.add_row(*c[:7], f"{r['cpu_seconds']:.2f} s", " / ".join(f"{1e3 * st[k]:.0f}" for k in ("extract", "constraints", "solve")) + " ms",
                  c[11], f"{c[12]} / {c[13]}", c[15])
    console.print(t)
    sc = [r for r in rows if r.get("series") is not None]
    if sc:
        s = Table(*SCALING_COLUMNS, title="scaling (each point in a fresh process; peak RSS: ru_maxrss, "
                  "traced: tracemalloc)",
                  box=box.SIMPLE_HEAD, pad_edge=False)
        for r in sc:
            s.add_row(*scaling_cells(r))
        console.print(s)
    for r in rows:
        if r.get("unreached"):
            console.print(f"[yellow]{r['case']}: not reached:[/] {', '.join(r['unreached'])}")
    console.print(f"{m['cpu']}, {m['cores']} cores, {m['ram_gb']} GB RAM, Python {m['python']}, "
                  f"numpy {m['numpy']}; load average {m['load_average']}")
