"""Env steps per second of PPO training (``hmpc train-human``'s setup) without and with the planner.

Times ``model.learn`` (rollouts and updates, after the workers started) on K SubprocVecEnv
workers (``training_vec_env``, as ``hmpc train-human`` builds them). Run:
``python benchmarks/train_speed.py [--scenario overtake] [--envs 8]
[--steps 8192] [--planner-steps 2048] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def steps_per_second(scenario: str, under: str, envs: int, steps: int) -> float:
    import torch
    from stable_baselines3 import PPO

    from hmpc_env.rl.envs import training_overrides
    from hmpc_env.rl.train import HYPER, env_factory, training_vec_env

    torch.set_num_threads(1)
    vec = training_vec_env(env_factory(scenario, training_overrides({}), under), envs, 0, True, HYPER["ppo"]["gamma"])
    try:
        hyper = {**HYPER["ppo"], "n_steps": max(steps // (2 * envs), 64)}
        model = PPO("MlpPolicy", vec, seed=0, device="cpu", **hyper)
        model.learn(hyper["n_steps"] * envs)  # warm up: workers, solvers, torch
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - t0)
    finally:
        vec.close()


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="overtake")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--planner-steps", type=int, default=2048)
    ap.add_argument("--json", default="out/train_speed.json")
    args = ap.parse_args(argv)
    rows = {"none": steps_per_second(args.scenario, "none", args.envs, args.steps),
            "hmpc": steps_per_second(args.scenario, "hmpc", args.envs, args.planner_steps)}
    print(f"| {args.scenario}, PPO, {args.envs} envs | env steps/s |\n|---|---|")
    for under, sps in rows.items():
        print(f"| under {under} | {sps:.0f} |")
    out = {"scenario": args.scenario, "envs": args.envs, "steps_per_s": rows}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
