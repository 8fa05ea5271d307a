"""The scenario envs: Gymnasium's checker, determinism, the shared-control danger, configs."""
from math import radians

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hmpc_env
from hmpc_env.config import ConfigError

IDS = list(hmpc_env.ENVS)  # HMPCMap-v0's maps ship with the package


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_and_200_steps(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.action_space.seed(3)
    obs, info = env.reset(seed=3)
    for k in range(200):
        action = env.action_space.sample() if k % 2 else info["human_action"]
        obs, r, term, trunc, info = env.step(action)
        assert env.observation_space.contains(obs) and np.isfinite(r)
        for key in ("collided", "offroad", "arrived", "boundary_margin_m", "clearance_m", "human_action", "applied_action"):
            assert key in info
        if term or trunc:
            obs, info = env.reset()


@pytest.mark.parametrize("env_id", ["HMPCOvertake-v0", "HMPCLeftTurn-v0", "HMPCGrid-v0"])
def test_same_seed_same_rollout(env_id):
    def rollout(seed):
        env = gym.make(env_id, config={"traffic": 3})
        obs, info = env.reset(seed=seed)
        out = [obs]
        for _ in range(40):
            obs, *_, info = env.step(info["human_action"])
            out.append(obs)
        return np.array(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_shared_control_stays_until_the_step_then_leaves_the_road():
    env = gym.make("HMPCSharedControl-v0")
    obs, info = env.reset(seed=0)
    margins, t = [], []
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.0]) if info["time_s"] < 9.0 - 1e-9 else info["human_action"])
        margins.append(info["boundary_margin_m"]), t.append(info["time_s"])
        done = term or trunc
    t, margins = np.array(t), np.array(margins)
    assert np.all(margins[t <= 9.0] > 1.5)  # centred in the 5 m lane with a 1.8 m car
    assert info["offroad"] and term and t[-1] > 9.0  # nothing intervenes: the danger
    assert np.isclose(info["human_action"][1], radians(36), atol=1e-6)


def test_rgb_render_is_not_blank():
    env = gym.make("HMPCOvertake-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape[2] == 3 and frame.std() > 5


def test_unknown_and_bad_keys_are_named(tmp_path):
    with pytest.raises(ConfigError, match="unknown key 'ego_sped'.*ego_speed"):
        gym.make("HMPCLeftTurn-v0", config={"ego_sped": 3})
    with pytest.raises(ConfigError, match="'oncoming_speed'.*above"):
        gym.make("HMPCLeftTurn-v0", config={"oncoming_speed": 99})
    with pytest.raises(ConfigError, match="'human'"):
        gym.make("HMPCLeftTurn-v0", config={"human": "nobody"})
    with pytest.raises(ConfigError, match="config override: key 'duration' must be a valid number"):
        gym.make("HMPCSharedControl-v0", config={"duration": "long"})
    bad = tmp_path / "bad.yaml"
    bad.write_text("env: HMPCOvertake-v0\nego_speed: 6\nobstacles_s: [1, 2]\n")
    from hmpc_env.envs.scenarios import OvertakeEnv
    with pytest.raises(ConfigError, match=rf"{bad}: unknown key 'obstacles_s'; did you mean 'obstacle_s'"):
        OvertakeEnv(scenario=str(bad))
    bad.write_text("env: HMPCOvertake-v0\nplanner: {lower: {boundary_margin: -0.5}}\n")
    with pytest.raises(ConfigError, match=rf"{bad}: planner\.lower\.boundary_margin must be in \[0, 1\)"):
        gym.make("HMPCOvertake-v0", scenario=str(bad))  # a custom file is named by its path


def test_the_scenario_vehicle_is_the_simulated_ego():
    """The scenario's `vehicle` and `vehicle_overrides` are the ego the env simulates: its body, its
    bounds in the action space and in the dynamics, and they follow a later override or config."""
    from hmpc_env.config import load_scenario
    from planners.types import vehicle_preset

    env = gym.make("HMPCOvertake-v0", config={"vehicle": "bmw_320i", "vehicle_overrides": {"speed_max": 6.0},
                                              "ego_speed": 5.0})
    base = env.unwrapped
    ego = vehicle_preset("bmw_320i", speed_max=6.0)
    _, info = env.reset(seed=0)
    assert base.params == ego and base.vehicle.params == ego and (base.vehicle.LENGTH, base.vehicle.WIDTH) == (4.508, 1.61)
    assert np.allclose(env.action_space.high, [2.5, 1.066])
    for _ in range(20):  # full throttle, straight: held at the override's speed bound, not the preset's 16.67
        _, _, terminated, truncated, info = env.step([2.5, 0.0])
    assert 5.9 < info["speed_mps"] <= 6.0 + 1e-9 and not terminated
    base.configure({"vehicle_overrides": {"accel_max": 2.0}})
    assert base.params == vehicle_preset("bmw_320i", speed_max=6.0, accel_max=2.0)
    base.scenario = load_scenario("overtake")  # a config set as a whole (sweeps): its vehicle, the paper's
    assert base.params == vehicle_preset("paper")
    with pytest.raises(ConfigError, match=r"config override: key 'planner\.lower\.vehicle' cannot be set: .*`vehicle` key"):
        gym.make("HMPCOvertake-v0", config={"planner": {"lower": {"vehicle": {"speed_max": 10}}}})


def test_overrides_apply_and_reset_options():
    env = gym.make("HMPCLeftTurn-v0", config={"ego_speed": 3.0})
    obs, info = env.reset(seed=0)
    assert np.isclose(info["speed_mps"], 3.0)
    obs, info = env.reset(seed=0, options={"config": {"ego_speed": 4.0}})
    assert np.isclose(info["speed_mps"], 4.0)


def test_human_render_mode_runs_headless(monkeypatch):
    """With SDL's dummy driver highway-env builds the on-screen viewer but draws nothing: the
    episode must run and be the very episode of an env that does not render."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")

    def run(render_mode):
        env = gym.make("HMPCSharedControl-v0", render_mode=render_mode)
        obs, info = env.reset(seed=0)
        seen = [obs]
        for _ in range(3):
            obs, *_, info = env.step(info["human_action"])
            seen.append(obs)
        return env, np.array(seen)

    env, rendered = run("human")
    viewer = env.unwrapped.viewer
    assert viewer is not None and not viewer.offscreen  # the human mode's window, not offscreen arrays
    assert env.render() is None  # human mode returns no frame
    assert env.unwrapped.time == pytest.approx(3 / env.unwrapped.scenario.policy_frequency)
    env.close()
    plain, unrendered = run(None)
    assert plain.unwrapped.viewer is None
    np.testing.assert_array_equal(rendered, unrendered)
    plain.close()
