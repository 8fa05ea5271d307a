"""The junction yield rule of the adapter: gap acceptance, a stop line as a virtual obstacle
(Sec. 3.1.4); more in test_junctions.py."""
import gymnasium as gym
import numpy as np

import hmpc_env  # noqa: F401
from hmpc_env.adapter import PlannerAdapter
from hmpc_env.vehicles import ConstantSpeedVehicle


def _env(**config):
    env = gym.make("HMPCLeftTurn-v0", config={"randomize": False, **config})
    env.reset(seed=0)
    return env, PlannerAdapter(env)


def test_stop_line_for_the_oncoming_car_before_the_junction_only():
    env, adapter = _env(oncoming_gap=8.0)  # at 3 m/s it is in the ego's turn while the ego crosses
    wall = adapter.stop_line()
    assert wall is not None
    station, track = wall
    assert 0.0 < station < 25.0 and track.ident == -1 and np.all(track.states[:, 3] == 0.0)
    assert track.states[0, 0] > station  # the line is ahead of where the centroid must stop
    inp = adapter.planning_input()
    assert inp.obstacles[0].ident == -1 and inp.road.stop_station == station


def test_no_stop_line_without_conflict_or_for_a_car_from_the_same_entry():
    env, adapter = _env(oncoming_gap=55.0, oncoming_speed=0.5)  # far away and slow: it arrives after the ego has crossed
    assert adapter.stop_line() is None
    base = env.unwrapped
    base.road.vehicles.remove(base.oncoming)
    # a car behind the ego in its own lane, going straight through the junction
    follower = base._add_vehicle(ConstantSpeedVehicle, ("JSfar", "JSin", 0), 15.0, 5.0,
                                 route=[("JSin", "JNout", 0), ("JNout", "JNend", 0)])
    assert follower.lane_index == ("JSfar", "JSin", 0)
    assert adapter.stop_line() is None


def test_a_raised_stop_line_stays_until_the_conflict_is_over():
    env, adapter = _env(oncoming_gap=8.0)
    info = {}
    seen = []
    for _ in range(150):
        seen.append(adapter.stop_line() is not None)
        # brake to a stop and wait: the line must stay while the oncoming car crosses
        _, _, term, trunc, info = env.step(np.array([-3.0 if env.unwrapped.vehicle.speed > 0 else 0.0, 0.0]))
    first_off = seen.index(False)
    assert first_off > 20 and all(seen[:first_off]) and not any(seen[first_off:])
    assert env.unwrapped.oncoming.lane_index[:2] != ("JNfar", "JNin")  # it has entered or passed the junction
