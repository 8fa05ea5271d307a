"""The lower level's fallback chain (PlanLevel), its budget, and the anticipation bounds
(speed envelope, stop, clearance) on the real CasADi solver."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from planners.lower.envelope import EnvelopeConfig, Limits, speed_envelope
from planners.lower.fallback import boundary_margin, braking_plan
from planners.lower.model import yaw_rate
from planners.lower.mpcc import MPCC
from planners.lower.paths import arc_path, straight_path
from planners.lower.problem import N_WEIGHTS
from planners.lower.solvers import DEADLINE_STOP, SolveResult
from planners.types import Conflict, EgoState, Horizon, HumanInput, ObstacleTrack, PlanLevel, VehicleParams
from tests.mpcc_checks import assert_plan_feasible

VEH = VehicleParams()
DTS = Horizon().dts
LANE = 2.5


def _fail_when(planner: MPCC, monkeypatch, predicate) -> None:
    """Every solver of ``planner`` reports a failure for the calls whose parameters match."""
    for solver in planner._solvers.values():
        inner = solver.solve

        def solve(w0, p, *args, _inner=inner, _solver=solver, **kwargs):
            if predicate(_solver, np.asarray(p)):
                nan = np.full(_solver.ocp.nw, np.nan)
                return SolveResult(nan, nan, np.full(len(args[2]), np.nan), False, "simulated failure", 1, math.nan)
            return _inner(w0, p, *args, **kwargs)

        monkeypatch.setattr(solver, "solve", solve)


def _human_weighted(solver, p) -> bool:
    """The parameters carry a human term (beta41 or beta42 > 0 at some node)."""
    lay = solver.ocp.layout
    res_w = p[lay.res_w].reshape(-1, N_WEIGHTS)
    return bool(np.any(res_w[:, 5:] > 0))


def _moving(solver, p) -> bool:
    return bool(p[solver.ocp.layout.v_ref][0] > 0)


def test_first_level_is_shared_with_a_human_and_auto_without(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    assert planner.solve(EgoState(v=6.0), path, (), HumanInput(accel=1.0)).status is PlanLevel.SHARED
    planner.reset()
    auto = planner.config.weights.automation()
    assert planner.solve(EgoState(v=6.0), path, (), HumanInput(accel=1.0), weights=auto).status is PlanLevel.AUTO


def test_automation_serves_when_the_shared_solve_fails(planner: MPCC, monkeypatch) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    _fail_when(planner, monkeypatch, _human_weighted)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput(accel=3.0, steer=0.5))
    assert plan.status is PlanLevel.AUTO and plan.ok
    assert_plan_feasible(plan, path, (), VEH, DTS)


def test_safe_stop_stops_inside_the_road_when_both_solves_fail(planner: MPCC, monkeypatch) -> None:
    path = arc_path(radius=30.0, straight=10.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=8.0)
    _fail_when(planner, monkeypatch, _moving)  # every solve that wants to keep going fails
    car = ObstacleTrack(ident=1, length=4.7, width=1.8, states=np.tile([-30.0, 0.0, 0.0, 0.0], (len(DTS) + 1, 1)))
    plan = planner.solve(EgoState(v=8.0), path, (car,), HumanInput(accel=3.0))
    assert plan.status is PlanLevel.SAFE_STOP and plan.ok
    assert plan.z[-1, 2] == pytest.approx(0.0, abs=1e-3)  # at rest by the horizon's end
    assert_plan_feasible(plan, path, (car,), VEH, DTS)  # road, ellipses and (17e) kept


def test_over_budget_hands_over_without_solving_again(planner: MPCC, monkeypatch) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    good = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    calls = []
    for solver in planner._solvers.values():
        inner = solver.solve

        def slow(*a, _inner=inner, **k):
            calls.append(1)
            time.sleep(0.02)
            nan = np.full(len(a[0]), np.nan)
            return SolveResult(nan, nan, np.full(len(a[4]), np.nan), False, "simulated failure", 1, math.nan)

        monkeypatch.setattr(solver, "solve", slow)
    plan = planner.solve(EgoState(v=float(good.z[1, 2]), delta=float(good.z[1, 4])), path, (), HumanInput(),
                         budget_ms=10.0)
    assert len(calls) == 1  # the first attempt always runs; nothing else fits in 10 ms
    assert plan.status is PlanLevel.SHIFTED  # and no second solve (the fallback levels are numpy)


def test_braking_plan_keeps_the_rollover_bound_unless_that_collides() -> None:
    path = arc_path(radius=15.0, straight=2.0, angle=np.pi / 2, b_left=6.0, b_right=-6.0, v_ref=8.0)
    z0 = np.array([0.0, 0.0, 9.0, 0.0, 0.0, 0.0])
    z, _, hard = braking_plan(z0, path, np.asarray(DTS), VEH, 5.0)
    lat = np.abs(z[:, 2] * yaw_rate(z[:, 2], z[:, 4], VEH))
    assert lat.max() <= VEH.lat_max + 1e-6 and not hard
    assert z[-1, 2] == 0.0
    # a lane too narrow for the wide arc within (17e): it brakes harder or steers tighter, stays on
    # the road, and says that it left the comfortable plan (Plan.obstacle_brake)
    narrow = arc_path(radius=15.0, straight=2.0, angle=np.pi / 2, b_left=1.6, b_right=-1.6, v_ref=8.0)
    z, _, hard = braking_plan(z0, narrow, np.asarray(DTS), VEH, 5.0)
    assert hard and np.min(boundary_margin(z[1:], narrow, VEH)) >= 0.0


def test_speed_envelope_is_the_rollover_speed_reached_at_the_comfortable_deceleration() -> None:
    cfg = EnvelopeConfig()
    path = arc_path(radius=12.0, straight=40.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=10.0, tail=30.0)
    s, v = speed_envelope(path, VEH, cfg, None, 80.0)
    in_turn = (s > 40.0 + cfg.curvature_window / 2) & (s < 40.0 + 12.0 * np.pi / 2 - cfg.curvature_window / 2)
    assert np.allclose(v[in_turn], math.sqrt(VEH.lat_max * 12.0), rtol=0.05)
    # behind the turn the envelope rises no faster than the comfortable deceleration allows
    dv2 = np.diff(v**2) / np.diff(s)
    assert np.all(dv2 >= -2.0 * cfg.decel - 1e-6)
    # a stop 20 m ahead: the envelope is zero there
    _, v_stop = speed_envelope(path, VEH, cfg, 20.0, 80.0)
    assert v_stop[int(20.0 / cfg.ds)] == pytest.approx(0.0, abs=1e-9)


def test_the_human_throttle_is_overridden_before_a_turn(planner: MPCC) -> None:
    """+3 m/s^2 from the human towards a R = 12 m turn 15 m ahead: the plan slows down now and
    enters the turn no faster than (17e) allows, with no fallback."""
    path = arc_path(radius=12.0, straight=15.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=12.0, tail=30.0)
    plan = planner.solve(EgoState(v=10.0), path, (), HumanInput(accel=3.0))
    assert plan.status is PlanLevel.SHARED
    assert plan.command()[0] < 0.0  # braking already, against the human's throttle
    in_turn = (plan.z[:, 5] > 15.0 + 3.0) & (plan.z[:, 5] < 15.0 + 12.0 * np.pi / 2)
    assert in_turn.any() and plan.z[in_turn, 2].max() <= 3.5  # from 10 m/s, while the human asks for more
    assert_plan_feasible(plan, path, (), VEH, DTS)


def test_a_stop_bound_holds_against_a_human_who_accelerates(planner: MPCC) -> None:
    path = straight_path(100.0, LANE, -LANE, v_ref=10.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput(accel=3.0), limits=Limits(stop=12.0))
    assert plan.ok and plan.z[:, 5].max() <= 12.0 + 1e-3 and plan.z[-1, 2] < 0.1


def test_a_committed_conflict_keeps_the_ego_moving_against_a_human_who_brakes(planner: MPCC) -> None:
    path = arc_path(radius=12.0, straight=2.0, angle=np.pi / 2, b_left=LANE, b_right=-LANE, v_ref=6.0, tail=30.0)
    area = Conflict(enter=-2.0, exit=14.0, committed=True)
    plan = planner.solve(EgoState(v=2.0), path, (), HumanInput(accel=-7.0), limits=Limits(conflict=area))
    assert plan.ok
    assert plan.z[-1, 5] >= 0.8 * 5.0  # still moving on: at least the clearance profile
    inside = plan.z[:, 5] < area.exit
    assert plan.z[inside, 2][1:].min() > 0.5  # never at rest inside the area
    # without the commitment the plan follows the human's brake
    planner.reset()
    free = planner.solve(EgoState(v=2.0), path, (), HumanInput(accel=-7.0))
    assert free.command()[0] < -3.0 and free.z[10, 2] < 0.1
    assert plan.command()[0] > free.command()[0] + 1.0


def _deadline_now(planner: MPCC, monkeypatch, results: list) -> None:
    """Every SQP solve of ``planner`` gets a deadline already past (the step it starts with is taken)."""
    for solver in planner._solvers.values():
        inner = solver.solve

        def solve(*a, _inner=inner, **k):
            k["deadline"] = time.perf_counter()
            res = _inner(*a, **k)
            results.append((k.get("one_iteration", False), res))
            return res

        monkeypatch.setattr(solver, "solve", solve)


def test_a_solve_stops_at_its_deadline_and_goes_on_next_cycle(planner: MPCC, monkeypatch) -> None:
    # a cold start 1.5 m off the lane centre, turned away from it: an SQP needs several iterations
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    ego = EgoState(y=1.5, phi=0.2, v=6.0)
    planner.reset()
    free = planner.solve(ego, path, (), HumanInput())
    assert free.iterations > 1  # without a deadline the cold solve takes more than its first step
    results: list = []
    _deadline_now(planner, monkeypatch, results)
    planner.reset()
    plan = planner.solve(ego, path, (), HumanInput())
    full = [res for one, res in results if not one]
    assert full and all(res.iterations == 1 and res.status == DEADLINE_STOP for res in full)
    # one iteration from a cold start leaves slack: a fallback serves, and the cut solve's iterate
    # and duals, not the fallback plan, warm-start the next cycle
    assert not plan.status.solved
    assert planner._warm is not None and planner._warm.lam_x is not None


def test_safety_violation_measures_how_far_a_plan_leaves_the_road() -> None:
    from planners.lower.fallback import safety_violation

    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    m = len(DTS)
    z = np.zeros((m + 1, 6))
    z[:, 0] = np.linspace(0.0, 20.0, m + 1)
    z[:, 2], z[:, 5] = 5.0, z[:, 0]
    none = np.zeros((0, 1))
    inside = safety_violation(z, path, none, np.zeros(0, bool), VEH)
    assert inside == 0.0
    z[5:, 1] = LANE  # the centre on the left boundary: the left corners half a width beyond it
    out = safety_violation(z, path, none, np.zeros(0, bool), VEH)
    assert out == pytest.approx(VEH.width / 2, abs=0.05) and out > 0.02  # beyond any check tolerance
    z[5:, 1] = np.nan
    assert safety_violation(z, path, none, np.zeros(0, bool), VEH) == math.inf


def test_a_replay_may_miss_the_road_and_ellipses_late_in_the_horizon_only() -> None:
    """MPCCConfig.replay_slope: an unconverged iterate's open-loop replay keeps (14)/(16) strictly
    up to replay_firm_s and within a growing allowance beyond; (17e) gets none."""
    from planners.lower.fallback import safety_violation
    from planners.lower.mpcc import MPCCConfig

    cfg = MPCCConfig()
    allowance = MPCC(cfg)._replay_allowance()
    t = np.asarray(cfg.horizon.times)[1:]
    assert np.all(allowance[t <= cfg.replay_firm_s] == 0.0) and allowance[-1] == pytest.approx(
        cfg.replay_slope * (t[-1] - cfg.replay_firm_s))
    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    m = len(DTS)
    z = np.zeros((m + 1, 6))
    z[:, 0] = np.linspace(0.0, 20.0, m + 1)
    z[:, 2], z[:, 5] = 5.0, z[:, 0]
    none, act = np.zeros((0, 1)), np.zeros(0, bool)
    half = VEH.width / 2
    late = t > cfg.replay_firm_s + 2.0
    z[1:, 1] = np.where(late, LANE - half + 0.1, 0.0)  # the corners 0.1 m off the road, only 3 s ahead
    assert safety_violation(z, path, none, act, VEH) == pytest.approx(0.1, abs=0.02)
    assert safety_violation(z, path, none, act, VEH, allowance=allowance) == 0.0
    z[1:, 1] = np.where(t <= cfg.replay_firm_s, LANE - half + 0.1, 0.0)  # the same, within the firm time
    assert safety_violation(z, path, none, act, VEH, allowance=allowance) == pytest.approx(0.1, abs=0.02)
    z[1:, 1] = 0.0
    z[1:, 4] = np.where(late, 0.2, 0.0)  # steering 0.2 rad at 5 m/s, 3 s ahead: past (17e)
    lat = float(np.max(np.abs(z[1:, 2] * yaw_rate(z[1:, 2], z[1:, 4], VEH)))) - VEH.lat_max
    assert lat > 0.1 and safety_violation(z, path, none, act, VEH, allowance=allowance) == pytest.approx(lat)
    assert safety_violation(z, path, none, act, VEH, allowance=allowance, rollover=False) == 0.0  # (14)/(16) only


def test_a_solve_its_deadline_cut_is_judged_by_its_replay(monkeypatch) -> None:
    """A warm SQP solve cut after its first step, its dynamics gaps above accept_pr, is an
    unconverged iterate like a real-time iteration's: accepted when its replay keeps the
    constraints (it had been rejected as not converged, and a fallback served)."""
    from planners.lower.fallback import safety_violation
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.solvers import SolverOptions

    planner = MPCC(MPCCConfig(budget_ms=1000.0, solver=SolverOptions(backend="sqp")))
    planner.prepare()
    path = arc_path(30.0, 20.0, 1.2, LANE, -LANE, v_ref=8.0)
    ego = EgoState(v=7.0)
    assert planner.solve(ego, path, (), HumanInput()).status is PlanLevel.SHARED
    results: list = []
    _deadline_now(planner, monkeypatch, results)
    ego = EgoState(v=7.3, delta=0.02)  # a cycle later: the shifted plan is no longer a solution
    plan = planner.solve(ego, path, (), HumanInput())
    first = results[0][1]
    assert first.status == DEADLINE_STOP and first.iterations == 1 and not first.success
    assert plan.status is PlanLevel.SHARED
    none = np.zeros((0, 1))
    assert safety_violation(plan.z, path, none, np.zeros(0, bool), VEH) <= planner.config.safety_tol


@pytest.mark.parametrize("present_tol, served", [(0.1, PlanLevel.SHARED), (0.0, PlanLevel.BRAKE)])
def test_a_plan_no_worse_than_the_present_state_is_accepted(present_tol, served):
    """Stopped by a braking plan just inside a parked car's ellipse (16), the ego's own state
    needs slack: a plan that needs no more than that is accepted (present_tol), or every cycle
    fell to the braking plan until the episode ended (overtake, stress seed 7103: 464 of 500)."""
    from planners.lower.fallback import present_margins
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.problem import obstacle_params

    cfg = MPCCConfig(budget="iterations", present_tol=present_tol)
    path = straight_path(100.0, 1.75, -5.25, 8.0)
    car = ObstacleTrack(1, 4.7, 1.8, np.tile([4.6, -1.54, 0.0, 0.0], (31, 1)))  # 0.1 m ahead, half in the lane
    data, active = obstacle_params(cfg.shape(3, 1), [car], cfg.ellipse_a_min, cfg.ellipse_b_min,
                                   cfg.ellipse_growth, cfg.ellipse_rate)
    now = max(0.0, -min(present_margins(np.zeros(6), path, data, active, cfg.vehicle, True, cfg.n_circles)))
    assert 0.05 < now < 0.1
    planner = MPCC(cfg)
    for _ in range(3):
        plan = planner.solve(EgoState(v=0.0), path, (car,), HumanInput())
        assert plan.status is served
        assert plan.max_slack <= max(now, cfg.slack_tol) + 1e-3  # never deeper in than it is
        assert np.max(plan.z[:, 0]) < 0.05  # and stays where it is



def test_inside_an_ellipse_a_plan_may_be_as_deep_as_the_present_state_and_no_deeper():
    """The present-state allowance raises the tolerances to what z0 leaves (14)/(16), and no
    further: with the base tolerance added on top, each cycle's plan could go safety_tol deeper
    than the last, and the ego crept into a queued car's ellipse and clipped its corner (overtake,
    stress seed 30002: the replays accepted 0.015 -> 0.036 radii in three cycles). A plan that
    needs the raise keeps its circles no nearer the boxes than min(z0's, present_clearance): the
    shifted plan slid along an inner level set of the ellipse into the car's body (the same seed).
    z0's margins are evaluated only when a value is beyond the base tolerance."""
    from planners.lower.mpcc import PRESENT_EPS, MPCCConfig, _Tolerances

    cfg = MPCCConfig()
    calls = []
    far, near = np.zeros((31, 6)), np.ones((31, 6))  # two plans: their box margins below

    def margins(bound: float, ellipse: float):
        return lambda: calls.append(1) or (bound, ellipse)

    def boxes(now: float):
        return lambda z: now if z is None else (0.5 if z is far else 0.05)

    inside = _Tolerances(cfg, margins(1.0, -0.05), boxes(0.3))  # 0.05 radii inside an ellipse, 0.3 m off its box
    assert inside.safe(cfg.safety_tol, near) and not calls  # within the base tolerance: z0 is not looked at
    assert inside.safe(0.05, far) and inside.safe(0.05 + 0.5 * PRESENT_EPS, far) and inside.slack_ok(0.05, far)
    assert not inside.safe(0.05 + 2 * PRESENT_EPS, far) and not inside.slack_ok(0.06, far) and len(calls) == 1
    assert not inside.safe(0.05, near) and not inside.slack_ok(0.05, near)  # nearer the box than present_clearance
    touching = _Tolerances(cfg, margins(1.0, -0.05), boxes(0.05))  # z0 as near as the plan: it may stay there
    assert touching.safe(0.05, near) and not _Tolerances(cfg, margins(1.0, -0.05), boxes(0.08)).safe(0.05, near)
    outside = _Tolerances(cfg, margins(1.0, 0.3), boxes(1.0))
    assert outside.safe(cfg.safety_tol, far) and not outside.safe(cfg.safety_tol + 2 * PRESENT_EPS, far)
    edge = _Tolerances(cfg, margins(0.04, 0.3), boxes(1.0))  # the body 0.04 m from the edge, boundary_margin 0.1 asked
    assert edge.slack_ok(cfg.boundary_margin - 0.04, far) and not edge.slack_ok(cfg.boundary_margin - 0.03, far)
    deep = _Tolerances(cfg, margins(1.0, -0.5), boxes(1.0))  # beyond present_tol: capped there
    assert deep.safe(cfg.present_tol, far) and not deep.safe(cfg.present_tol + 2 * PRESENT_EPS, far)


def test_beside_a_slower_car_in_the_lane_the_path_turns_into_the_brake_goes_straight_on() -> None:
    """Every path-following braking plan turns in behind a slower car's front when the path
    changes into its lane: the fifth brakes straight on, clear of it (map-e6mini, stress seed
    30005: the ego at 10 m/s 2.5 m beside a car at 8.5 m/s, braking along the path, hit it)."""
    from planners.lower.fallback import collision_margin
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.paths import reference_from_polyline
    from planners.lower.problem import obstacle_params

    x = np.linspace(-5.0, 120.0, 251)
    y = 3.5 * np.clip(x / 25.0, 0.0, 1.0) ** 2 * (3.0 - 2.0 * np.clip(x / 25.0, 0.0, 1.0))  # a lane change left
    path = reference_from_polyline(x, y, 6.0, -6.0, pieces=24, order=3, v_ref=10.0, s_origin=5.0)
    cfg = MPCCConfig()
    t = np.asarray(cfg.horizon.times)
    car = ObstacleTrack(1, 4.7, 1.8, np.column_stack([1.0 + 8.5 * t, np.full_like(t, 2.5), 0 * t, np.full_like(t, 8.5)]))
    data, active = obstacle_params(cfg.shape(3, 1), [car], cfg.ellipse_a_min, cfg.ellipse_b_min,
                                   cfg.ellipse_growth, cfg.ellipse_rate)
    z0 = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    z, _, hard = braking_plan(z0, path, np.asarray(DTS), VEH, 5.0, obstacle_data=data, active=active)
    assert hard and np.min(collision_margin(z, data, active, VEH)) >= 0.0
    assert np.max(np.abs(z[:, 1])) < 0.3 and z[-1, 2] == 0.0  # straight on, to a stop


@pytest.mark.parametrize("speed", [0.0, 2.0, 8.0])
def test_the_ellipse_of_16_holds_the_obstacles_box_grown_by_the_ego_circles(speed) -> None:
    """An ego circle whose centre keeps (16) does not touch the obstacle's box: every point of the
    box grown by the circle radius is inside the enlarged ellipse. With the semi-axes a + r, b + r
    of eq. (16) alone the rounded corners poke out by 2.2 % of the radius for a car at rest, and
    the ego's front corner met a stopped car's pulling out of a queue (overtake, stress seed 30002)."""
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.problem import obstacle_params
    from planners.lower.terms import circle_layout, collision_terms

    cfg = MPCCConfig()
    car = ObstacleTrack(1, 4.7, 1.8, np.tile([10.0, 3.0, 0.3, speed], (31, 1)))
    data, active = obstacle_params(cfg.shape(3, 1), [car], cfg.ellipse_a_min, cfg.ellipse_b_min,
                                   cfg.ellipse_growth, cfg.ellipse_rate)
    _, r = circle_layout(cfg.vehicle, cfg.n_circles)
    theta = np.linspace(0.0, 2.0 * np.pi, 721)
    sx, sy = np.sign(np.cos(theta)), np.sign(np.sin(theta))  # the rounded box, in the car's frame
    lx, ly = sx * 2.35 + r * np.cos(theta), sy * 0.9 + r * np.sin(theta)
    c, s = math.cos(0.3), math.sin(0.3)
    pts = np.zeros((len(theta), 6))
    pts[:, 0], pts[:, 1] = 10.0 + c * lx - s * ly, 3.0 + s * lx + c * ly
    values = collision_terms(pts, data[0, 0], np.zeros(1), r)[0]  # a circle centred at each point
    assert np.max(values) <= 1e-6  # inside or on the ellipse (to the 1e-6 under its root): (16) keeps every such centre out


def test_a_real_time_step_that_overshoots_is_shortened_towards_the_plan_that_served(monkeypatch) -> None:
    """A real-time iteration whose full step leaves (17e) and whose rescue stops short too (no
    time left) is damped towards the last plan shifted (MPCCConfig.rti_damping): a shorter step
    whose replay keeps (14)/(16)/(17e) serves at the same level; without damping the next level did."""
    from planners.lower.fallback import safety_violation
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.solvers import SolverOptions

    path = straight_path(100.0, LANE, -LANE, v_ref=8.0)
    served = {}
    for damping in ((0.5, 0.25), ()):
        planner = MPCC(MPCCConfig(budget_ms=1000.0, rti_damping=damping, solver=SolverOptions(backend="rti")))
        planner.prepare()
        assert planner.solve(EgoState(v=8.0), path, (), HumanInput()).status is PlanLevel.SHARED
        for solver in planner._solvers.values():
            inner = solver.solve

            def overshoot(w0, p, *a, _inner=inner, _ocp=solver.ocp, **k):
                # every step overshoots: a steering-rate doublet on the first second (0.05 rad of
                # steering, 1.2 m/s^2 at 8 m/s) leaves (17e) and the lane; a quarter of it does not.
                # The rescue stops short, as when the deadline cuts it
                res = _inner(w0, p, *a, **k)
                z, u = _ocp.split(res.w)
                u[:5, 0] += 0.1
                u[5:10, 0] -= 0.1
                return dataclasses.replace(res, w=_ocp.join(z, u), success=False, status="Maximum_Iterations_Exceeded")

            monkeypatch.setattr(solver, "solve", overshoot)
        plan = planner.solve(EgoState(y=0.05, v=8.0), path, (), HumanInput())
        served[damping] = plan
        monkeypatch.undo()
    damped, undamped = served[(0.5, 0.25)], served[()]
    assert undamped.status is not PlanLevel.SHARED  # the full step's replay left (17e): the next level served
    assert damped.status is PlanLevel.SHARED and "step x" in damped.solver_status
    none = np.zeros((0, 1))
    assert safety_violation(damped.z, path, none, np.zeros(0, bool), VEH) <= MPCCConfig().safety_tol
    lat = np.abs(damped.z[1:, 2] * yaw_rate(damped.z[1:, 2], damped.z[1:, 4], VEH))
    assert lat.max() <= VEH.lat_max + MPCCConfig().safety_tol


def test_the_command_of_an_accepted_plan_keeps_the_rollover_bound_exactly(monkeypatch) -> None:
    """A plan is accepted within the replay's tolerance (safety_tol), but the state its command
    reaches (node 1) keeps (17e) exactly: its first steering step is shortened to the bound
    (the car had reached 0.601-0.604 m/s^2 against 0.6 under accepted plans)."""
    from planners.lower.mpcc import MPCCConfig
    from planners.lower.solvers import SolverOptions

    path = arc_path(30.0, 20.0, 1.2, LANE, -LANE, v_ref=4.2)
    planner = MPCC(MPCCConfig(budget_ms=1000.0, solver=SolverOptions(backend="rti")))
    planner.prepare()
    ego = EgoState(v=4.2, delta=math.atan(VEH.wheelbase / 30.0))
    assert planner.solve(ego, path, (), HumanInput()).status is PlanLevel.SHARED
    over = 1.01 * VEH.lat_max  # within the replay's tolerance
    for solver in planner._solvers.values():
        inner = solver.solve

        def past_the_bound(w0, p, *a, _inner=inner, _ocp=solver.ocp, **k):
            res = _inner(w0, p, *a, **k)
            z, u = _ocp.split(res.w)
            v1 = z[1, 2]
            u[0, 0] = (math.atan(over * VEH.wheelbase / v1**2) - z[0, 4]) / DTS[0]
            return dataclasses.replace(res, w=_ocp.join(z, u), success=False, status="Maximum_Iterations_Exceeded")

        monkeypatch.setattr(solver, "solve", past_the_bound)
    plan = planner.solve(ego, path, (), HumanInput())
    assert plan.status is PlanLevel.SHARED
    lat1 = abs(plan.z[1, 2] * yaw_rate(plan.z[1, 2], plan.z[1, 4], VEH))
    _, steer = plan.command()
    assert lat1 <= VEH.lat_max and abs(plan.z[1, 2] ** 2 * math.tan(steer) / VEH.wheelbase) <= VEH.lat_max
    assert lat1 >= 0.99 * VEH.lat_max  # shortened to the bound, not further
