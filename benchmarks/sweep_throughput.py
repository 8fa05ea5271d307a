"""Sweep throughput: episodes per minute of an ``hmpc sweep`` on the local process pool at 1 and
2 workers and on a local Ray at 2 workers, after the solvers are built, and Ray's overhead.

The sweep is issue 11's: left-turn, a 2 x 3 grid (beta41 x beta6) x 4 seeds = 24 episodes, with
the deterministic budget (``planner.lower.budget=iterations``, as ``hmpc sweep`` runs), so every
backend does the same work on the same seeds. Each run first runs one untimed episode per worker
(the workers build their env and load the solvers), then the timed sweep into a fresh store
(Parquet parts and CSV included). The pool and Ray at the largest worker count run ``--rounds``
times, alternating (pool, Ray; Ray, pool; ...), so that a change in the machine's load hits both.

Per run: wall time, episodes per minute, the speed-up over 1 worker, the mean episode time inside
the workers (the rows' ``elapsed_s``) and its CPU time (``cpu_s``), the driver's overhead per episode
(wall x workers / episodes - the mean episode time), and the CPU seconds per episode of every
process of the sweep: the driver, the workers, and the rest (Ray's own processes: raylet, GCS,
dashboard, agents, log monitor, and the actors' idle time; for the pool its forkserver).

**Ray's overhead**, the issue's goal being at most 5 %:

- ``ray_overhead`` = Ray's wall time per episode / the pool's at the same worker count - 1, the
  median over the rounds (each round's pair run back to back);
- ``ray_cpu_overhead`` = the same ratio of the CPU seconds per episode of all the sweep's processes,
  which does not count time spent waiting for a core (other jobs' load) and so says what Ray itself
  costs on a busy machine;
- ``in_worker`` = an episode's time inside a Ray actor / inside a pool worker - 1, the median over
  the tasks (the same seed and point on both) of every round, wall (``elapsed_s``) and CPU.

``--ray-niceness 15`` adds Ray with its actors at Ray's default niceness to the rounds (what the
backend ran before it kept the raylet's niceness): the difference shows when other jobs load the machine.

Run: ``python benchmarks/sweep_throughput.py [--scenario left-turn] [--episodes 4] [--rounds 3]
[--no-ray] [--ray-niceness 15] [--set duration=10] [--json out/sweep_throughput.json]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

from hmpc_env.report import write_json

GRID = ["planner.beta41=0.5,1,2", "planner.beta6=3,6"]  # 3 x 2 points


def _descendants_cpu() -> dict[int, float] | None:
    """CPU seconds (user + system) of every live descendant process of this one, by pid (Linux /proc)."""
    try:
        tick = os.sysconf("SC_CLK_TCK")
        stats: dict[int, tuple[int, float]] = {}
        for name in os.listdir("/proc"):
            if name.isdigit():
                try:
                    with open(f"/proc/{name}/stat") as f:
                        fields = f.read().rsplit(")", 1)[1].split()
                except OSError:
                    continue  # gone meanwhile
                stats[int(name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    except (OSError, ValueError, AttributeError):
        return None
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    out, todo = {}, list(children.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        out[pid] = stats[pid][1]
        todo.extend(children.get(pid, []))
    return out


def _cpu_since(before: dict[int, float] | None) -> float:
    """CPU seconds the descendants spent since ``before`` (new processes: all of theirs)."""
    after = _descendants_cpu()
    if before is None or after is None:
        return float("nan")
    return sum(cpu - before.get(pid, 0.0) for pid, cpu in after.items())


def run_backend(name: str, workers: int, tasks: list[dict], warm: list[dict], round_: int = 0,
                niceness: str | None = None) -> dict:
    """One timed sweep; ``niceness``: the Ray actors' ``RAY_worker_niceness`` instead of the backend's."""
    from hmpc_env.sweep import backends
    from hmpc_env.sweep.run import run_tasks
    from hmpc_env.sweep.store import Store

    load = os.getloadavg()[0]
    t_start = time.perf_counter()
    saved = dict(backends.ACTOR_ENV)
    if niceness is not None:
        backends.ACTOR_ENV["RAY_worker_niceness"] = niceness
    try:
        backend = backends.make_backend(name, workers)
    finally:
        backends.ACTOR_ENV.clear(), backends.ACTOR_ENV.update(saved)
    label = name if niceness is None or niceness == saved.get("RAY_worker_niceness") else f"{name} nice {niceness}"
    try:
        list(backend.run(warm[:workers]))  # untimed: each worker builds its env and loads its solvers
        ready = time.perf_counter() - t_start
        with tempfile.TemporaryDirectory() as out:
            store = Store(out, {"benchmark": name, "workers": workers}, batch=4)
            children = _descendants_cpu()
            t0, c0 = time.perf_counter(), time.process_time()
            rows = run_tasks(tasks, backend, store, progress=False, label=f"{name} x{workers}")
            wall, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
            children_cpu = _cpu_since(children)
    finally:
        backend.close()
    n = len(rows)
    inside = sum(r["elapsed_s"] for r in rows) / n
    episode_cpu = sum(r["cpu_s"] for r in rows) / n
    # with one worker the episodes run in the driver's process: its CPU time holds theirs
    driver = driver_cpu / n - (episode_cpu if workers <= 1 and name == "local" else 0.0)
    return {"backend": label, "workers": workers, "round": round_, "load_average": load, "episodes": n,
            "errors": sum(bool(r["error"]) for r in rows), "startup_s": ready, "wall_s": wall,
            "episodes_per_min": 60.0 * n / wall, "wall_per_episode_s": wall / n,
            "episode_s": inside, "episode_cpu_s": episode_cpu,
            "overhead_per_episode_s": wall * workers / n - inside,
            "driver_cpu_per_episode_s": driver,
            "other_cpu_per_episode_s": children_cpu / n - (episode_cpu if workers > 1 or name == "ray" else 0.0),
            "cpu_per_episode_s": (driver_cpu + children_cpu) / n,
            "times": {r["task_id"]: (r["elapsed_s"], r["cpu_s"]) for r in rows}}


def overhead(runs: list[dict], workers: int, ray_label: str = "ray") -> dict:
    """Ray against the pool at ``workers``: the ratios of the module docstring, paired by round and by task."""
    pairs = [(loc, ray) for loc in runs for ray in runs
             if loc["backend"] == "local" and ray["backend"] == ray_label and loc["workers"] == ray["workers"] == workers
             and loc["round"] == ray["round"]]
    if not pairs:
        return {}
    wall = [ray["wall_per_episode_s"] / loc["wall_per_episode_s"] for loc, ray in pairs]
    cpu = [ray["cpu_per_episode_s"] / loc["cpu_per_episode_s"] for loc, ray in pairs]
    in_wall, in_cpu = [], []
    for loc, ray in pairs:
        for task, (elapsed, task_cpu) in ray["times"].items():
            if task in loc["times"]:
                in_wall.append(elapsed / loc["times"][task][0])
                in_cpu.append(task_cpu / loc["times"][task][1])
    return {"workers": workers, "rounds": len(pairs),
            "ray_overhead": statistics.median(wall) - 1.0, "ray_overhead_per_round": [w - 1.0 for w in wall],
            "ray_cpu_overhead": statistics.median(cpu) - 1.0, "ray_cpu_overhead_per_round": [c - 1.0 for c in cpu],
            "in_worker_wall": statistics.median(in_wall) - 1.0, "in_worker_cpu": statistics.median(in_cpu) - 1.0}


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
    ap.add_argument("--rounds", type=int, default=3, help="alternating pool / Ray runs at the largest pool size")
    ap.add_argument("--no-ray", action="store_true", help="skip Ray")
    ap.add_argument("--ray-niceness", default="", help="also run Ray with the actors at these RAY_worker_niceness "
                                                       "values, e.g. 15 (Ray's default; the backend's is 0)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", default="out/sweep_throughput.json")
    args = ap.parse_args(argv)

    fixed, _ = parse_sets_labelled(args.set)
    fixed = merge({"planner": {"lower": {"budget": "iterations"}}}, fixed)
    points = sp.grid_points(sp.parse_grid(GRID))
    tasks = make_tasks([args.scenario], [None], "hmpc", points, list(range(args.episodes)), fixed)
    warm = make_tasks([args.scenario], [None], "hmpc", points[:1], [1000 + k for k in range(8)], fixed)
    sizes = [int(w) for w in args.workers.split(",")]
    top = max(sizes)
    runs = [run_backend("local", w, tasks, warm) for w in sizes if w != top]
    variants: list[tuple[str, str | None]] = [("local", None)]
    if not args.no_ray:
        variants += [("ray", None)] + [("ray", n) for n in args.ray_niceness.split(",") if n]
    for k in range(max(1, args.rounds)):
        runs += [run_backend(name, top, tasks, warm, k, nice) for name, nice in (variants if k % 2 == 0 else variants[::-1])]
    base = [r for r in runs if r["backend"] == "local" and r["workers"] == min(sizes)]
    base_rate = statistics.median(r["episodes_per_min"] for r in base)
    for r in runs:
        r["speedup"] = r["episodes_per_min"] / base_rate
    labels = list(dict.fromkeys(r["backend"] for r in runs if r["backend"] != "local"))
    vs = {label: overhead(runs, top, label) for label in labels}
    print(f"{args.scenario}: {len(points)} points x {args.episodes} seeds = {len(tasks)} episodes "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print_table(runs, keys=("backend", "workers", "round", "load_average", "startup_s", "wall_s", "episodes_per_min",
                            "speedup", "episode_s", "episode_cpu_s", "overhead_per_episode_s",
                            "driver_cpu_per_episode_s", "other_cpu_per_episode_s", "cpu_per_episode_s"),
                short={"load_average": "load", "episodes_per_min": "ep/min", "episode_cpu_s": "episode_cpu",
                       "overhead_per_episode_s": "overhead_s", "driver_cpu_per_episode_s": "driver_cpu",
                       "other_cpu_per_episode_s": "other_cpu", "cpu_per_episode_s": "cpu/episode"},
                left=("backend",))
    for label, ray in vs.items():
        print(f"{label} vs the pool at {top} workers, median of {ray['rounds']} alternating rounds: wall per episode "
              f"{100 * ray['ray_overhead']:+.1f} % (rounds: "
              + ", ".join(f"{100 * x:+.1f}" for x in ray["ray_overhead_per_round"])
              + f"), CPU per episode {100 * ray['ray_cpu_overhead']:+.1f} % (rounds: "
              + ", ".join(f"{100 * x:+.1f}" for x in ray["ray_cpu_overhead_per_round"])
              + f"); an episode inside an actor: wall {100 * ray['in_worker_wall']:+.1f} %, "
              f"CPU {100 * ray['in_worker_cpu']:+.1f} % (goal: at most +5 %)")
    for r in runs:
        r.pop("times")
    doc = {"scenario": args.scenario, "grid": GRID, "seeds": args.episodes, "set": args.set,
           "load_average": os.getloadavg()[0], "cores": os.cpu_count(), "runs": runs, "ray_vs_local": vs}
    write_json(args.json, doc)
    return doc


if __name__ == "__main__":
    main()
