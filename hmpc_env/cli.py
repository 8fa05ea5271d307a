"""The ``hmpc`` command: ``hmpc eval SCENARIO ...`` runs closed-loop episodes and reports them;
``hmpc stress`` draws dangerous settings at random (:mod:`hmpc_env.stress`).

Examples::

    hmpc list
    hmpc eval left-turn --episodes 5 --seed 100 --json out/left.json --plot out/
    hmpc eval shared-control --controller human --set step_angle_deg=-30
    hmpc eval overtake --set planner.beta42=3 --video out/overtake.gif
    hmpc stress left-turn overtake --episodes 6 --seed 1 --workers 2 --json out/stress.json
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hmpc_env import compare as compare_cli
from hmpc_env.commonroad.command import register as register_commonroad
from hmpc_env.config import ConfigError
from hmpc_env.controllers import CONTROLLERS
from hmpc_env.errors import OpenDriveError
from hmpc_env.play import commands as play_commands
from hmpc_env.report import finite as _finite
from hmpc_env.report import fmt as _format
from hmpc_env.report import print_table, write_json
from hmpc_env.scenario_args import env_and_controller as _env_and_controller
from hmpc_env.scenario_args import make_env as _make_env
from hmpc_env.scenario_args import parse_sets, parse_sets_labelled, positive_int, resolve_scenario
from hmpc_env.sweep import cli as sweep_cli
from hmpc_env.sweep import tune as tune_cli
from hmpc_env.sweep.plots import register as register_plot_sweep


def version() -> str:
    from hmpc_env.provenance import package_version

    return package_version()


def cmd_eval(args) -> int:
    from tqdm import tqdm

    from hmpc_env.runner import run_episode, summary_over

    if args.video:  # before the episode runs, not after
        from hmpc_env.video import video_problem

        problem = video_problem(args.video)
        if problem:
            raise ConfigError(f"--video {problem}")
    args.scenario = resolve_scenario(args.scenario)
    overrides, labels = parse_sets_labelled(args.set)
    if args.human:
        overrides["human"] = args.human
        labels[("human",)] = f"--human {args.human}"
    env, controller = _env_and_controller(args.scenario, overrides, args.controller, render=bool(args.video),
                                          labels=labels)
    episodes = []
    frames: list | None = [] if args.video else None
    for k in tqdm(range(args.episodes), desc=f"{args.scenario} [{args.controller}]", unit="ep",
                  disable=args.episodes < 2 and not sys.stderr.isatty()):
        episodes.append(run_episode(env, controller, args.seed + k, frames=frames if k == 0 else None))
    rows = [e.metrics for e in episodes]
    summary = summary_over(episodes)
    print_table(rows)
    print("summary: " + ", ".join(f"{k}={_format(v)}" for k, v in summary.items()))
    base = env.unwrapped
    if args.json:
        from hmpc_env.provenance import provenance

        doc = {"scenario": args.scenario, "controller": args.controller, "human": base.scenario.human,
               **provenance(base.scenario, overrides, args.seed), "episodes": rows, "summary": summary}
        write_json(args.json, doc)
    if args.plot:
        from hmpc_env.plots import plot_cycle_times, plot_steering, plot_trajectory

        out = Path(args.plot)
        name = Path(args.scenario).stem
        written = [plot_trajectory(env, episodes[0], out / f"{name}-{args.controller}-trajectory.png"),
                   plot_steering(env, episodes[0], out / f"{name}-{args.controller}-steering.png")]
        cyc = plot_cycle_times({name: episodes}, out / f"{name}-{args.controller}-cycle-times.png",
                               dt=1.0 / base.scenario.policy_frequency)
        written += [cyc] if cyc else []
        print("wrote " + ", ".join(str(w) for w in written))
    if args.video and frames:
        from hmpc_env.video import write_video

        print(f"wrote {write_video(frames, args.video, fps=base.scenario.policy_frequency)}")
    return 0


def _cmd_stress(args) -> int:
    from hmpc_env.stress import cmd_stress

    return cmd_stress(args)


def cmd_list(args) -> int:
    from hmpc_env.config import ScenarioConfig, key_rows, load_scenario, markdown_table, read_yaml
    from scenarios import scenario_names, scenario_path

    if args.keys is not None:  # a scenario's keys (its values as defaults), or the keys every scenario has
        config = load_scenario(args.keys) if args.keys else ScenarioConfig()
        rows = key_rows(type(config), config)
        if args.markdown:
            print(markdown_table([{**r, "default": r["value"]} for r in rows]))
            return 0
        width = max(len(r["key"]) for r in rows)
        for r in rows:
            print(f"{r['key']:<{width}}  {r['type']:<12} {r['value']:<14} {r['range']:<20} {r['meaning']}")
        return 0
    for name in scenario_names():
        data = read_yaml(scenario_path(name))
        print(f"{name:<16} {data.get('env', ''):<22} {data.get('description', '')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hmpc", description="Hierarchical MPC shared control on highway-env.")
    ap.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = ap.add_subparsers(dest="command", required=True)
    ev = sub.add_parser("eval", help="run closed-loop episodes of a scenario and report their metrics")
    ev.add_argument("scenario", help="a scenario name (see `hmpc list`), its gym id (HMPCLeftTurn-v0) or a YAML path")
    ev.add_argument("--controller", default="hmpc", choices=CONTROLLERS)
    ev.add_argument("--human", help="the human driver (overrides the scenario's): a scripted name or model:PATH, "
                                    "a learned one (model:PATH?sample samples its actions)")
    ev.add_argument("--episodes", type=positive_int, default=1)
    ev.add_argument("--seed", type=int, default=0, help="episodes use seeds S, S+1, ...")
    ev.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key: planner.KEY, planner.lower.KEY, adapter.KEY, reward.KEY "
                         "(`hmpc list --keys` lists them)")
    ev.add_argument("--json", help="write per-episode metrics and the summary to this file")
    ev.add_argument("--plot", help="write the figures into this folder")
    ev.add_argument("--video", help="write a GIF or MP4 of the first episode (needs the video extra)")
    ev.set_defaults(func=cmd_eval)
    st = sub.add_parser("stress", help="closed-loop episodes with randomly drawn dangerous humans and settings",
                        description="Draws per episode a human driver, the ego's speed, traffic and the scenario's "
                                    "own keys from a Generator seeded by --seed, runs them closed loop and reports "
                                    "failures with the `hmpc eval` command that reproduces each.")
    st.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="scenario names (default: every `hmpc list` one)")
    st.add_argument("--episodes", type=positive_int, default=6, help="episodes per scenario")
    st.add_argument("--seed", type=int, default=0, help="seeds the drawn settings; episode k runs env seed S+k")
    st.add_argument("--workers", type=positive_int, default=1, help="processes running episodes in parallel")
    st.add_argument("--controller", default="hmpc", choices=CONTROLLERS)
    st.add_argument("--human", action="append", metavar="NAME",
                    help="drive with this human instead of a drawn one (a scripted name or model:PATH); "
                         "repeat to take them in turn")
    st.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a key for every episode and scenario, over the drawn ones (e.g. duration=10)")
    st.add_argument("--json", help="write the table, the failures and every episode's settings and metrics")
    st.set_defaults(func=_cmd_stress)
    from hmpc_env.rl.train import register as register_train_human

    register_train_human(sub)
    ls = sub.add_parser("list", help="list the scenarios (or one scenario's keys)")
    ls.add_argument("--keys", metavar="SCENARIO", nargs="?", const="",
                    help="print every key (of SCENARIO, with its values) with type, default, range and meaning")
    ls.add_argument("--markdown", action="store_true", help="with --keys: as a Markdown table (the README's)")
    ls.set_defaults(func=cmd_list)
    sweep_cli.register(sub)
    tune_cli.register(sub)
    compare_cli.register(sub)
    play_commands.register(sub)  # hmpc play, hmpc replay
    register_commonroad(sub)
    register_plot_sweep(sub)
    return ap


def _plain_warnings() -> None:
    """hmpc's own warnings (``hmpc: ...``, e.g. no C compiler) as plain stderr lines, without
    the file and source line of the code that raised them."""
    import warnings

    shown = warnings.showwarning
    if getattr(shown, "hmpc_plain", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if str(message).startswith("hmpc: "):
            print(f"{message} [{category.__name__}]", file=file or sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    show.hmpc_plain = True  # type: ignore[attr-defined]  # marks our wrapper, so it wraps once
    warnings.showwarning = show


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    _plain_warnings()
    try:
        return args.func(args)
    except (ConfigError, OpenDriveError) as err:  # bad input: a message, not a traceback
        print(f"hmpc: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["_finite", "_make_env", "build_parser", "main", "parse_sets", "parse_sets_labelled", "print_table",
           "resolve_scenario"]  # the helpers live in hmpc_env.scenario_args and hmpc_env.report
