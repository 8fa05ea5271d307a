"""Paths no test reached (issue 10, item 8): reference-path reuse with replan_period > 1, the
upper level's error fallback, the metric values of ``summarize``, ``n_circles`` other than 4, and
the drift and aggressive humans."""
from __future__ import annotations

import dataclasses
import math
import time

import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401 - registers the envs
from hmpc_env.metrics import body_distance, summarize
from planners import hierarchical
from planners.geometry import body_corners as planar_corners
from planners.hierarchical import HierarchicalPlanner, PlannerConfig
from planners.lower.mpcc import MPCC, MPCCConfig
from planners.lower.paths import straight_path
from planners.types import EgoState, Horizon, HumanInput, ObstacleTrack, PathStatus, PlanLevel, VehicleParams
from planners.warmup import straight_input
from tests.mpcc_checks import body_corners, violations

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("untested_paths")


def _counting_upper(monkeypatch, fail_at=()):
    """Count the upper level's calls; raise on the calls numbered in ``fail_at`` (0-based)."""
    calls = []
    inner = hierarchical.plan_reference

    def plan_reference(*args, **kwargs):
        calls.append(len(calls))
        if calls[-1] in fail_at:
            raise RuntimeError("simulated upper-level failure")
        return inner(*args, **kwargs)

    monkeypatch.setattr(hierarchical, "plan_reference", plan_reference)
    return calls


def _drive(planner, cycles: int, step: float = 0.5):
    """Cycles of the planner on the straight warm-up road, the ego ``step`` m further each time."""
    base = straight_input(planner.config.lower.horizon.times, obstacle=False)
    return [planner.plan(dataclasses.replace(base, world_pose=(k * step, 0.0, 0.0))) for k in range(cycles)]


@pytest.fixture(scope="module")
def planner() -> HierarchicalPlanner:
    return HierarchicalPlanner(PlannerConfig())


@pytest.mark.parametrize("period,upper_calls", [(1, 7), (3, 3)])
def test_replan_period_reuses_the_reference_path(planner, monkeypatch, period, upper_calls):
    planner.config = dataclasses.replace(planner.config, replan_period=period, late_reuse_max=0)
    planner.reset()
    calls = _counting_upper(monkeypatch)
    results = _drive(planner, 7)
    assert len(calls) == upper_calls
    assert [r.replanned for r in results] == [k % period == 0 for k in range(7)]
    for r in results:
        assert r.status is PlanLevel.SHARED and all(math.isfinite(c) for c in r.command)
        x, y, _ = r.path.evaluate(np.array([0.0]))[:3]
        assert abs(float(x[0])) < 0.05 and abs(float(y[0])) < 0.05  # the kept path is moved: the ego is at s = 0


@pytest.mark.parametrize("late_reuse_max,budget,replanned", [
    (2, "wall", [True, False, False, True, False, False, True]),
    (1, "wall", [True, False, True, False, True, False, True]),
    (0, "wall", [True] * 7),
    (2, "iterations", [True] * 7),  # plans that do not depend on the machine
])
def test_an_upper_level_that_would_end_the_cycle_late_keeps_the_last_path(planner, monkeypatch, late_reuse_max,
                                                                          budget, replanned):
    """An upper level slower than the whole budget: the kept path serves at most late_reuse_max
    cycles in a row, and the lower level still solves on it."""
    lower = dataclasses.replace(planner.config.lower, budget=budget)
    monkeypatch.setattr(planner, "config", dataclasses.replace(planner.config, replan_period=1, budget_ms=5.0,
                                                               late_reuse_max=late_reuse_max, lower=lower))
    monkeypatch.setattr(planner.mpcc, "config", lower)  # both restored after the test
    planner.reset()
    inner = hierarchical.plan_reference

    def slow_upper(*args, **kwargs):
        time.sleep(0.012)  # 12 ms: its estimate alone is past the 5 ms budget
        return inner(*args, **kwargs)

    monkeypatch.setattr(hierarchical, "plan_reference", slow_upper)
    results = _drive(planner, 7)
    assert [r.replanned for r in results] == replanned
    for r in results:
        assert r.status.solved and all(math.isfinite(c) for c in r.command)
        x, y, _ = r.path.evaluate(np.array([0.0]))[:3]
        assert abs(float(x[0])) < 0.05 and abs(float(y[0])) < 0.05  # the kept path is moved: the ego is at s = 0


def test_an_upper_level_error_mid_episode_falls_back_on_the_last_path(planner, monkeypatch):
    planner.config = dataclasses.replace(planner.config, replan_period=1)
    planner.reset()
    _counting_upper(monkeypatch, fail_at={2, 3})
    results = _drive(planner, 5)
    failed = results[2:4]
    for r in results:
        assert isinstance(r.status, PlanLevel) and all(math.isfinite(c) for c in r.command)
    assert all(r.path.status is PathStatus.REUSED and r.upper_error.startswith("RuntimeError: simulated")
               for r in failed)
    assert not any(r.replanned for r in failed) and results[4].replanned and results[4].path.status is PathStatus.OK
    assert results[4].upper_error is None
    assert all(r.status.solved for r in failed)  # the lower level still solves on the kept path


def test_an_upper_level_error_without_a_path_brakes(planner, monkeypatch):
    planner.config = dataclasses.replace(planner.config, replan_period=1)
    planner.reset()
    _counting_upper(monkeypatch, fail_at={0})
    r = _drive(planner, 1)[0]
    assert r.status is PlanLevel.BRAKE and r.fallback and r.path is None
    assert r.command[0] < 0 and math.isfinite(r.command[1])


# ---------------------------------------------------------------------------- metric values


def test_summarize_values_on_hand_made_steps():
    steps = [
        {"speed_mps": 2.0, "applied_accel": 0.0, "intervention_steer": math.radians(2.0), "intervention_accel": 0.5,
         "boundary_margin_m": 1.0, "clearance_m": 5.0, "lat_acc_mps2": -1.0, "plan_level": "shared",
         "plan_fallback": False, "cycle_ms": 4.0, "cycle_lower_ms": 3.0},
        {"speed_mps": 4.0, "applied_accel": 1.0, "intervention_steer": 0.0, "intervention_accel": -1.0,
         "boundary_margin_m": 0.5, "clearance_m": 3.0, "lat_acc_mps2": 2.0, "plan_level": "brake",
         "plan_fallback": True, "cycle_ms": 10.0, "cycle_lower_ms": 9.0, "offroad": True},
        {"speed_mps": 6.0, "applied_accel": -1.0, "intervention_steer": math.radians(-0.5), "intervention_accel": 0.0,
         "boundary_margin_m": 0.8, "lat_acc_mps2": 0.5, "plan_level": "shared", "plan_fallback": False,
         "cycle_ms": 6.0, "cycle_lower_ms": 5.0, "arrived": True},
    ]
    out = summarize(steps, dt=0.1)
    expected = {
        "steps": 3, "collided": False, "offroad": True, "arrived": True,
        "min_boundary_margin_m": 0.5, "min_clearance_m": 3.0, "mean_speed_mps": 4.0, "time_to_goal_s": 0.3,
        "max_lat_acc_mps2": 2.0, "jerk_rms": math.sqrt((10.0 ** 2 + 20.0 ** 2) / 2),  # accel steps +1, -2 in 0.1 s
        "intervention_steer_mean_deg": 2.5 / 3, "intervention_steer_max_deg": 2.0,
        "intervention_accel_mean": 0.5, "intervention_accel_max": 1.0,
        "intervention_share": 1 / 3,  # only the 2 deg step is above 1 deg
        "cycle_ms_p50": 6.0, "cycle_ms_max": 10.0, "cycle_lower_ms_p50": 5.0, "cycle_lower_ms_max": 9.0,
        "levels": {"shared": 2, "brake": 1}, "fallbacks": 1, "fallback_share": 1 / 3,
        "max_lat_acc_solved_mps2": 1.0, "max_lat_acc_fallback_mps2": 2.0,
    }
    for key, value in expected.items():
        assert out[key] == pytest.approx(value), key
    assert "cycle_upper_ms_p50" not in out  # no step reported the upper level's time
    assert out["obstacle_brakes"] == 0 and math.isnan(out["max_lat_acc_obstacle_brake_mps2"])
    # the same braking cycle, but one that left (17e) to miss an obstacle: counted apart
    steps[1]["plan_obstacle_brake"] = True
    out = summarize(steps, dt=0.1)
    assert out["obstacle_brakes"] == 1 and out["max_lat_acc_obstacle_brake_mps2"] == pytest.approx(2.0)
    assert math.isnan(out["max_lat_acc_fallback_mps2"]) and out["fallbacks"] == 1
    assert out["cycle_ms_p99"] == pytest.approx(np.percentile([4.0, 10.0, 6.0], 99))
    # a plain fallback right after it, its lateral acceleration still falling: the brake's tail
    tail = {**steps[1], "plan_obstacle_brake": False, "lat_acc_mps2": 1.5}
    out = summarize([steps[0], steps[1], tail, steps[2]], dt=0.1)
    assert out["obstacle_brakes"] == 1 and math.isnan(out["max_lat_acc_fallback_mps2"])
    out = summarize([steps[0], steps[1], {**tail, "lat_acc_mps2": 2.5}, steps[2]], dt=0.1)  # rising: its own
    assert out["max_lat_acc_fallback_mps2"] == pytest.approx(2.5)
    out = summarize([steps[0], steps[1], steps[2], tail], dt=0.1)  # after a solved cycle: its own
    assert out["max_lat_acc_fallback_mps2"] == pytest.approx(1.5)


def test_summarize_without_arrival_or_planner():
    out = summarize([{"speed_mps": 1.0, "collided": True}, {"speed_mps": 3.0}], dt=0.1)
    assert out["collided"] and not out["arrived"] and math.isnan(out["time_to_goal_s"])
    assert out["min_clearance_m"] == math.inf and out["levels"] == {} and math.isnan(out["fallback_share"])
    assert summarize([], dt=0.1) == {}


# ------------------------------------------------------------------------------- n_circles


@pytest.mark.parametrize("n_circles", [3, 6])
def test_other_circle_counts_solve_and_keep_clear(n_circles):
    """A car parked 25 m ahead in a single lane: the plan stops behind it, its body apart."""
    veh, dts = VehicleParams(), Horizon().dts
    mpcc = MPCC(MPCCConfig(budget_ms=1000.0, n_circles=n_circles))
    path = straight_path(100.0, 2.5, -2.5, v_ref=8.0)
    states = np.zeros((len(dts) + 1, 4))
    states[:, 0] = 25.0
    obstacles = (ObstacleTrack(ident=7, length=veh.length, width=veh.width, states=states),)
    plan = mpcc.solve(EgoState(v=8.0), path, obstacles, HumanInput())
    assert plan.status is PlanLevel.SHARED, plan.solver_status
    # the independent check's ellipse test models the ego by 4 circles; with n circles the
    # clearance is checked on the bodies themselves instead
    bad = {k: v for k, v in violations(plan, path, obstacles, veh, dts).items()
           if v > (1e-5 if k.startswith("dynamics") else 1e-3) and not k.startswith("ellipses")}
    assert not bad, bad
    other = planar_corners((25.0, 0.0), 0.0, veh.length, veh.width)
    gaps = [body_distance(c, other) for c in body_corners(plan.z, veh)]
    assert min(gaps) > 0.1, min(gaps)  # the bodies stay apart at every node
    assert plan.z[-1, 2] < 1.0  # stopped behind it


# ----------------------------------------------------------------------------------- humans


def _human_run(env_id: str, config: dict, seconds: float, seed: int = 0):
    env = gym.make(env_id, config=config)
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    rows = [(base.time, *info["human_action"], info["speed_mps"])]
    while base.time < seconds:
        obs, _, terminated, truncated, info = env.step(info["human_action"])  # the human alone drives
        rows.append((base.time, *info["human_action"], info["speed_mps"]))
        if terminated or truncated:
            break
    return base, np.array(rows)


def test_the_drift_human_stops_correcting_and_creeps_at_a_constant_rate():
    base, rows = _human_run("HMPCMultiLane-v0", {"human": "drift", "traffic": 0}, 7.0)
    human = base.human
    assert 2.0 <= human.onset <= 5.0 and math.radians(0.5) <= abs(human.rate) <= math.radians(1.5)
    t, steer = rows[:, 0], rows[:, 2]
    after = t >= human.onset
    assert after.sum() >= 10
    rates = np.diff(steer[after]) / np.diff(t[after])
    np.testing.assert_allclose(rates, human.rate, rtol=1e-4)  # no correction: the angle only creeps
    assert np.max(np.abs(steer[~after])) < 0.02  # before the onset it keeps the (straight) lane
    assert abs(steer[-1]) > abs(human.rate) * (t[-1] - human.onset) - 0.02  # then the angle has grown


def test_the_aggressive_human_floors_it_past_the_limit():
    base, rows = _human_run("HMPCMultiLane-v0", {"human": "aggressive", "traffic": 0}, 8.0)
    limit = base.road.network.lane(base.route_position.index).speed_limit
    accel, speed = rows[:, 1], rows[:, 3]
    below = speed < min(limit + 2.0, base.vehicle.params.speed_max) - 1e-6
    assert below[0] and np.all(accel[below] == 3.0)  # full throttle while under limit + 2
    assert speed.max() > limit + 1.0  # and it does go over the limit
