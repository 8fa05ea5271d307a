"""``hmpc commonroad PATH [PATH ...] --out DIR``: drive CommonRoad scenarios closed loop, write a
solution file per scenario, check it with the drivability checker, and report a table.

Each scenario runs in ``HMPCCommonRoad-v0`` (:mod:`hmpc_env.envs.commonroad_env`) at its own
time step with the others replayed; the ego's states become KS states
(:mod:`hmpc_env.commonroad.solution`), written with ``CommonRoadSolutionWriter`` and judged by
``valid_solution`` (goal, collisions, road boundary, KS feasibility) and ``CostFunctionEvaluator``
(SM1). ``--workers`` runs scenarios in a process pool (:func:`hmpc_env.stress.run_jobs`).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from hmpc_env.scenario_args import positive_int

COLUMNS = ("scenario", "tag", "solved", "reason", "cost", "cycle_ms_p50", "cycle_ms_max", "steps", "wall_s")


def scenario_files(paths: list[str]) -> list[Path]:
    """The .xml files named, folders searched (sorted); a path that does not exist is an error."""
    from hmpc_env.commonroad.errors import CommonRoadError

    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(f for f in p.glob("*.xml") if not f.name.startswith("solution_"))
        elif p.is_file():
            out.append(p)
        else:
            raise CommonRoadError("no such file or folder", file=str(p))
    return out


def run_scenario(job: dict) -> dict:
    """Drive one scenario file and judge its solution; a row of the table (never raises for a
    bad scenario: the reason says what went wrong)."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401  (registers the ids)
    from hmpc_env.commonroad.scenario import load
    from hmpc_env.commonroad.solution import check, ks_state, solution_for, write
    from hmpc_env.controllers import make_controller
    from hmpc_env.errors import ConfigError
    from hmpc_env.runner import run_episode

    path = Path(job["path"])
    row: dict = {"scenario": path.stem, "file": str(path), "tag": "", "solved": False, "counted": False}
    start = time.perf_counter()
    try:
        problem = load(path)
        row.update(scenario=problem.name, tag=problem.tag)
        if problem.unusable:
            row["reason"] = f"not counted: {problem.unusable}"
            return row
        row["counted"] = True
        env = gym.make("HMPCCommonRoad-v0", config={"scenario_file": str(path), **job.get("overrides", {})})
        controller = make_controller(job["controller"], env)
        episode = run_episode(env, controller, job.get("seed", 0))
    except ConfigError as err:
        row["reason"] = f"error: {err}"
        return row
    except Exception as err:  # noqa: BLE001 - one scenario's failure is its row, never the whole run's
        row["reason"] = f"error: {type(err).__name__}: {err}"
        return row
    base: Any = env.unwrapped
    states = [ks_state([x, y, v, phi, delta], base.params, base.start_step + k)
              for k, (_, x, y, phi, v, delta) in enumerate(episode.ego)]
    solution = solution_for(problem, states)
    row["solution"] = write(solution, job["out"])
    valid, reason, cost = check(problem, solution)
    m = episode.metrics
    if not valid and m.get("collided"):
        reason = f"collided in hmpc's sim; checker: {reason}"
    elif not valid and m.get("offroad"):
        reason = f"left the driving area; checker: {reason}"
    row.update(solved=valid, reason=reason, cost=cost, cycle_ms_p50=m.get("cycle_ms_p50"),
               cycle_ms_max=m.get("cycle_ms_max"), steps=len(episode.steps), levels=m.get("levels"),
               arrived=bool(m.get("arrived")), wall_s=time.perf_counter() - start)
    env.close()
    return row


def summary(rows: list[dict]) -> dict:
    counted = [r for r in rows if r.get("counted")]
    solved = sum(bool(r["solved"]) for r in counted)
    return {"files": len(rows), "counted": len(counted), "solved": solved,
            "solved_share": solved / len(counted) if counted else float("nan")}


def cmd_commonroad(args) -> int:
    from hmpc_env.report import print_table, write_json
    from hmpc_env.scenario_args import parse_sets
    from hmpc_env.stress import run_jobs

    files = scenario_files(args.paths)
    overrides = parse_sets(args.set)
    if args.human:
        overrides["human"] = args.human
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [{"path": str(f), "controller": args.controller, "overrides": overrides, "out": str(out)} for f in files]
    rows = run_jobs(jobs, workers=args.workers, progress=True, fn=run_scenario, desc="commonroad")
    print_table(rows, keys=COLUMNS, short={}, left=("scenario", "tag", "reason"))
    s = summary(rows)
    print(f"solved {s['solved']} of {s['counted']} counted scenarios ({100 * s['solved_share']:.0f} %), "
          f"{s['files'] - s['counted']} not counted")
    doc = {"controller": args.controller, "overrides": overrides, "rows": rows, "summary": s}
    write_json(out / "results.json", doc)
    print(f"wrote {len([r for r in rows if 'solution' in r])} solution files in {out}")
    return 0


def register(sub) -> None:
    """The ``hmpc commonroad`` subcommand."""
    p = sub.add_parser("commonroad", help="drive CommonRoad scenarios, write and check their solution files",
                       description="Drives each CommonRoad scenario closed loop (the ego at the scenario's time "
                                   "step, the recorded vehicles replayed), writes a solution file per scenario "
                                   "(KS model, BMW_320i, SM1), checks it with the drivability checker and prints "
                                   "a table. Needs the commonroad extra.")
    p.add_argument("paths", nargs="+", metavar="PATH", help="scenario files (.xml) or folders of them")
    p.add_argument("--out", required=True, help="folder for the solution files and results.json")
    p.add_argument("--workers", type=positive_int, default=1, help="processes running scenarios in parallel")
    p.add_argument("--controller", default="auto", choices=("auto", "hmpc"))
    p.add_argument("--human", help="scripted human driver (default: the commonroad scenario's, lane-keep)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a key for every scenario")
    p.set_defaults(func=cmd_commonroad)
