"""Does a recorded drive replay bit-for-bit? A keyboard drive with random key presses (seeded)
through a controller, recorded, saved, loaded and replayed; prints steps, whether the replay is
exact and the largest ego state difference.

The planner's wall-clock budget is its one source of non-determinism, so planner drives are
recorded with ``planner.lower.budget`` = ``--budget`` (default ``iterations``, the deterministic
mode; ``wall`` with ``--budget-ms``, the planner's 18 ms by default).
Run: ``SDL_VIDEODRIVER=dummy python benchmarks/replay_exact.py [--scenario multi-lane]
[--seconds 30] [--controller hmpc] [--budget iterations|wall] [--budget-ms MS] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from hmpc_env.controllers import make_controller
from hmpc_env.humans.interactive import KeyboardHuman
from hmpc_env.play.recording import drive, load, replay
from hmpc_env.play.window import KeyTracker
from hmpc_env.report import print_table, write_json
from hmpc_env.scenario_args import make_env


def random_keys(seed: int):
    """An on_step hook that presses and releases the driving keys at random (holds of 0.3-2 s)."""
    import pygame

    rng = np.random.default_rng(seed)
    keys = [pygame.K_LEFT, pygame.K_RIGHT, pygame.K_UP, pygame.K_DOWN]
    held: dict[int, int] = {}

    def on_step(episode) -> bool:
        k = len(episode.steps)
        for key, until in list(held.items()):
            if k >= until:
                pygame.event.post(pygame.event.Event(pygame.KEYUP, key=key))
                del held[key]
        if rng.random() < 0.25:
            key = int(rng.choice([k_ for k_ in keys if k_ not in held] or keys))
            if key not in held:
                pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
                held[key] = k + int(rng.integers(3, 20))
        return True

    return on_step


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="multi-lane")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--controller", default="hmpc")
    ap.add_argument("--budget", choices=("iterations", "wall"), default="iterations")
    ap.add_argument("--budget-ms", type=float, help="with --budget wall: planner.budget_ms")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="out/replay_exact.json")
    args = ap.parse_args(argv)
    import pygame

    pygame.display.init()
    planner: dict = {"lower": {"budget": args.budget}}
    if args.budget_ms is not None:
        planner["budget_ms"] = args.budget_ms
    env = make_env(args.scenario, {"duration": args.seconds, "planner": planner}, render=False)
    tracker = KeyTracker()
    human = KeyboardHuman(env.unwrapped.scenario, tracker.keys)
    t0 = time.perf_counter()
    episode, recording = drive(env, make_controller(args.controller, env), args.seed, driver=human,
                               on_step=random_keys(args.seed))
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = recording.save(Path(tmp) / "drive.npz")
        size = path.stat().st_size
        _, _, result = replay(load(path))
    t2 = time.perf_counter()
    row = {"scenario": args.scenario, "controller": args.controller, "budget": args.budget,
           "budget_ms": env.unwrapped.scenario.planner.budget_ms,
           "steps": result.recorded_steps, "seconds": result.recorded_steps / env.unwrapped.scenario.policy_frequency,
           "exact": result.exact, "max_state_error": result.max_state_error, "file_kb": size / 1024,
           "drive_s": t1 - t0, "replay_s": t2 - t1,
           "intervention_steer_max_deg": episode.metrics.get("intervention_steer_max_deg", float("nan"))}
    print_table([row], keys=list(row), short={}, left=("scenario", "controller"))
    print(result)
    write_json(args.json, row)
    return row


if __name__ == "__main__":
    main()
