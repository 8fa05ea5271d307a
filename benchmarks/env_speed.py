"""Steps per second of HMPCLeftTurn-v0 (no planner) beside highway-env's intersection-v1.

Both run at the same policy and simulation frequencies (10 / 20 Hz) with the same number of
other vehicles (10, no new spawns) and the same constant command, in one process, one after
the other. Resets are not timed. Run: ``python benchmarks/env_speed.py [--steps N] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401  (registers intersection-v1)
import numpy as np

import hmpc_env  # noqa: F401

OTHERS = 10


def _fill_intersection(env) -> None:
    """intersection-v1 loses vehicles to crashes while it warms up: top it up to OTHERS."""
    base = env.unwrapped
    rng = np.random.default_rng(0)
    while len(base.road.vehicles) - 1 < OTHERS:
        base._spawn_vehicle(float(rng.uniform(0, 80)), spawn_probability=1)
    base.road.vehicles = base.road.vehicles[: OTHERS + 1]


def _time_steps(env, action, steps: int, seed: int, fill=None) -> tuple[float, float]:
    """Steps per second over ``steps`` timed steps (resets untimed), and the mean number of
    other vehicles on the road while timing."""
    def reset(seed):
        env.reset(seed=seed)
        if fill:
            fill(env)

    reset(seed)
    elapsed, done_steps, others = 0.0, 0, 0
    while done_steps < steps:
        others += len(env.unwrapped.road.vehicles) - 1
        t0 = time.perf_counter()
        obs, r, term, trunc, info = env.step(action)
        elapsed += time.perf_counter() - t0
        done_steps += 1
        if term or trunc:
            seed += 1
            reset(seed)
    return done_steps / elapsed, others / done_steps


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--json", default="out/env_speed.json")
    args = ap.parse_args(argv)

    hmpc = gym.make("HMPCLeftTurn-v0", config={"traffic": OTHERS - 1, "duration": 1e3})  # + the oncoming vehicle
    baseline = gym.make("intersection-v1", config={
        "policy_frequency": 10, "simulation_frequency": 20, "initial_vehicle_count": OTHERS,
        "spawn_probability": 0.0, "duration": 1e3,
        "action": {"type": "ContinuousAction"},
    })
    rate_h, n_h = _time_steps(hmpc, np.array([0.0, 0.0], dtype=np.float32), args.steps, 0)
    rate_b, n_b = _time_steps(baseline, np.array([0.0, 0.0], dtype=np.float32), args.steps, 0, _fill_intersection)
    result = {"hmpc_left_turn_steps_per_s": rate_h, "hmpc_other_vehicles": n_h,
              "intersection_v1_steps_per_s": rate_b, "intersection_v1_other_vehicles": n_b,
              "ratio": rate_h / rate_b, "steps": args.steps}
    print(f"{'env':<22}{'mean others':>12}{'steps/s':>10}")
    print(f"{'HMPCLeftTurn-v0':<22}{n_h:>12.1f}{rate_h:>10.0f}")
    print(f"{'intersection-v1':<22}{n_b:>12.1f}{rate_b:>10.0f}")
    print(f"ratio {result['ratio']:.1f}x (goal >= 5x)")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
