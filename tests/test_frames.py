"""The one frame conversion module, checked on a left turn (docs/design.md, "Frames and units")."""
import gymnasium as gym
import numpy as np

import hmpc_env  # noqa: F401
from hmpc_env.frames import ego_to_map, ego_to_sim, map_to_ego, mirror, sim_to_ego, sim_to_map, wrap_angle


def test_round_trips():
    rng = np.random.default_rng(0)
    x, y, h = rng.normal(size=(3, 20)) * 10
    pose = (3.0, -4.0, 0.7)
    assert np.allclose(np.stack(ego_to_map(*map_to_ego(x, y, h, pose), pose)), np.stack([x, y, h]))
    assert np.allclose(np.stack(ego_to_sim(*sim_to_ego(x, y, h, pose), pose)), np.stack([x, y, h]))


def test_mirror_is_its_own_inverse_and_keeps_numbers_numbers():
    assert mirror(1.5) == -1.5 and type(mirror(1.5)) is float and type(mirror(np.float64(2.0))) is float
    a = np.array([0.5, -2.0])
    assert np.array_equal(mirror(a), -a) and np.array_equal(mirror(mirror(a)), a)
    assert mirror([1, 2]).dtype == float


def test_left_turn_is_counter_clockwise_in_map_and_ego_frames():
    env = gym.make("HMPCLeftTurn-v0", config={"oncoming_speed": 0.0, "oncoming_gap": 40.0, "randomize": False})
    obs, info = env.reset(seed=0)
    ego = env.unwrapped.vehicle
    start_sim = (ego.position[0], ego.position[1], ego.heading)
    start_map = sim_to_map(*start_sim)
    assert np.isclose(start_map[2], np.pi / 2, atol=1e-6)  # northbound on the map
    done, steer = False, []
    while not done:
        obs, r, term, trunc, info = env.step(info["human_action"])
        steer.append(ego.state[4])
        done = term or trunc
    assert info["arrived"] and not info["collided"]
    end_sim = (ego.position[0], ego.position[1], ego.heading)
    # highway-env's numbers turn clockwise, the map's counter-clockwise
    assert wrap_angle(end_sim[2] - start_sim[2]) < -1.4
    assert wrap_angle(sim_to_map(*end_sim)[2] - start_map[2]) > 1.4
    # in the ego frame at the start the car ends up ahead and to the left, heading left
    x, y, h = sim_to_ego(*end_sim, start_sim)
    assert x > 20 and y > 10 and np.isclose(wrap_angle(h), np.pi / 2, atol=0.15)
    # the planner's steering convention: a left turn is made with positive steering angles
    assert max(steer) > 0.1 and min(steer) > -0.02
