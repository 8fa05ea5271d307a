"""The adapter's predictions of other vehicles (Sec. 2.1.3): constant speed along the lane, but a
braking vehicle keeps its deceleration until it stops (AdapterConfig.predict_braking)."""
import dataclasses

import gymnasium as gym
import numpy as np

import hmpc_env  # noqa: F401
from hmpc_env.adapter import AdapterConfig, PlannerAdapter

TIMES = np.linspace(0.0, 5.0, 26)


def _oncoming(accel: float, **adapter):
    env = gym.make("HMPCLeftTurn-v0", config={"randomize": False, "oncoming_gap": 40.0})
    env.reset(seed=0)
    car = env.unwrapped.oncoming
    car.action = {"acceleration": accel, "steering": 0.0}  # what highway-env's vehicles record each step
    return car, PlannerAdapter(env, config=dataclasses.replace(AdapterConfig(), **adapter))


def _travelled(states: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(states[:, :2], axis=0).T))))


def test_a_braking_vehicle_is_predicted_to_stop_where_its_deceleration_stops_it():
    car, adapter = _oncoming(-2.0)
    v0 = float(car.speed)
    states = adapter.predict(car, TIMES)
    stop = v0**2 / 4.0  # v0^2 / (2 |a|)
    assert abs(_travelled(states)[-1] - stop) < 0.05
    assert np.all(np.diff(states[:, 3]) <= 1e-9) and states[-1, 3] < 1e-6  # slows to rest, never reverses
    assert abs(_travelled(states)[4] - (v0 * TIMES[4] - TIMES[4] ** 2)) < 0.05


def test_constant_speed_when_accelerating_or_when_switched_off():
    for accel, adapter in ((1.5, {}), (-2.0, {"predict_braking": False})):
        car, ad = _oncoming(accel, **adapter)
        states = ad.predict(car, TIMES)
        assert abs(_travelled(states)[-1] - float(car.speed) * TIMES[-1]) < 0.05
        assert np.allclose(states[:, 3], float(car.speed))


def test_a_vehicle_askew_of_its_lane_keeps_its_heading_until_it_has_driven_to_realign():
    """A car that stopped 0.23 rad off its lane mid-change, creeping at 0.02 m/s, had been predicted
    along its lane's heading at once: its box sat up to 0.5 m from where its corner was, and the ego
    pulling out of the queue behind it hit that corner (overtake, stress seed 30002)."""
    from hmpc_env.frames import sim_to_map
    from planners.geometry import wrap_angle

    for speed, settled in ((0.02, False), (8.0, True)):
        car, adapter = _oncoming(0.0)
        car.heading += 0.23
        car.speed = speed
        states = adapter.predict(car, TIMES)
        own = sim_to_map(car.position[0], car.position[1], car.heading)[2]
        assert abs(float(wrap_angle(states[0, 2] - own))) < 1e-9  # its own heading now
        # the lane's once it has driven heading_settle (10 m: at 8 m/s within 1.25 s), its own while it creeps
        off = abs(float(wrap_angle(states[-1, 2] - own)))
        assert off > 0.2 if settled else off < 0.01
