"""Behaviour of the lower-level MPCC (issue 4, item 4).

One MPCC object serves the whole module (its solver is built once; the generated C is
compiled once per machine and cached on disk), each test resets it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from planners.lower.model import rk4_step
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights
from planners.lower.paths import arc_path, reference_from_polyline, straight_path
from planners.lower.solvers import SolveResult
from planners.types import EgoState, Horizon, HumanInput, ObstacleTrack, PlanLevel, ReferencePath, VehicleParams
from tests.mpcc_checks import assert_plan_feasible, body_corners, violations

VEH = VehicleParams()
DTS = Horizon().dts
LANE = 2.5  # half of a 5 m lane (Scenario III)


def static_car(x: float, y: float = 0.0) -> ObstacleTrack:
    st = np.zeros((len(DTS) + 1, 4))
    st[:, 0], st[:, 1] = x, y
    return ObstacleTrack(ident=7, length=VEH.length, width=VEH.width, states=st)


# ----------------------------------------------------------------------------- convergence


def test_straight_road_cold_start(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput(accel=1.0))
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    assert_plan_feasible(plan, path, (), VEH, DTS)
    assert np.max(np.abs(plan.z[:, 1])) < 0.05  # stays on the centre line
    assert plan.z[-1, 2] > 7.5  # approaches v_ref = 8 m/s
    assert plan.max_slack <= planner.config.slack_tol
    assert plan.solve_ms > 0 and plan.iterations >= 1


def test_curve_cold_start(planner: MPCC) -> None:
    path = arc_path(radius=40.0, straight=5.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=8.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    assert_plan_feasible(plan, path, (), VEH, DTS)
    assert plan.z[-1, 3] > 0.3  # turned left with the road
    lateral = path.evaluate(plan.z[:, 5])[1] - plan.z[:, 1]
    assert np.max(np.abs(lateral)) < 1.0


def test_obstacle_in_lane_is_avoided(planner: MPCC) -> None:
    """A stopped car in a single lane that cannot be passed: the plan stops behind it."""
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    obstacles = (static_car(25.0),)
    plan = planner.solve(EgoState(v=8.0), path, obstacles, HumanInput())
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    assert_plan_feasible(plan, path, obstacles, VEH, DTS)
    assert plan.z[-1, 2] < 1.0  # stopped (or nearly)
    assert np.max(body_corners(plan.z, VEH)[..., 0]) < 25.0 - VEH.length / 2  # behind its tail


def test_lane_change_reference_passes_the_obstacle(planner: MPCC) -> None:
    """The upper level routes around a stopped car (an S-curve into the left lane of a two-lane
    road): the plan follows it past the car at speed, beside it rather than through it."""
    x = np.linspace(-5.0, 110.0, 600)
    y = 5.0 * np.clip((x - 3.0) / 17.0, 0.0, 1.0)
    y = 5.0 * (0.5 - 0.5 * np.cos(np.pi * y / 5.0))  # smooth 5 m shift between x = 3 and 20
    path = reference_from_polyline(x, y, 7.5 - y, -2.5 - y, pieces=8, order=3, v_ref=8.0, s_origin=5.0)
    obstacles = (static_car(25.0),)
    plan = planner.solve(EgoState(v=8.0), path, obstacles, HumanInput(), weights=MPCCWeights(beta41=0, beta42=0))
    assert plan.ok, plan.solver_status
    assert_plan_feasible(plan, path, obstacles, VEH, DTS)
    beside = np.abs(plan.z[:, 0] - 25.0) < 5.0
    assert beside.any() and np.min(plan.z[beside, 1]) > 3.5  # in the left lane while level with it
    assert np.min(plan.z[:, 2]) > 5.0  # no emergency stop


@pytest.mark.parametrize("case", ["straight", "curve", "obstacle"])
def test_numpy_check_can_fail(planner: MPCC, case: str) -> None:
    """The independent check is not vacuous: a perturbed plan is rejected."""
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    bad_z = plan.z.copy()
    if case == "straight":
        bad_z[5, 0] += 0.1  # breaks the dynamics
        key = "dynamics (17d)"
    elif case == "curve":
        bad_z[5:, 1] += 2.0  # across the left boundary
        key = "left boundary (14b)"
    else:
        key = "ellipses (16)"
    bad = type(plan)(times=plan.times, z=bad_z, u=plan.u)
    obstacles = (static_car(float(plan.z[10, 0])),) if case == "obstacle" else ()
    assert violations(bad, path, obstacles, VEH, DTS)[key] > 1e-3


# ----------------------------------------------------------------------------- shared control


def test_high_human_weight_follows_a_safe_human(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    ego = EgoState(v=6.0, delta=0.02)
    human = HumanInput(accel=0.5, steer=0.02)  # a gentle left drift: safe for seconds
    deviation = []
    for beta in (0.0, 10.0, 100.0, 1000.0):
        planner.reset()
        plan = planner.solve(ego, path, (), human, weights=MPCCWeights(beta41=beta, beta42=beta))
        assert plan.ok
        accel, steer = plan.command()
        deviation.append((abs(accel - human.accel), abs(steer - human.steer)))
    acc_dev, steer_dev = np.array(deviation).T
    assert acc_dev[0] > 1.0 and steer_dev[0] > 0.015  # automation: speed up to v_ref, steer back
    assert acc_dev[2] < 0.01 and steer_dev[2] < 0.006  # beta41 = beta42 = 100: the human's input
    assert np.all(np.diff(steer_dev) <= 1e-6) and np.all(np.diff(acc_dev) <= 1e-6)


def test_full_automation_ignores_the_human(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    ego = EgoState(v=6.0)
    zero = MPCCWeights(beta41=0.0, beta42=0.0)
    plans = []
    for human in (HumanInput(), HumanInput(accel=2.0, steer=0.3), HumanInput(accel=-5.0, steer=-0.3)):
        planner.reset()
        plans.append(planner.solve(ego, path, (), human, weights=zero))
    assert all(p.ok for p in plans)
    for p in plans[1:]:
        np.testing.assert_allclose(p.u, plans[0].u, atol=1e-6)
    planner.reset()  # with the paper's weights the same human input does change the plan
    shared = planner.solve(ego, path, (), HumanInput(accel=2.0, steer=0.3))
    assert np.max(np.abs(shared.u - plans[0].u)) > 0.05


def lane_in_ego_frame(z: np.ndarray, v_ref: float) -> ReferencePath:
    """The straight world lane y = 0 (5 m wide) as a reference path in the ego frame of z."""
    xs = np.linspace(z[0] - 5.0, z[0] + 120.0, 300)
    c, s = math.cos(z[3]), math.sin(z[3])
    lx, ly = c * (xs - z[0]) - s * z[1], -s * (xs - z[0]) - c * z[1]
    return reference_from_polyline(lx, ly, LANE, -LANE, pieces=4, order=3, v_ref=v_ref, s_origin=5.0)


@pytest.mark.parametrize("beta4", [1.0, 100.0])
def test_human_step_towards_the_boundary_stays_inside(planner: MPCC, beta4: float) -> None:
    """Scenario III: a sudden 36 deg left step held for 6 s; the closed loop keeps the body in
    the lane.  With beta41 = beta42 = 100 the cost alone would follow the human out of the
    lane, so there the boundary constraint (14) is what holds the car."""
    z = np.array([0.0, 0.0, 6.0, 0.0, 0.0, 0.0])  # world frame == ego frame at t = 0
    human = HumanInput(accel=0.0, steer=VEH.steer_max)
    weights = MPCCWeights(beta41=beta4, beta42=beta4)
    steers, reach = [], []
    for _ in range(60):
        plan = planner.solve(EgoState(v=z[2], delta=z[4]), lane_in_ego_frame(z, 6.0), (), human, weights=weights)
        assert plan.ok, plan.status
        steers.append(plan.command()[1])
        z = rk4_step(z, plan.u[0], 0.1, VEH)
        reach.append(np.max(np.abs(body_corners(z[None, :], VEH)[0][:, 1])))
        assert reach[-1] <= LANE + 0.01, f"body left the lane by {reach[-1] - LANE:.3f} m"
    assert max(steers) < 0.5 * VEH.steer_max  # the planner intervened
    assert max(steers) > 0.01  # and still leaned towards the human
    if beta4 > 10:
        margin = planner.config.boundary_margin
        assert max(reach) > LANE - margin - 0.05  # the boundary constraint (with its margin) was active


# ----------------------------------------------------------------------------- failure handling


def test_impossible_case_brakes(planner: MPCC) -> None:
    """A car appears 3 m ahead at 8 m/s: no plan avoids its ellipse; fall back to braking."""
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    plan = planner.solve(EgoState(v=8.0), path, (static_car(4.0),), HumanInput(accel=2.0))
    assert plan.status is PlanLevel.BRAKE
    assert np.all(np.isfinite(plan.z)) and np.all(np.isfinite(plan.u))
    accel, steer = plan.command()
    assert accel <= -planner.config.brake_decel + 1e-9 and math.isfinite(steer)
    assert np.all(np.diff(plan.z[:, 2]) <= 1e-9) and plan.z[-1, 2] == pytest.approx(0.0, abs=1e-9)
    assert plan.max_slack > planner.config.slack_tol


def test_narrow_road_brakes_and_never_raises(planner: MPCC) -> None:
    path = straight_path(100.0, 0.5, -0.5, v_ref=8.0)  # narrower than the car
    plan = planner.solve(EgoState(v=5.0), path, (), HumanInput())
    assert not plan.status.solved
    assert all(math.isfinite(c) for c in plan.command())


def test_garbage_input_never_raises(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    broken = type(path)(breaks=path.breaks, coeffs=np.full_like(path.coeffs, np.nan), v_ref=8.0)
    plan = planner.solve(EgoState(v=5.0), broken, (), HumanInput())
    assert plan.status is PlanLevel.BRAKE
    assert all(math.isfinite(c) for c in plan.command())
    bad_track = ObstacleTrack(ident=1, length=4.7, width=1.8, states=np.zeros((3, 4)))  # wrong length
    plan = planner.solve(EgoState(v=5.0), path, (bad_track,), HumanInput())
    assert plan.status is PlanLevel.BRAKE and "states" in plan.solver_status


def test_shifted_previous_plan_is_the_first_fallback(planner: MPCC, monkeypatch: pytest.MonkeyPatch) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    good = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    assert good.ok
    solver = planner.solver(3, 0)
    fail = SolveResult(
        w=np.full(solver.ocp.nw, np.nan), lam_x=np.zeros(1), lam_g=np.zeros(1), success=False,
        status="simulated failure", iterations=0, cost=math.nan,
    )
    monkeypatch.setattr(solver, "solve", lambda *a, **k: fail)
    ego = EgoState(v=float(good.z[1, 2]), delta=float(good.z[1, 4]))
    nxt = planner.solve(ego, path, (), HumanInput())
    assert nxt.status is PlanLevel.SHIFTED and nxt.solver_status.startswith("simulated failure")
    # the shifted plan continues the good one from the new ego state
    np.testing.assert_allclose(nxt.u[:9], good.u[1:10], atol=1e-9)
    assert_plan_feasible(nxt, path, (), VEH, DTS)
    # an obstacle that the shifted plan would hit: the chain goes on to braking
    nxt2 = planner.solve(ego, path, (static_car(float(nxt.z[12, 0])),), HumanInput())
    assert nxt2.status is PlanLevel.BRAKE


# ----------------------------------------------------------------------------- warm start


def test_warm_start_needs_fewer_iterations(planner: MPCC) -> None:
    path = arc_path(radius=40.0, straight=5.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=8.0)
    first = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    nxt = EgoState(v=float(first.z[1, 2]), delta=float(first.z[1, 4]))
    warm = planner.solve(nxt, path, (), HumanInput())
    planner.reset()  # the same problem from a cold start
    cold = planner.solve(nxt, path, (), HumanInput())
    assert first.ok and warm.ok and cold.ok
    # measured: 2 warm against 3 cold; with warm starting doing nothing they would be equal
    assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)


def test_command_maps_the_first_input() -> None:
    from planners.types import Plan

    times = Horizon().times
    z = np.zeros((31, 6))
    z[0, 4] = 0.1
    u = np.zeros((30, 2))
    u[0] = (0.05, -2.0)
    accel, steer = Plan(times=times, z=z, u=u).command()
    assert accel == -2.0 and steer == pytest.approx(0.1 + 0.05 * 0.1)


def test_bad_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="slack_tol"):
        MPCCConfig(slack_tol=-1.0)
    with pytest.raises(ValueError, match="beta41"):
        MPCCWeights(beta41=-1.0)
    with pytest.raises(ValueError, match="decay_index"):
        MPCCConfig(decay_index="hours")
    # a range declared with bounded() holds for a config built in code too (planners.types.check_bounds)
    with pytest.raises(ValueError, match=r"MPCCConfig\.recovery_budget_factor must be a number >= 1"):
        MPCCConfig(recovery_budget_factor=0.5)
    with pytest.raises(ValueError, match=r"MPCCConfig\.budget_ms"):
        MPCCConfig(budget_ms="fast")
    from planners.lower.solvers import SolverOptions

    with pytest.raises(ValueError, match="backend"):
        SolverOptions(backend="forces")
    with pytest.raises(ValueError, match="beta7"):
        MPCC(MPCCConfig())._weights({"beta7": 1.0})
