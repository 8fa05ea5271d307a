"""The upper level on the scenario roads, fed by the env adapter (issue 3, item 7)."""
import gymnasium as gym
import numpy as np

import hmpc_env  # noqa: F401
from hmpc_env.adapter import PlannerAdapter
from planners.upper import UpperConfig, plan_reference


def _input(env_id, config, steps=0, seed=0):
    env = gym.make(env_id, config=config)
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_, info = env.step(np.array([0.0, 0.0]))
    return env, PlannerAdapter(env).planning_input(info["human_action"])


def test_scenario_one_path_changes_lane_to_pass_the_stationary_car():
    env, inp = _input("HMPCOvertake-v0", {"randomize": False, "obstacle_s": [40.0], "obstacle_lanes": [1]})
    path = plan_reference(inp, UpperConfig())
    assert path.status == "ok"
    obstacle = inp.obstacles[0].position  # ahead in the ego's (right) lane
    assert obstacle[0] > 20 and abs(obstacle[1]) < 0.5
    s = np.linspace(0, path.length, 400)
    x, y = path.evaluate(s)[:2]
    # eq. (6)'s J_dynamic keeps every evaluation point sqrt(6) m from the car's centre
    assert np.min(np.hypot(x - obstacle[0], y - obstacle[1])) > np.sqrt(6.0) - 0.1
    assert y[np.argmin(np.abs(x - obstacle[0]))] > 2.0  # beside the car it is in the left lane
    assert path.lane_ids[0] == -2 and -1 in path.lane_ids


def test_scenario_one_never_crosses_a_solid_mark():
    # the left lane's left edge is a solid line; the path's body must stay right of it
    env, inp = _input("HMPCOvertake-v0", {"randomize": False, "obstacle_s": [40.0, 60.0], "obstacle_lanes": [1, 0]})
    path = plan_reference(inp, UpperConfig())
    s = np.linspace(0, path.length, 300)
    vals = path.evaluate(s)
    assert np.all(vals[3] > 0.0) and np.all(vals[4] < 0.0)
    left_edge = 1.5 * 3.75  # the left lane's outer edge from the right lane's centre
    assert np.all(vals[1][s < 40] < left_edge)


def test_scenario_two_follows_the_left_turn_connection():
    env, inp = _input("HMPCLeftTurn-v0", {"randomize": False}, steps=20)
    path = plan_reference(inp, UpperConfig())
    assert path.status == "ok"
    s = np.linspace(0, path.length, 300)
    x, y, phi = path.evaluate(s)[:3]
    assert phi[-1] > np.pi / 2 - 0.1  # it turned left by 90 degrees
    assert y.max() > 15  # and went off to the left of the ego's axis


def test_the_path_heads_for_the_lane_the_route_wants():
    env = gym.make("HMPCMultiLane-v0", config={"traffic": 0, "ego_lane": 2})
    env.reset(seed=0)
    adapter = PlannerAdapter(env)
    free = plan_reference(adapter.planning_input(), UpperConfig())
    assert set(free.lane_ids) == {-3}  # no reason to leave the right lane
    env.unwrapped.route_targets = {("start", "end"): 0}  # the route wants the leftmost lane
    inp = adapter.planning_input()
    assert inp.road.lanes[inp.road.ego_lane].lanes_to_route[0] == 2
    wanted = plan_reference(inp, UpperConfig())
    assert wanted.lane_ids[0] == -3 and wanted.lane_ids[-1] == -1


def test_an_ego_off_the_routes_lane_begins_its_lane_changes_at_once():
    # counted at the last row alone, the path kept the lane to row 1 and changed after it, a row
    # ahead of the ego again in every cycle (USA_US101-23: 85 m in its lane, three lanes to go)
    from planners.upper.planner import plan_upper

    env = gym.make("HMPCMultiLane-v0", config={"traffic": 0, "ego_lane": 2})
    env.reset(seed=0)
    env.unwrapped.route_targets = {("start", "end"): 0}
    up = plan_upper(PlannerAdapter(env).planning_input(), UpperConfig())
    first = up.search.nodes[1]
    assert up.lattice.lane[first] != up.lattice.lane[0]
