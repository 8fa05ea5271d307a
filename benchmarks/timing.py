"""Full hierarchical cycle time per scenario, closed loop (the paper's Fig. 12).

The paper reports 60 ms mean and 120 ms worst per cycle (MATLAB + FORCESpro, AMD 5600X). Our
goal on a 2-core machine: median <= 8 ms, p99 <= 20 ms. The first cycle of a process, which
builds (or loads from the disk cache) the compiled solver, is reported apart.
Run: ``python benchmarks/timing.py [--seeds N] [--scenarios ...] [--humans ...] [--json PATH] [--plot PATH]``;
``--humans lane-keep aggressive drift step-steer`` times each scenario under each of these drivers
(the JSON then holds ``{scenario: {human: {stage: stats}}}`` and ``by_human``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# benchmarks/commonroad.py is named like the commonroad package, which --scenarios commonroad imports
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import numpy as np

from hmpc_env.cli import _make_env
from hmpc_env.controllers import make_controller
from hmpc_env.plots import plot_cycle_times
from hmpc_env.runner import run_episode
from hmpc_env.stress import real_time

SCENARIOS = ("overtake", "left-turn", "shared-control")


def _stats(ms: np.ndarray) -> dict:
    return {"n": int(ms.size), "mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--json", default="out/timing.json")
    ap.add_argument("--plot", default="out/timing.png")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS),
                    help="scenario names (e.g. map-left-turn map-e6mini for the OpenDRIVE maps)")
    ap.add_argument("--humans", nargs="+", metavar="HUMAN",
                    help="time each scenario under each of these scripted drivers (default: the scenario's own)")
    args = ap.parse_args(argv)
    if args.humans:
        from hmpc_env.humans import HUMANS

        bad = [h for h in args.humans if h not in HUMANS]
        if bad:
            ap.error(f"--humans: unknown driver(s) {', '.join(bad)}; known: {', '.join(sorted(HUMANS))}")
    humans = args.humans or [None]
    result, episodes, first = {}, {}, None
    by_human: dict = {}
    for name in args.scenarios:
        for human in humans:
            # the real-time budget everywhere (CommonRoad's offline default is the iteration budget)
            env = _make_env(name, {**real_time(), **({"human": human} if human else {})}, render=False)
            controller = make_controller("hmpc", env)
            eps = [run_episode(env, controller, args.seed + k) for k in range(args.seeds)]
            episodes[f"{name}/{human}" if human else name] = eps
            if first is None:
                first = float(eps[0].steps[0]["cycle_ms"])
                eps[0].steps[0]["cycle_ms"] = eps[0].steps[0]["cycle_cpu_ms"] = np.nan  # solver build or cache load
            stage = {}
            # "cpu": the planner's CPU time in the cycle; a total far above it was time off the CPU
            for label, key in (("upper", "cycle_upper_ms"), ("lower", "cycle_lower_ms"), ("total", "cycle_ms"),
                               ("cpu", "cycle_cpu_ms")):
                ms = np.array([s[key] for ep in eps for s in ep.steps], dtype=float)
                stage[label] = _stats(ms[np.isfinite(ms)])
            if human:
                result.setdefault(name, {})[human] = stage
                by_human.setdefault(human, []).extend(s["cycle_ms"] for ep in eps for s in ep.steps)
            else:
                result[name] = stage
    all_ms = np.array([s["cycle_ms"] for eps in episodes.values() for ep in eps for s in ep.steps], dtype=float)
    if by_human:
        result["by_human"] = {h: {"total": _stats(np.array(v, dtype=float)[np.isfinite(np.array(v, dtype=float))])}
                              for h, v in by_human.items()}
    result["all"] = {"total": _stats(all_ms[np.isfinite(all_ms)])}
    result["first_cycle_ms"] = first
    human_col = f"{'human':<12}" if args.humans else ""
    print(f"{'scenario':<16}{human_col}{'stage':<8}{'n':>6}{'mean':>8}{'p50':>8}{'p99':>8}{'max':>8}  [ms]")

    def line(name, human, stage, st):
        who = f"{human or '':<12}" if args.humans else ""
        print(f"{name:<16}{who}{stage:<8}{st['n']:>6}{st['mean']:>8.2f}{st['p50']:>8.2f}{st['p99']:>8.2f}{st['max']:>8.2f}")

    for name, stages in result.items():
        if not isinstance(stages, dict):
            continue
        if args.humans and name not in ("all",):  # {human: {stage: stats}} (by_human: {human: {"total": ...}})
            for human, per in stages.items():
                for stage, st in per.items():
                    line("all humans" if name == "by_human" else name, human, stage, st)
            continue
        for stage, st in stages.items():
            line(name, "", stage, st)
    print(f"first cycle (solver build / cache load): {first:.0f} ms; goals: p50 <= 8 ms, p99 <= 20 ms; "
          f"paper: 60 ms mean, 120 ms max")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2))
    plot_cycle_times(episodes, args.plot)
    return result

if __name__ == "__main__":
    main()
