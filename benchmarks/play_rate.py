"""The ``hmpc play`` loop's rate with the planner in the loop, headless (SDL's dummy driver).

Per scenario: one drive of ``--steps`` steps with the keyboard human holding the throttle (an
injected key event), through the same window loop as ``hmpc play`` (env step, planner cycle,
road and HUD drawn, window flipped). Reports the busy time per step (everything but the pacing
sleep: p50, p99, max) and the rate it allows, and with ``--paced`` the rate the paced loop kept.
Run: ``SDL_VIDEODRIVER=dummy python benchmarks/play_rate.py [SCENARIO ...] [--steps N] [--paced]
[--json PATH]``.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from hmpc_env.controllers import make_controller
from hmpc_env.humans.interactive import KeyboardHuman
from hmpc_env.play.recording import drive
from hmpc_env.play.window import KeyTracker, Window
from hmpc_env.report import print_table, write_json
from hmpc_env.scenario_args import make_env


def measure(scenario: str, steps: int, paced: bool, controller: str = "hmpc") -> dict:
    import pygame

    pygame.display.init()
    env = make_env(scenario, {"duration": 3600.0}, render=True)
    tracker = KeyTracker()
    human = KeyboardHuman(env.unwrapped.scenario, tracker.keys)
    window = Window(env, tracker, scenario, realtime=paced, wait_at_end=False)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP))
    window.start()
    episode, _ = drive(env, make_controller(controller, env), 0, driver=human, max_steps=steps,
                       on_step=window.on_step)
    stats = window.loop_stats()
    busy = np.array(window.busy[1:]) * 1e3
    cycle = np.array([s["cycle_ms"] for s in episode.steps[1:] if "cycle_ms" in s])
    env.close()
    return {"scenario": scenario, "steps": len(episode.steps), "busy_p50_ms": float(np.percentile(busy, 50)),
            "busy_p99_ms": float(np.percentile(busy, 99)), "busy_max_ms": float(busy.max()),
            "cycle_p50_ms": float(np.percentile(cycle, 50)) if len(cycle) else float("nan"),
            "rate_allowed_hz": float(1e3 / np.percentile(busy, 50)),
            "rate_kept_hz": stats["rate_kept_hz"] if paced else float("nan"),
            "policy_hz": env.unwrapped.scenario.policy_frequency}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["left-turn", "overtake", "map-left-turn"])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--paced", action="store_true", help="pace at the policy rate, as `hmpc play` does")
    ap.add_argument("--json", default="out/play_rate.json")
    args = ap.parse_args(argv)
    rows = [measure(s, args.steps, args.paced) for s in args.scenarios]
    print_table(rows, keys=list(rows[0]), short={}, left=("scenario",))
    write_json(args.json, rows)
    return rows


if __name__ == "__main__":
    main()
