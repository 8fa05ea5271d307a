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
