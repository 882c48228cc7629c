"""The quality report of a transfer: how well the constraints were met and what it cost.

Per mapped group and overall: positional constraint error (absolute and relative to the target
RV length), requested against achieved amplitude ratio (re-extracted from the output against the
target's neutral motion, as §4.4 would), the RV angle-from-start correlation and the held-posture
shift of source and target, deviation of unconstrained joints, bone-length error, jitter against
the input, foot sliding before and after, and time per stage. Constraints the solver could not
reach are listed with by how much they were missed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import metrics
from .constraints import SolveState
from .features import MIN_SWING_RAD, amplitude_feature
from .groups import mean_direction, unit
from .solve import SolveResult, ancestor_matrix
from .transfer import Character, GroupLink, Setup


def quality_report(setup: Setup, result: SolveResult, stages_s: dict[str, float]) -> dict[str, Any]:
    """Plain-data report (JSON-ready) of one transfer."""
    out = Character.of(result.motion)
    tgt = setup.target
    fps = tgt.motion.fps
    sk = tgt.motion.skeleton
    state = SolveState(np.arange(tgt.motion.num_frames), result.motion.rot_local, out.rot_world,
                       out.pos_world, setup.problem.var_joints, ancestor_matrix(sk.parents))
    groups = [_link_report(lk, tgt, out, state) for lk in setup.links]
    unreached = _unreached(setup, state)
    pos_errs = [g["position"] for g in groups if g.get("position")]
    amp = [g["amplitude"] for g in groups if g.get("amplitude")]
    in_groups = np.zeros(sk.num_joints, bool)
    for g in setup.groups.values():
        in_groups[sk.subtree(g.base if g.has_rv else int(g.joints[0]))] = True
    free = np.nonzero(~in_groups)[0]
    height = sk.height()
    dev = metrics.deviation(tgt.pos_world, out.pos_world, free) if len(free) else {"mean": 0.0, "max": 0.0}
    overall = {
        "positional_error_mean_rel": max((p["mean_rel"] for p in pos_errs), default=0.0),
        "positional_error_max_rel": max((p["max_rel"] for p in pos_errs), default=0.0),
        "amplitude_ratio_error_rel": max((a["ratio_error_rel"] for a in amp), default=0.0),
        "bone_length_error_rel": metrics.bone_length_error(tgt.pos_world, out.pos_world, sk.parents),
        "jitter_ratio": metrics.jitter_ratio(out.pos_world, tgt.pos_world, fps),
        "foot_sliding_before": metrics.foot_sliding(tgt.pos_world, setup.feet, setup.contacts, fps),
        "foot_sliding_after": metrics.foot_sliding(out.pos_world, setup.feet, setup.contacts, fps),
        "unconstrained_deviation_mean_rel": dev["mean"] / height,
        "unconstrained_deviation_max_rel": dev["max"] / height,
        "converged": bool(result.converged and not unreached),
        "levels": len(result.levels),
    }
    return {
        "overall": overall,
        "groups": groups,
        "unreached": unreached,
        "levels": [vars(lv) for lv in result.levels],
        "stages_s": stages_s,
        "target": {"joints": sk.num_joints, "frames": tgt.motion.num_frames, "fps": fps,
                   "groups": len(setup.groups), "group_joints": _group_joints(setup),
                   "feet": [sk.names[f] for f in setup.feet]},
    }


def _group_joints(setup: Setup) -> int:
    joints = set()
    for g in setup.groups.values():
        joints.update(g.joints.tolist())
    return len(joints)


def _link_report(lk: GroupLink, tgt: Character, out: Character, state: SolveState) -> dict[str, Any]:
    rep: dict[str, Any] = {"source": lk.source, "target": lk.target}
    g = lk.group
    if lk.position is not None:
        c = lk.position
        err = c.error(state)[c.active]
        rv_out, rv_in = out.rv(g.base, g.lead), tgt.rv(g.base, g.lead)
        src_s, src_n = lk.source_rv_styled, lk.source_rv_neutral
        rep["position"] = {
            "mean": float(err.mean()), "max": float(err.max()),
            "mean_rel": float(err.mean() / c.error_scale), "max_rel": float(err.max() / c.error_scale),
            "rv_length": c.error_scale,
            "length_error_mean_rel": float(c.length_error(state)[c.active].mean() / c.error_scale),
            "direction_only": c.length_weight < 1.0,
            "angle_correlation": metrics.correlation(metrics.rv_angle_from_start(rv_out),
                                                     metrics.rv_angle_from_start(src_s)),
            # The source's held posture over its whole clips (what the style is), and as sampled
            # under this target's time map (what a short target clip could see of it).
            "posture_shift_source_deg": metrics.angle_between_deg(*lk.source_posture_shift),
            "posture_shift_source_sampled_deg": metrics.angle_between_deg(mean_direction(src_s),
                                                                          mean_direction(src_n)),
            "posture_shift_target_deg": metrics.angle_between_deg(mean_direction(unit(rv_out)),
                                                                  mean_direction(unit(rv_in))),
        }
    if lk.angles:
        rep["amplitude"] = _amplitude_report(lk, tgt, out)
    return rep


def _amplitude_report(lk: GroupLink, tgt: Character, out: Character) -> dict[str, Any]:
    """§4.4 run again on the output against the input over the whole target group (all but the
    locked root): joints still in the input (< MIN_SWING_RAD) take no part, and are listed."""
    sk = tgt.motion.skeleton
    js = np.array([j for j in lk.group.joints if j != 0 and j != tgt.root])
    par = sk.parents[js]
    achieved = amplitude_feature([sk.names[j] for j in js], tgt.motion.rot_local[:, js],
                                 out.motion.rot_local[:, js], tgt.rot_world[:, par], tgt.rot_heading,
                                 tgt.motion.fps, tgt.motion.fps, 0.05, group=lk.target)
    req = float(lk.requested_ratio)
    return {"requested_ratio": req, "achieved_ratio": achieved.ratio,
            "ratio_error_rel": abs(achieved.ratio - req) / max(req, 1e-9),
            "joints": [c.name.rsplit(" ", 1)[-1] for c in lk.angles],
            "still_joints": [j.joint for j in achieved.joints if j.range_neutral_rad < MIN_SWING_RAD]}


def _unreached(setup: Setup, state: SolveState) -> list[dict[str, Any]]:
    out = []
    for c in setup.problem.constraints:
        err = c.error(state)[c.active]
        if len(err) and (err.mean() > c.tol_mean or err.max() > c.tol_max):
            out.append({"constraint": c.name, "mean": float(err.mean()), "max": float(err.max()),
                        "tolerance_mean": c.tol_mean, "tolerance_max": c.tol_max,
                        "missed_by": float(max(err.mean() - c.tol_mean, err.max() - c.tol_max)),
                        "relative_to": c.error_scale})
    return out
