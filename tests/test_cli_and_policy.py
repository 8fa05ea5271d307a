"""The planner as a policy, the SharedControl wrapper and `hmpc eval` (issue 5)."""
import json

import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401
from hmpc_env.cli import main, parse_sets
from hmpc_env.config import ConfigError, build
from hmpc_env.policy import policy_for
from hmpc_env.wrappers import SharedControl
from planners import HierarchicalPlanner, HMPCPolicy, PlannerConfig
from planners.types import PlanLevel


def test_policy_predict_follows_sb3_conventions_and_intervenes():
    env = gym.make("HMPCSharedControl-v0", config={"step_time": 0.0, "duration": 2.0})
    policy = policy_for(env)
    assert isinstance(policy, HMPCPolicy) and not hasattr(HMPCPolicy, "from_env")  # the wiring left planners/
    obs, info = env.reset(seed=0)
    action, state = policy.predict(obs, human_action=info["human_action"], episode_start=np.array([True]))
    assert state is None and env.action_space.contains(action)
    assert info["human_action"][1] > 0.6  # the driver steps to 36 deg at once
    assert action[1] < 0.1  # the planner does not follow him towards the boundary
    assert policy.last.timings.total_ms > 0 and policy.last.status is PlanLevel.SHARED
    assert isinstance(policy.planner, HierarchicalPlanner)


def test_shared_control_wrapper_lets_an_agent_drive_as_the_human():
    env = SharedControl(gym.make("HMPCSharedControl-v0", config={"duration": 3.0}))
    obs, info = env.reset(seed=0)
    dangerous = np.array([0.0, np.radians(36)], dtype=np.float32)
    for _ in range(30):
        obs, r, term, trunc, info = env.step(dangerous)
        assert not info["offroad"]
        if term or trunc:
            break
    assert info["plan_level"] is PlanLevel.SHARED and not info["plan_fallback"]
    assert np.isclose(info["intervention_steer"], info["applied_action"][1] - dangerous[1])


def test_planner_config_from_scenario_keys():
    cfg = build(PlannerConfig, {"mode": "blend", "beta42": 3.0, "lower": {"solver": {"backend": "sqp"}},
                                "upper": {"fit_pieces": 24}})
    assert cfg.mode == "blend" and cfg.lower.weights.beta42 == 3.0 and cfg.lower.solver.backend == "sqp"
    assert build(PlannerConfig, {"lower": {"n_obstacles": 6}}).lower.solver.backend == "rti"  # the default kept
    with pytest.raises(ConfigError, match="unknown key 'beta99'; did you mean 'beta"):
        build(PlannerConfig, {"beta99": 1.0})
    with pytest.raises(ConfigError, match=r"unknown key 'bakend' in lower\.solver; did you mean 'backend'"):
        build(PlannerConfig, {"lower": {"solver": {"bakend": "rti"}}})
    with pytest.raises(ConfigError, match=r"config override: key 'planner\.mode' must be 'hmpc'"):
        gym.make("HMPCLeftTurn-v0", config={"planner": {"mode": "telepathy"}})


def test_parse_sets_nests_dotted_keys():
    assert parse_sets(["ego_speed=4", "planner.lower.solver.backend=sqp", "planner.beta42=2"]) == {
        "ego_speed": 4, "planner": {"lower": {"solver": {"backend": "sqp"}}, "beta42": 2}}


def test_hmpc_eval_writes_json_and_figures(tmp_path, capsys):
    out = tmp_path / "run.json"
    rc = main(["eval", "shared-control", "--episodes", "2", "--seed", "3", "--set", "duration=1.5",
               "--set", "step_time=0.5", "--json", str(out), "--plot", str(tmp_path)])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "shared-control" and doc["controller"] == "hmpc" and doc["human"] == "step-steer"
    assert [e["seed"] for e in doc["episodes"]] == [3, 4]
    for key in ("collided", "offroad", "arrived", "min_boundary_margin_m", "min_clearance_m", "mean_speed_mps",
                "max_lat_acc_mps2", "intervention_steer_mean_deg", "intervention_steer_max_deg", "cycle_ms_p50",
                "cycle_ms_p99", "cycle_ms_max", "fallbacks"):
        assert key in doc["episodes"][0], key
    assert doc["episodes"][0]["min_clearance_m"] is None  # no other vehicle: JSON null, not Infinity
    assert {p.name for p in tmp_path.glob("*.png")} >= {"shared-control-hmpc-trajectory.png",
                                                        "shared-control-hmpc-steering.png"}
    assert "margin_m" in capsys.readouterr().out


def test_hmpc_eval_bad_key_is_a_message_not_a_traceback(capsys):
    assert main(["eval", "left-turn", "--controller", "human", "--set", "oncomming_speed=3"]) == 2
    assert "--set oncomming_speed=3: unknown key 'oncomming_speed'" in capsys.readouterr().err
    assert main(["eval", "no-such-scenario"]) == 2


def test_hmpc_list_keys(capsys):
    assert main(["list", "--keys", "shared-control"]) == 0
    out = capsys.readouterr().out
    assert "step_angle_deg" in out and "36" in out and "driver steps to" in out
    assert "planner.lower.boundary_margin" in out and "adapter.yield_margin" in out and "reward.collision" in out


def test_the_tests_plan_with_the_iteration_budget():
    """tests/conftest.py's autouse fixture, in every process that runs tests (a single one or each
    pytest-xdist worker): an env's planner runs with the deterministic iteration budget."""
    env = gym.make("HMPCSharedControl-v0")
    assert policy_for(env).planner.config.lower.budget == "iterations"


@pytest.mark.wall_budget
def test_a_wall_budget_test_keeps_the_scenarios_budget():
    from hmpc_env import policy

    assert policy.planner_config_for(gym.make("HMPCSharedControl-v0")).lower.budget == "wall"


@pytest.mark.parametrize("scenario", ["left-turn", "commonroad"])
def test_the_early_solver_builds_are_the_ones_the_planner_uses(scenario):
    """hmpc eval starts the builds from the scenario alone (start_solver_builds): a guess of a
    different vehicle or shape would compile for nothing and leave the planner's own to build.
    CommonRoad's ego (its speed bound from the file, the braking it needs) is read there too."""
    from hmpc_env.config import load_scenario
    from hmpc_env.policy import start_solver_builds
    from hmpc_env.scenario_args import make_env

    early = start_solver_builds(load_scenario(scenario), "hmpc")
    policy = policy_for(make_env(scenario, {}, render=False), mode="hmpc")
    used = list(policy.planner.mpcc._solvers.values())
    assert early and all(any(e is u for u in used) for e in early)


def test_the_scenario_vehicle_is_the_planners_at_both_levels():
    """`vehicle` / `vehicle_overrides` reach the planner's two levels and the early builds, the same
    vehicle the env simulates (once `planner.lower.vehicle.speed_max=10` planned with 16.67 silently)."""
    from hmpc_env.config import load_scenario
    from hmpc_env.policy import planner_config_for, scenario_planner_config
    from planners.types import vehicle_preset

    keys = {"vehicle": "bmw_320i", "vehicle_overrides": {"speed_max": 10.0}}
    env = gym.make("HMPCLeftTurn-v0", config=keys)
    ego = vehicle_preset("bmw_320i", speed_max=10.0)
    config = planner_config_for(env)
    assert env.unwrapped.params == config.upper.vehicle == config.lower.vehicle == ego
    scenario = load_scenario("left-turn", overrides=keys)  # what hmpc eval's early builds take (start_solver_builds)
    early = scenario_planner_config(scenario, scenario.ego_vehicle(), "hmpc")
    assert early.lower.shape(config.upper.fit_order) == config.lower.shape(config.upper.fit_order)
