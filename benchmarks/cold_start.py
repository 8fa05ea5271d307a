"""Cold start: time from a fresh process to its first planning cycle, with an empty solver cache.

    python benchmarks/cold_start.py [--runs N] [--scenario left-turn] [--set KEY=VALUE ...] [--json PATH]

Each run starts ``python`` in a subprocess with ``HMPC_CACHE_DIR`` an empty temporary folder,
builds the scenario's env and the planner (which compiles the solvers' generated C: the quick
``-O0`` libraries, with the ``-O1`` ones following in a detached process) and runs one planning
cycle; the time is taken in this process, from starting the child to reading its line after the
cycle. The child then exits; once the background builds are done (so they do not load the next
run), a second child on the now full cache gives the warm start. Interpreter start and imports
are included in both.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHILD = """
import time
t0 = time.perf_counter()
from hmpc_env.scenario_args import env_and_controller  # as hmpc eval: the builds start before highway-env imports
from hmpc_env.scenario_args import parse_sets
env, controller = env_and_controller({scenario!r}, parse_sets({sets!r}), "hmpc")
obs, info = env.reset(seed=0)
controller.reset(env)
controller.act(obs, info)
print("first cycle after", time.perf_counter() - t0, flush=True)
"""


def first_cycle(scenario: str, cache: str, sets: list[str]) -> dict:
    """Seconds from starting a child to its first planning cycle, and the build line it printed."""
    env = {**os.environ, "HMPC_CACHE_DIR": cache, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CHILD.format(scenario=scenario, sets=sets)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    seconds = time.perf_counter() - t0
    _, err = proc.communicate(timeout=600)
    if proc.returncode != 0 or not line.startswith("first cycle"):
        raise RuntimeError(f"the child failed (exit {proc.returncode}): {err[-800:]}")
    build = re.search(r"(\d+) librar\w+ \.\.\. done in ([\d.]+) s", err)
    return {"first_cycle_s": seconds, "libraries": int(build.group(1)) if build else 0,
            "build_s": float(build.group(2)) if build else None}


def wait_background(cache: str, timeout_s: float = 600.0) -> float:
    """Wait until the detached -O1 builds in ``cache`` are done; seconds waited."""
    t0 = time.perf_counter()
    while list(Path(cache).glob("*.building")) and time.perf_counter() - t0 < timeout_s:
        time.sleep(0.5)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--scenario", default="left-turn")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario key, as hmpc eval's (e.g. planner.lower.solver.backend=ipopt)")
    ap.add_argument("--json", default="out/benchmarks/cold_start.json")
    args = ap.parse_args(argv)
    runs = []
    for _ in range(args.runs):
        cache = tempfile.mkdtemp(prefix="hmpc-cold-")
        try:
            cold = first_cycle(args.scenario, cache, args.sets)
            waited = wait_background(cache)
            warm = first_cycle(args.scenario, cache, args.sets)
        finally:
            shutil.rmtree(cache, ignore_errors=True)
        runs.append({"cold": cold, "background_builds_s": waited, "warm": warm})
    print(f"{args.scenario}: seconds from starting python to the first planning cycle")
    print("| run | empty cache | libraries built | build | -O1 builds after (background) | cached |")
    print("|---|---|---|---|---|---|")
    for i, r in enumerate(runs):
        b = r["cold"]["build_s"]
        print(f"| {i + 1} | {r['cold']['first_cycle_s']:.1f} s | {r['cold']['libraries']} | "
              f"{'-' if b is None else f'{b:.1f} s'} | {r['background_builds_s']:.1f} s | {r['warm']['first_cycle_s']:.1f} s |")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scenario": args.scenario, "runs": runs}, indent=1))
    return {"runs": runs}


if __name__ == "__main__":
    main()
