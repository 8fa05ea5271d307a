"""``hmpc sweep SCENARIO [SCENARIO ...]``: closed-loop episodes over a grid (or random points)
of scenario and planner keys, humans and seeds, into a resumable Parquet store.

    hmpc sweep left-turn --grid planner.beta41=0.5,1,2 --grid planner.beta5=0.1,0.25 \\
        --episodes 4 --workers 2 --out out/lt-sweep
    hmpc sweep left-turn overtake --random 20 --range planner.beta6=1:30:log --human drift,aggressive \\
        --backend ray --address auto --workers 8 --out out/rand
"""
from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path

from hmpc_env.controllers import CONTROLLERS
from hmpc_env.errors import ConfigError
from hmpc_env.scenario_args import positive_int


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """The flags ``hmpc sweep`` and ``hmpc tune`` share: humans, controller, seeds, backend, budget."""
    p.add_argument("--human", action="append", default=[], metavar="NAME[,NAME...]",
                   help="human driver(s), repeatable or comma separated (default: the scenario's own)")
    p.add_argument("--controller", default="hmpc", choices=CONTROLLERS)
    p.add_argument("--episodes", type=positive_int, default=3, help="seeds per setting: S, S+1, ..., S+N-1")
    p.add_argument("--seed", type=int, default=0, help="the first episode seed (and the random points' seed)")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="local: a process pool here; ray: Ray actors (needs the ray extra)")
    p.add_argument("--address", help="with --backend ray: an existing cluster (auto, or ray://HOST:10001); "
                                     "default: a local Ray")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel workers (processes or Ray actors)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed scenario or planner key for every episode (like hmpc eval's)")
    p.add_argument("--budget", default="iterations", choices=("iterations", "wall"),
                   help="planner.lower.budget: iterations (default: the same rows on any machine and backend) "
                        "or wall (the interactive wall-clock budget, load dependent)")


def register(sub) -> None:
    p = sub.add_parser("sweep", help="episodes over a grid or random points of keys, humans and seeds (resumable)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario names, gym ids or YAML paths")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="swept values of a dotted key (repeatable: the full factorial grid)")
    p.add_argument("--random", type=int, metavar="N", help="N random points from the --range keys")
    p.add_argument("--range", action="append", default=[], metavar="KEY=LO:HI[:log]",
                   help="with --random: a key's interval (uniform, or log-uniform)")
    add_run_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="the sweep's folder: sweep.json, rows/, rows.csv")
    p.add_argument("--batch", type=positive_int, default=4, help="rows per Parquet part (flushed together)")
    p.add_argument("--plot", action="store_true", help="then draw the sweep's figures into DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def humans_of(items: list[str]) -> list[str | None]:
    names = [h.strip() for item in items for h in item.split(",") if h.strip()]
    return list(dict.fromkeys(names)) or [None]


def run_settings(args) -> tuple[list[str], list[str | None], list[int], dict, dict]:
    """(scenarios, humans, seeds, fixed overrides with the budget mode, their labels)."""
    from hmpc_env.config import merge
    from hmpc_env.scenario_args import parse_sets_labelled, resolve_scenario

    scenarios = [resolve_scenario(s) for s in getattr(args, "scenarios", None) or [args.scenario]]
    fixed, labels = parse_sets_labelled(args.set)
    if "human" in fixed:
        raise ConfigError("--set human=...: use --human NAME (repeatable) instead")
    fixed = merge({"planner": {"lower": {"budget": args.budget}}}, fixed)  # a --set wins
    labels.setdefault(("planner", "lower", "budget"), f"--budget {args.budget}")
    seeds = [args.seed + k for k in range(args.episodes)]
    return scenarios, humans_of(args.human), seeds, fixed, labels


def cmd_sweep(args) -> int:
    from hmpc_env.provenance import package_version
    from hmpc_env.sweep import spec as sp
    from hmpc_env.sweep.run import run_all
    from hmpc_env.sweep.store import Store
    from hmpc_env.sweep.summary import print_summary, summarize_rows
    from hmpc_env.sweep.tasks import make_tasks

    plot_sweep = _plotter() if args.plot else None  # before any episode: a missing part fails now
    scenarios, humans, seeds, fixed, labels = run_settings(args)
    if args.random is not None:
        if args.grid:
            raise ConfigError("--grid and --random: give one of them")
        ranges = sp.parse_ranges(args.range)
        points = sp.random_points(ranges, args.random, args.seed)
        space: dict = {"random": {"n": args.random, "ranges": args.range}}
    else:
        if args.range:
            raise ConfigError("--range is for --random N (or use --grid KEY=v1,v2,...)")
        grid = sp.parse_grid(args.grid)
        points = sp.grid_points(grid)
        space = {"grid": {k: v for k, (v, _) in grid.items()}}
    sp.validate(scenarios, humans, points, fixed, labels)
    spec = {"scenarios": scenarios, "humans": humans, "controller": args.controller, "episodes": args.episodes,
            "seed": args.seed, "swept": list(points[0].values), "set": args.set, "budget": args.budget, **space,
            "version": package_version(), "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    store = Store(args.out, spec, sp.swept_types(points), batch=args.batch)
    tasks = make_tasks(scenarios, humans, args.controller, points, seeds, fixed)
    skipped = sum(t["task_id"] in store.done for t in tasks)
    if skipped:
        print(f"resuming {args.out}: {skipped} of {len(tasks)} episodes are done", file=sys.stderr)
    rows = run_all(tasks, args, store)
    if rows is None:
        return 130
    print_summary(summarize_rows(rows))
    errors = [r for r in rows if r.get("error")]
    for r in errors[:5]:
        print(f"error: {r['scenario']} {r['point_label']} seed={r['seed']}: {r['error']}", file=sys.stderr)
    print(f"wrote {len(rows)} rows to {args.out}/rows (Parquet) and {args.out}/rows.csv")
    if plot_sweep is not None:
        written = plot_sweep(args.out)
        written = [written] if isinstance(written, (str, Path)) else list(written or [])
        if written:
            print("wrote " + ", ".join(str(w) for w in written))
    return 0


def _plotter():
    import importlib

    try:  # the figures' module (issue 11 item 5)
        return importlib.import_module("hmpc_env.sweep.plots").plot_sweep
    except ModuleNotFoundError as err:
        raise ConfigError(f"--plot needs hmpc_env.sweep.plots ({err})") from None
