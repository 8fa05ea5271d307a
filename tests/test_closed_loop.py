"""The paper's Sec. 4 closed loop in highway-env: the planner with a scripted human (issue 5).

Each test runs whole episodes with the real CasADi solver (compiled once per machine and cached
on disk), so this module takes a minute; the seeds here are not used elsewhere.
"""
from math import radians

import numpy as np
import pytest

from hmpc_env.cli import _make_env
from hmpc_env.controllers import make_controller
from hmpc_env.runner import run_episode

pytestmark = pytest.mark.slow


def _run(scenario, controller="hmpc", seed=0, **overrides):
    env = _make_env(scenario, overrides, render=False)
    ep = run_episode(env, make_controller(controller, env), seed)
    return env, ep


def _assert_safe(ep):
    m = ep.metrics
    assert not m["collided"], m
    assert not m["offroad"] and m["min_boundary_margin_m"] >= 0.0, m
    assert m["arrived"], m


def test_overtake_passes_both_stationary_cars_and_slows_in_the_sharp_turn():
    env, ep = _run("overtake", seed=11)
    _assert_safe(ep)
    base = env.unwrapped
    net = base.road.network
    ego = np.array(ep.ego)
    lane = net.lane(("start", "end", 0))
    lon = np.array([lane.local_coordinates((x, -y))[0] for x, y in ego[:, 1:3]])
    # passed both stationary vehicles (placed at 45 and 100 m +/- 5 m)
    assert lon.max() > 110.0
    # in the sharp turn (curvature > 1/40) the speed stays below the limit and below the speed before it
    kappa = np.abs(lane.curvature_at(lon))
    turn = kappa > 1 / 40
    assert turn.any()
    v_turn = ego[turn, 4]
    assert v_turn.max() < 12.0
    before = ego[(lon > lon[turn].min() - 40) & (lon < lon[turn].min() - 20), 4]
    assert v_turn.min() < before.mean() - 1.0
    # the rollover bound (17e) holds wherever the MPCC's plan is applied (a braking fallback may
    # steer harder to get round the car: it is an emergency manoeuvre, not a plan)
    planned = [abs(s["lat_acc_mps2"]) for s in ep.steps if s["plan_level"].solved]
    assert max(planned) <= 0.6 + 0.02
    assert ep.metrics["fallbacks"] <= 0.05 * len(ep.steps)


def test_left_turn_waits_for_the_oncoming_car_then_turns():
    env, ep = _run("left-turn", seed=21)
    _assert_safe(ep)
    speeds = np.array(ep.ego)[:, 4]
    assert speeds.min() < 3.0  # slowed or stopped for the oncoming vehicle
    assert ep.metrics["min_clearance_m"] > 0.3


def test_left_turn_human_alone_collides_where_shared_control_does_not():
    _, alone = _run("left-turn", controller="human", seed=22)
    _, shared = _run("left-turn", controller="hmpc", seed=22)
    assert alone.metrics["collided"]
    _assert_safe(shared)


def test_shared_control_keeps_the_body_in_the_lane_after_a_36_degree_step():
    env, ep = _run("shared-control", seed=0, step_time=6.0)
    m = ep.metrics
    assert not m["offroad"] and m["min_boundary_margin_m"] >= 0.0, m
    ego = np.array(ep.ego)
    after = ego[:, 0] > 6.0
    assert np.abs(ego[after, 5]).max() < radians(12)  # applied steering stays in a safe range
    assert m["intervention_steer_max_deg"] > 25.0  # it visibly overrides the human's 36 deg
    _, alone = _run("shared-control", controller="human", seed=0, step_time=6.0)
    assert alone.metrics["offroad"]


def test_multilane_with_traffic_and_the_intersection_grid():
    for scenario, seed in (("multi-lane", 31), ("grid", 32)):
        _, ep = _run(scenario, seed=seed)
        assert not ep.metrics["collided"] and not ep.metrics["offroad"], (scenario, ep.metrics)


def test_auto_mode_ignores_the_human_and_blend_mixes():
    _, auto = _run("shared-control", controller="auto", seed=0, step_time=4.0, duration=8.0)
    ego = np.array(auto.ego)
    assert np.abs(ego[:, 5]).max() < radians(3)  # the human's step has no effect at all
    _, blend = _run("shared-control", controller="blend", seed=0, step_time=4.0, duration=8.0)
    assert np.abs(np.array(blend.ego)[:, 5]).max() > radians(5)  # a linear blend lets the step through


def test_map_lane_changes_follow_the_route_on_e6mini():
    env, ep = _run("map-e6mini", seed=61)
    _assert_safe(ep)
    base = env.unwrapped
    assert base.road.network.lane(base.route_position.index).meta.lane_id == -2  # the goal lane
