"""Sweep throughput: episodes per minute of an ``hmpc sweep`` on the local process pool at 1 and
2 workers and on a local Ray at 2 workers, after the solvers are built.

The sweep is issue 11's: left-turn, a 2 x 3 grid (beta41 x beta6) x 4 seeds = 24 episodes, with
the deterministic budget (``planner.lower.budget=iterations``, as ``hmpc sweep`` runs). Each
backend first runs one untimed episode per worker (the workers build their env and load the
solvers), then the timed sweep into a fresh store (Parquet parts and CSV included). Reported per
backend: wall time, episodes per minute, the speed-up over 1 worker, the mean episode time
inside the workers and the overhead per episode (wall x workers / episodes - that mean), and
Ray's wall time per episode against the local pool's at the same worker count.

Run: ``python benchmarks/sweep_throughput.py [--scenario left-turn] [--episodes 4] [--no-ray]
[--set duration=10] [--json out/sweep_throughput.json]``.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

GRID = ["planner.beta41=0.5,1,2", "planner.beta6=3,6"]  # 3 x 2 points


def run_backend(name: str, workers: int, tasks: list[dict], warm: list[dict]) -> dict:
    from hmpc_env.sweep.backends import make_backend
    from hmpc_env.sweep.run import run_tasks
    from hmpc_env.sweep.store import Store

    t_start = time.perf_counter()
    backend = make_backend(name, workers)
    try:
        list(backend.run(warm[:workers]))  # untimed: each worker builds its env and loads its solvers
        ready = time.perf_counter() - t_start
        with tempfile.TemporaryDirectory() as out:
            store = Store(out, {"benchmark": name, "workers": workers}, batch=4)
            t0 = time.perf_counter()
            rows = run_tasks(tasks, backend, store, progress=False, label=f"{name} x{workers}")
            wall = time.perf_counter() - t0
    finally:
        backend.close()
    inside = sum(r["elapsed_s"] for r in rows) / len(rows)
    return {"backend": name, "workers": workers, "episodes": len(rows), "errors": sum(bool(r["error"]) for r in rows),
            "startup_s": ready, "wall_s": wall, "episodes_per_min": 60.0 * len(rows) / wall,
            "episode_s": inside, "overhead_per_episode_s": wall * workers / len(rows) - inside,
            "wall_per_episode_s": wall / len(rows)}


def main(argv=None) -> dict:
    from hmpc_env.config import merge
    from hmpc_env.report import print_table
    from hmpc_env.scenario_args import parse_sets_labelled
    from hmpc_env.sweep import spec as sp
    from hmpc_env.sweep.tasks import make_tasks

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="left-turn")
    ap.add_argument("--episodes", type=int, default=4, help="seeds per grid point")
    ap.add_argument("--workers", default="1,2", help="local pool sizes")
    ap.add_argument("--no-ray", action="store_true", help="skip Ray")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", default="out/sweep_throughput.json")
    args = ap.parse_args(argv)

    fixed, _ = parse_sets_labelled(args.set)
    fixed = merge({"planner": {"lower": {"budget": "iterations"}}}, fixed)
    points = sp.grid_points(sp.parse_grid(GRID))
    tasks = make_tasks([args.scenario], [None], "hmpc", points, list(range(args.episodes)), fixed)
    warm = make_tasks([args.scenario], [None], "hmpc", points[:1], [1000 + k for k in range(8)], fixed)
    runs = [run_backend("local", int(w), tasks, warm) for w in args.workers.split(",")]
    if not args.no_ray:
        runs.append(run_backend("ray", max(int(w) for w in args.workers.split(",")), tasks, warm))
    base = next((r for r in runs if r["backend"] == "local" and r["workers"] == 1), runs[0])
    for r in runs:
        r["speedup"] = r["episodes_per_min"] / base["episodes_per_min"]
        local = next((x for x in runs if x["backend"] == "local" and x["workers"] == r["workers"]), None)
        if r["backend"] == "ray" and local is not None:
            r["vs_local_wall_per_episode"] = r["wall_per_episode_s"] / local["wall_per_episode_s"] - 1.0
    print(f"{args.scenario}: {len(points)} points x {args.episodes} seeds = {len(tasks)} episodes "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print_table(runs, keys=("backend", "workers", "episodes", "errors", "startup_s", "wall_s", "episodes_per_min",
                            "speedup", "episode_s", "overhead_per_episode_s", "vs_local_wall_per_episode"),
                short={"episodes_per_min": "ep/min", "overhead_per_episode_s": "overhead_s",
                       "vs_local_wall_per_episode": "ray_vs_local"}, left=("backend",))
    doc = {"scenario": args.scenario, "grid": GRID, "seeds": args.episodes, "set": args.set,
           "load_average": os.getloadavg()[0], "cores": os.cpu_count(), "runs": runs}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))
    print(f"wrote {path}")
    return doc


if __name__ == "__main__":
    main()
