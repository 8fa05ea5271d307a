"""``hmpc play SCENARIO`` (drive it yourself, under shared control) and ``hmpc replay PATH``."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from hmpc_env.controllers import CONTROLLERS
from hmpc_env.errors import ConfigError

INPUTS = ("keyboard", "gamepad")


def register(sub) -> None:
    pl = sub.add_parser("play", help="drive a scenario yourself (keyboard or gamepad) under shared control",
                        description="A window at the scenario's policy rate: arrows or WASD steer (the wheel holds "
                                    "its angle and returns slowly to the centre), throttle and brake; P pauses, R "
                                    "restarts, Q quits. The HUD shows your command against the applied one.")
    pl.add_argument("scenario", help="a scenario name (`hmpc list`), its gym id or a YAML path")
    pl.add_argument("--controller", default="hmpc", choices=CONTROLLERS,
                    help="who turns your input into the car's command (human: nobody)")
    pl.add_argument("--human", help="keyboard, gamepad, or a scripted driver's name to watch it "
                                    "(default: the gamepad when one is connected, else the keyboard)")
    pl.add_argument("--record", metavar="PATH", help="write each drive to PATH (.npz; restarts: PATH-1.npz, ...)")
    pl.add_argument("--seed", type=int, default=0, help="the first drive's seed; a restart takes the next")
    pl.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key, e.g. controls.steer_rate_deg=45 (`hmpc list --keys`)")
    pl.add_argument("--max-steps", type=int, help="end each drive after this many steps and do not wait at its end")
    pl.add_argument("--fast", action="store_true", help="do not pace the loop at the policy rate (measuring)")
    pl.set_defaults(func=cmd_play)
    rp = sub.add_parser("replay", help="play a recording back through its controller, check it, draw it",
                        description="Feeds the recorded human commands through the recorded controller on the "
                                    "recorded env and seed, and says whether the trajectory is bit-for-bit the "
                                    "recorded one.")
    rp.add_argument("path", help="a recording written by `hmpc play --record`")
    rp.add_argument("--video", help="write a GIF or MP4 of the replay with the HUD")
    rp.add_argument("--controller", choices=CONTROLLERS,
                    help="another controller on the recorded human input (default: the recorded one)")
    rp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the recorded config (the replay then need not match)")
    rp.set_defaults(func=cmd_replay)


def _record_path(base: str, k: int) -> Path:
    path = Path(base)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    return path if k == 0 else path.with_name(f"{path.stem}-{k}{path.suffix}")


def cmd_play(args) -> int:
    from hmpc_env.controllers import make_controller
    from hmpc_env.humans import HumanDriver
    from hmpc_env.humans.interactive import GamepadHuman, KeyboardHuman
    from hmpc_env.play.recording import drive
    from hmpc_env.play.window import KeyTracker, Window, gamepad_axes
    from hmpc_env.report import fmt
    from hmpc_env.scenario_args import make_env, parse_sets_labelled, resolve_scenario

    scenario = resolve_scenario(args.scenario)
    overrides, labels = parse_sets_labelled(args.set)
    if args.record and "budget" not in overrides.get("planner", {}).get("lower", {}):
        # a recorded drive replays bit for bit: the planner's iteration budget, not the load-dependent
        # wall clock, decides its fallbacks (a --set planner.lower.budget=wall keeps the wall clock)
        overrides.setdefault("planner", {}).setdefault("lower", {})["budget"] = "iterations"
        labels[("planner", "lower", "budget")] = "--record (planner.lower.budget=iterations)"
    if args.human is not None and args.human not in INPUTS:
        overrides["human"] = args.human
        labels[("human",)] = f"--human {args.human}"
    env = make_env(scenario, overrides, render=True, labels=labels)
    import pygame

    pygame.display.init()
    tracker = KeyTracker()
    base = env.unwrapped
    driver: HumanDriver | None = None
    axes = gamepad_axes(tracker) if args.human in (None, "gamepad") else None
    if args.human == "gamepad" and axes is None:
        raise ConfigError("--human gamepad: pygame sees no gamepad connected; use --human keyboard")
    if axes is not None:
        driver, args.human = GamepadHuman(base.scenario, axes), "gamepad"
    elif args.human in (None, "keyboard"):
        driver, args.human = KeyboardHuman(base.scenario, tracker.keys), "keyboard"
    controller = make_controller(args.controller, env)
    window = Window(env, tracker, f"{Path(scenario).stem} [{args.controller}, {args.human}]",
                    realtime=not args.fast, wait_at_end=args.max_steps is None)
    command = "hmpc " + shlex.join(sys.argv[1:]) if sys.argv[1:] else ""
    seed, k = args.seed, 0
    try:
        while True:
            window.start()
            episode, recording = drive(env, controller, seed, driver=driver, on_step=window.on_step,
                                       max_steps=args.max_steps, command=command, scenario=scenario)
            if args.record and episode.steps:
                print(f"wrote {recording.save(_record_path(args.record, k))}")
            m = episode.metrics
            print(f"drive {k + 1} (seed {seed}): {len(episode.steps)} steps, " + ", ".join(
                f"{key}={fmt(m[key])}" for key in ("collided", "offroad", "arrived", "intervention_steer_max_deg",
                                                   "fallbacks") if key in m))
            outcome = window.end(episode)
            if outcome != "restart":
                break
            seed, k = seed + 1, k + 1
    finally:
        stats = window.loop_stats()
        if stats:
            print("loop: " + ", ".join(f"{key}={fmt(v)}" for key, v in stats.items()))
        env.close()
        pygame.display.quit()
    return 0


def cmd_replay(args) -> int:
    from hmpc_env.play.recording import load, replay
    from hmpc_env.report import print_table
    from hmpc_env.scenario_args import parse_sets

    if args.video:
        from hmpc_env.video import video_problem

        problem = video_problem(args.video)
        if problem:
            raise ConfigError(f"--video {problem}")
    recording = load(args.path)
    frames: list | None = [] if args.video else None
    episode, _, result = replay(recording, controller=args.controller, frames=frames, overrides=parse_sets(args.set))
    print_table([episode.metrics])
    print(result)
    if args.video and frames:
        from hmpc_env.video import write_video

        print(f"wrote {write_video(frames, args.video, fps=int(recording.meta['policy_frequency']))}")
    return 0

