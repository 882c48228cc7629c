"""The space-time solver (stylegraft.solve): reach, report, stiffness, rigidity, B-splines, blocks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from stylegraft import quat
from stylegraft import solve as solve_mod
from stylegraft.constraints import RelativePosition, WorldPosition
from stylegraft.kinematics import forward
from stylegraft.metrics import bone_length_error
from stylegraft.motion import Motion
from stylegraft.report import quality_report
from stylegraft.skeleton import Skeleton
from stylegraft.solve import Block, Problem, SolveOptions, bspline_fit, sample_frames, solve
from stylegraft.transfer import Character, Setup

PROPS = settings(max_examples=30, deadline=None)
Z = np.array([0.0, 0.0, 1.0])
BONE = 10.0
FPS = 30.0


def arms_skeleton() -> Skeleton:
    """A locked root with two planar three-bone arms: root > a1 > a2 > a3 > a_tip and root > b1 > ... > b_tip."""
    names, parents, offsets = ["root"], [-1], [(0.0, 0.0, 0.0)]
    for side, x in (("a", 1.0), ("b", -1.0)):
        start = len(names)
        for k in range(4):
            names.append(f"{side}{k + 1}" if k < 3 else f"{side}_tip")
            parents.append(0 if k == 0 else start + k - 1)
            offsets.append((x, 0.0, 0.0) if k == 0 else (0.0, BONE, 0.0))
    return Skeleton(tuple(names), np.array(parents), np.array(offsets))


SK = arms_skeleton()
A = [SK.index(n) for n in ("a1", "a2", "a3")]
B = [SK.index(n) for n in ("b1", "b2", "b3")]
A_TIP, B_TIP = SK.index("a_tip"), SK.index("b_tip")


def planar_motion(angles: np.ndarray) -> Motion:
    """Motion of SK with every joint turning about Z by ``angles [F, J]``."""
    f = len(angles)
    return Motion(SK, FPS, np.zeros((f, 3)), quat.from_axis_angle(Z, angles))


def reference(frames: int = 90) -> Motion:
    """A slow, smooth reference swing of both arms, well bent (far from the straight-arm singularity)."""
    t = np.arange(frames) / FPS
    ang = np.zeros((frames, SK.num_joints))
    ang[:, A] = [0.0, 0.7, 0.6] + 0.2 * np.sin(2 * np.pi * 0.5 * t)[:, None] * [1.0, 0.6, 0.3]
    ang[:, B] = [0.0, -0.6, -0.7] - 0.25 * np.sin(2 * np.pi * 0.4 * t + 1.0)[:, None] * [1.0, 0.5, 0.5]
    return planar_motion(ang)


def goal_positions(ref: Motion, joint: int, extra: np.ndarray) -> np.ndarray:
    """World path [F, 3] of ``joint`` in a pose reachable by construction (``extra`` added to ref angles)."""
    ang = 2 * np.arctan2(ref.rot_local[..., 3], ref.rot_local[..., 0]) + extra
    return forward(planar_motion(ang))[1][:, joint]


def tip_constraint(name: str, tip: int, movers: list[int], target: np.ndarray, tol: float = 1e-2) -> WorldPosition:
    """A tip held on a world path; tolerances like the pipeline's (1% mean, 3% max of the reach)."""
    reach = 3 * BONE
    return WorldPosition(name=name, active=np.ones(len(target), bool), rows=3, row_scale=1.0 / reach,
                         tol_mean=tol * reach, tol_max=3 * tol * reach, error_scale=reach, joint=tip,
                         target_world=target, movers=np.array(movers))


def problem(ref: Motion, constraints, stiffness: np.ndarray | None = None) -> Problem:
    locked = np.zeros(SK.num_joints, bool)
    locked[0] = True
    return Problem(ref, constraints, np.ones(SK.num_joints) if stiffness is None else stiffness, locked)


def reachable_a(ref: Motion) -> WorldPosition:
    f = ref.num_frames
    t = np.arange(f) / FPS
    extra = np.zeros((f, SK.num_joints))
    extra[:, A] = (0.25 + 0.1 * np.sin(2 * np.pi * 0.3 * t))[:, None] * [0.5, 0.3, 0.4]
    return tip_constraint("a tip", A_TIP, A, goal_positions(ref, A_TIP, extra))


def joint_error(m: Motion, c: WorldPosition) -> np.ndarray:
    return np.linalg.norm(forward(m)[1][:, c.joint] - c.target_world, axis=-1)


def turned_by(ref: Motion, out: Motion, joint: int) -> np.ndarray:
    """[F] angle (rad) between a joint's reference and solved local rotations."""
    dots = np.abs(np.sum(ref.rot_local[:, joint] * out.rot_local[:, joint], axis=-1))
    return 2 * np.arccos(np.clip(dots, 0.0, 1.0))


# -- reaching and reporting -----------------------------------------------------------------------
def test_a_reachable_target_is_reached_within_tolerance():
    """A tip path reachable by the arm is met within the constraint's tolerance at every frame."""
    ref = reference()
    c = reachable_a(ref)
    before = joint_error(ref, c)
    result = solve(problem(ref, [c]))
    err = joint_error(result.motion, c)
    assert before.mean() > 10 * c.tol_mean  # the constraint really asks for a change
    assert err.mean() <= c.tol_mean and err.max() <= c.tol_max
    assert result.converged
    assert result.levels[-1].max_error_rel <= c.tol_max / c.error_scale


def test_a_reachable_target_is_reached_to_the_feet_tolerance():
    """A reachable tip path is met to the foot constraints' tolerance (0.1% mean, 0.5% max of the reach)."""
    ref = reference()
    c = reachable_a(ref)
    err = joint_error(solve(problem(ref, [c])).motion, c)
    assert err.mean() <= 1e-3 * 30 and err.max() <= 5e-3 * 30


def test_the_locked_root_does_not_move():
    """The locked root keeps its reference rotation exactly."""
    ref = reference()
    out = solve(problem(ref, [reachable_a(ref)])).motion
    assert np.array_equal(out.rot_local[:, 0], ref.rot_local[:, 0])
    assert np.array_equal(out.root_pos, ref.root_pos)


def test_joints_no_constraint_needs_are_untouched():
    """Arm b, which no constraint involves, keeps its reference rotations exactly."""
    ref = reference()
    out = solve(problem(ref, [reachable_a(ref)])).motion
    assert np.array_equal(out.rot_local[:, B], ref.rot_local[:, B])


def unreachable_setup(ref: Motion):
    """A problem whose a-tip target lies 45 units from a1 (the arm reaches 30), wrapped in a Setup."""
    f = ref.num_frames
    target = np.tile([1.0 + 45.0, 0.0, 0.0], (f, 1))
    c = tip_constraint("a tip too far", A_TIP, A, target)
    prob = problem(ref, [c])
    setup = Setup(prob, Character.of(ref), links=[], feet=[], contacts=np.zeros((f, 0), bool),
                  time_map=None, groups={})
    return setup, c


def test_an_unreachable_target_is_reported_with_by_how_much_it_was_missed():
    """A target beyond the arm's reach appears in quality_report(...)['unreached'] with missed_by ≈ 15 units."""
    ref = reference()
    setup, c = unreachable_setup(ref)
    result = solve(setup.problem)
    assert not result.converged
    report = quality_report(setup, result, {})
    (u,) = report["unreached"]
    assert u["constraint"] == "a tip too far"
    assert u["missed_by"] > 0
    assert u["mean"] == pytest.approx(15.0, abs=0.5)  # the arm stretches straight towards it
    assert u["max"] > u["tolerance_max"] and u["relative_to"] == c.error_scale
    assert report["overall"]["converged"] is False


def test_a_reached_target_is_not_reported():
    """A reachable constraint leaves quality_report(...)['unreached'] empty and the report converged."""
    ref = reference()
    c = reachable_a(ref)
    prob = problem(ref, [c])
    setup = Setup(prob, Character.of(ref), links=[], feet=[], contacts=np.zeros((ref.num_frames, 0), bool),
                  time_map=None, groups={})
    report = quality_report(setup, solve(prob), {})
    assert report["unreached"] == [] and report["overall"]["converged"] is True


# -- stiffness and rigidity -----------------------------------------------------------------------
def test_stiffer_joints_move_less():
    """With a1's stiffness ×10 the same reachable target is met with a1 turning much less (and a2, a3 more)."""
    ref = reference()
    c = reachable_a(ref)
    soft = solve(problem(ref, [c])).motion
    stiff_w = np.ones(SK.num_joints)
    stiff_w[A[0]] = 10.0
    stiff = solve(problem(ref, [c], stiff_w)).motion
    assert joint_error(stiff, c).mean() <= c.tol_mean
    moved_soft, moved_stiff = turned_by(ref, soft, A[0]).mean(), turned_by(ref, stiff, A[0]).mean()
    # one redundant degree of freedom: the weighted least-norm optimum itself only drops to ~0.67x
    assert moved_stiff < 0.8 * moved_soft, (moved_soft, moved_stiff)
    others = lambda m: sum(turned_by(ref, m, j).mean() for j in A[1:])
    assert others(stiff) > others(soft)


def test_bone_lengths_are_unchanged():
    """The solved motion keeps every bone length (relative error ≤ 1e-6)."""
    ref = reference()
    out = solve(problem(ref, [reachable_a(ref)])).motion
    assert bone_length_error(forward(ref)[1], forward(out)[1], SK.parents) <= 1e-6


def test_solved_motion_is_unit_quaternions_and_continuous():
    """Output rotations are unit quaternions with no sign flips between frames."""
    ref = reference()
    out = solve(problem(ref, [reachable_a(ref)])).motion
    assert np.allclose(np.linalg.norm(out.rot_local, axis=-1), 1.0)
    assert np.all(np.sum(out.rot_local[1:] * out.rot_local[:-1], axis=-1) > 0)


# -- B-spline displacement fit --------------------------------------------------------------------
@PROPS
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4), st.sampled_from([2, 4, 8, 16]),
       st.integers(40, 200))
def test_bspline_fit_reproduces_a_cubic_exactly(coef, spacing, frames):
    """A cubic sampled at a level's frames is reproduced at every frame by the uniform cubic B-spline fit."""
    x = np.arange(frames) / frames
    curve = np.polyval(coef, x)
    samples = sample_frames(frames, spacing)
    fit = bspline_fit(samples, curve[samples, None], frames, spacing)[:, 0]
    # 1e-4: the fit's tiny ridge (1e-8) and the end knots' thin support cost ~3e-5 on a constant
    assert np.allclose(fit, curve, atol=1e-4 * (1 + np.abs(coef).sum()))


def test_bspline_fit_reproduces_a_smooth_curve():
    """A smooth 3-channel curve (period 60 frames) is fitted within 0.1% of its amplitude from every 2nd frame."""
    frames = 240
    t = np.arange(frames)
    curve = np.stack([np.sin(2 * np.pi * t / 60), np.cos(2 * np.pi * t / 90), 0.3 * np.sin(2 * np.pi * t / 75 + 1)], -1)
    samples = sample_frames(frames, 4)
    fit = bspline_fit(samples, curve[samples], frames, 4)
    assert np.abs(fit - curve).max() < 1e-3


def test_bspline_fit_smooths_away_a_one_frame_spike_at_coarse_spacing():
    """At coarse knot spacing a spike on one sample frame spreads out: the fit stays far below the spike."""
    frames, spacing = 200, 32
    samples = sample_frames(frames, spacing)
    values = np.zeros((len(samples), 1))
    values[len(samples) // 2] = 1.0
    fit = bspline_fit(samples, values, frames, spacing)
    assert fit.max() < 0.8 and np.abs(np.diff(fit[:, 0], 3)).max() < 1e-2


# -- independence from the block partition ---------------------------------------------------------
def both_arms(ref: Motion):
    f = ref.num_frames
    t = np.arange(f) / FPS
    extra = np.zeros((f, SK.num_joints))
    extra[:, B] = (0.3 - 0.1 * np.cos(2 * np.pi * 0.25 * t))[:, None] * [-0.5, -0.4, -0.3]
    cb = tip_constraint("b tip", B_TIP, B, goal_positions(ref, B_TIP, extra), tol=1e-6)
    ca = reachable_a(ref)
    ca = tip_constraint(ca.name, A_TIP, A, ca.target_world, tol=1e-6)
    return [ca, cb]


def one_block(constraints, var_joints, stiffness, ancestors):
    """A partition that puts every constraint into one system over all variable joints."""
    return [Block(list(constraints), np.asarray(var_joints), np.repeat(1.0 / stiffness[var_joints], 3))]


def test_result_does_not_depend_on_the_block_partition(monkeypatch):
    """Two independent arms solved as two blocks or as one merged system give the same motion (≤ 1e-4 rad)."""
    ref = reference()
    cons = both_arms(ref)
    blocks = solve_mod.partition(*_partition_args(problem(ref, cons)))
    assert len(blocks) == 2  # the default really splits the problem
    split = solve(problem(ref, cons)).motion
    monkeypatch.setattr(solve_mod, "partition", one_block)
    merged = solve(problem(ref, cons)).motion
    for j in A + B:
        assert turned_by(split, merged, j).max() < 1e-4


def _partition_args(prob: Problem):
    red = solve_mod.Reduced.of(prob)
    return red.constraints, red.var, red.stiffness, red.ancestors


def test_matches_a_brute_force_per_frame_optimum():
    """On a static planar pose the solve equals scipy's per-frame minimum of Σ w_k|d_k|² with the tip on target."""
    frames = 40
    ang = np.zeros((frames, SK.num_joints))
    ang[:, A] = [0.3, 0.7, 0.6]
    ref = planar_motion(ang)
    extra = np.zeros((frames, SK.num_joints))
    extra[:, A] = [0.3, 0.2, 0.3]
    target = goal_positions(ref, A_TIP, extra)
    weights = np.ones(SK.num_joints)
    weights[A] = [3.0, 1.0, 0.5]
    c = tip_constraint("a tip", A_TIP, A, target, tol=1e-7)
    # Without damping the fixed point is the exact least-norm solution (see the xfail above).
    out = solve(problem(ref, [c], weights), SolveOptions(levels=6, iterations=8, damping=1e-9)).motion
    got = 2 * np.arctan2(out.rot_local[:, A, 3], out.rot_local[:, A, 0]) - ang[:, A]

    def tip(d: np.ndarray) -> np.ndarray:
        rot = ref.rot_local[:1].copy()
        rot[0, A] = quat.mul(rot[0, A], quat.from_rotvec(d.reshape(3, 3)))
        return forward(Motion(SK, FPS, np.zeros((1, 3)), rot))[1][0, A_TIP]

    w = np.repeat(weights[A], 3)
    best = minimize(lambda d: 0.5 * np.sum(w * d * d), np.zeros(9), method="SLSQP",
                    constraints=[{"type": "eq", "fun": lambda d: tip(d) - target[0]}],
                    options={"ftol": 1e-12, "maxiter": 200})
    assert best.success
    d_best = best.x.reshape(3, 3)
    assert np.allclose(d_best[:, :2], 0.0, atol=1e-5)  # the optimum stays in the plane
    assert np.allclose(got, d_best[:, 2][None], atol=2e-3), (got[0], d_best[:, 2])
    assert joint_error(out, c).max() < 1e-3


def test_relative_position_moves_the_lead_relative_to_its_base():
    """A RelativePosition constraint puts a_tip at a1 + target (the RV), whatever the base does."""
    ref = reference()
    pos = forward(ref)[1]
    rv = pos[:, A_TIP] - pos[:, A[0]]
    rv = quat.rotate(quat.from_axis_angle(Z, np.full(ref.num_frames, 0.4)), rv)
    c = RelativePosition(name="rv", active=np.ones(ref.num_frames, bool), rows=3, row_scale=1 / 30.0,
                         tol_mean=0.3, tol_max=0.9, error_scale=30.0, lead=A_TIP, base=A[0],
                         target_world=rv, movers=np.array(A))
    out = solve(problem(ref, [c])).motion
    p = forward(out)[1]
    err = np.linalg.norm(p[:, A_TIP] - p[:, A[0]] - rv, axis=-1)
    assert err.mean() <= 0.3 and err.max() <= 0.9
    before = np.linalg.norm(pos[:, A_TIP] - pos[:, A[0]] - rv, axis=-1)
    assert before.mean() > 5.0


def test_partial_resolve_after_a_stiffness_edit_equals_a_full_solve():
    """The edit loop's partial re-solve (only the edited group's blocks) gives exactly the full solve's motion."""
    from stylegraft import bench
    from stylegraft.transfer import build_problem, extract_style, retransfer, transfer

    case = bench.get_case("trex")
    project = bench.case_project(case)
    neutral, styled = bench.source_clips(case.style)
    style = extract_style(neutral, styled, project.source.groups, project.timing, 0.05)
    setup = build_problem(style, bench.make_creature(case.creature, frames=240), project.target,
                          project.mapping, project.timing, project.solve)
    first = transfer(setup, project.solve)
    joints = setup.groups["head"].joints
    setup.problem.stiffness[joints] *= np.linspace(4.0, 1.0, len(joints))
    full, part = transfer(setup, project.solve), retransfer(setup, project.solve, first, joints)
    assert np.abs(full.motion.rot_local - first.motion.rot_local).max() > 1e-3  # the edit matters
    np.testing.assert_allclose(part.motion.rot_local, full.motion.rot_local, atol=1e-10)
