"""HMPCMap-v0 on the sample maps shipped in the package."""
import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401  (registers the envs)
from hmpc_env.config import ConfigError


@pytest.fixture(autouse=True)
def _no_maps_dir(monkeypatch):
    monkeypatch.delenv("HMPC_MAPS_DIR", raising=False)  # the scenarios' maps ship with hmpc


def test_left_turn_on_multi_intersections_arrives_turning_left():
    env = gym.make("HMPCMap-v0", scenario="map-left-turn", config={"traffic": 0})
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    assert base.map_route.turns(base.map) == ("left",)
    h0 = -base.vehicle.heading  # map frame
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(info["human_action"])
        assert not info["offroad"] and not info["collided"]
        done = term or trunc
    assert info["arrived"]
    turned = (-base.vehicle.heading - h0 + np.pi) % (2 * np.pi) - np.pi
    assert turned == pytest.approx(np.pi / 2, abs=0.1)  # counter-clockwise in the map frame: left


def test_e6mini_route_changes_lanes_within_one_edge():
    env = gym.make("HMPCMap-v0", scenario="map-e6mini")
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    assert [s.action for s in base.map_route.steps] == ["start", "change_left", "change_left"]
    assert base.route == [base.route[0][:2] + (None,)]
    edge = base.road.network.graph[base.route[0][0]][base.route[0][1]]
    assert [lane.meta.lane_id for lane in edge] == [-2, -3, -4]
    assert all(any(lane.meta.change_left.values) for lane in edge[1:])  # read from the paint
    for _ in range(20):
        obs, r, term, trunc, info = env.step(info["human_action"])
    assert env.observation_space.contains(obs)


def test_bad_map_config_names_the_key():
    with pytest.raises(ConfigError, match="'map'"):
        gym.make("HMPCMap-v0", config={"map": "no_such_map.xodr"}).reset(seed=0)
    with pytest.raises(ConfigError, match="turns"):
        gym.make("HMPCMap-v0", config={"turns": ["sideways"]})
