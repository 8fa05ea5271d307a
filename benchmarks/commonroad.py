"""hmpc beside CommonRoad's reactive planner on the same CommonRoad scenarios, both judged by the
same drivability checker (``valid_solution``), side by side.

The peer is ``commonroad-reactive-planner`` (a sampling-based Frenet planner), when installed, in
the configuration of its repository's examples: a 2 s horizon (``time_steps_computation`` 20),
replanning every 3 steps, lateral samples within +/- 3 m, t_min 0.4 s, the BMW 320i; it runs in
its repository's closed loop (plan, take the next state, replan) until its goal is reached, no
trajectory is found, or the goal's last time step passes. hmpc runs as ``hmpc commonroad`` does.
Its package imports commonroad's protobuf reader, which fails with the protobuf 6 Ray needs, so
this script selects protobuf's pure-Python implementation for itself.

Run: ``python benchmarks/commonroad.py PATH [PATH ...] [--workers K] [--out DIR]`` (files or
folders; default: $HMPC_COMMONROAD_DIR). Writes ``DIR/benchmark.json``.
"""
from __future__ import annotations

import os
import sys

os.environ.setdefault("PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION", "python")  # before any commonroad import
# this file is named like the commonroad package: keep its folder off the import path
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import argparse
import time
from pathlib import Path


def peer_available() -> bool:
    try:
        import commonroad_rp.reactive_planner  # noqa: F401
    except Exception:  # noqa: BLE001 - not installed, or its imports fail: no peer
        return False
    return True


def run_reactive(job: dict) -> dict:
    """One scenario with the reactive planner; a row like ``hmpc commonroad``'s."""
    import logging
    import warnings

    warnings.filterwarnings("ignore")
    logging.disable(logging.WARNING)
    from commonroad_rp.reactive_planner import ReactivePlanner
    from commonroad_rp.utility.config import ReactivePlannerConfiguration
    from commonroad_rp.utility.evaluation import create_full_solution_trajectory, create_planning_problem_solution
    from commonroad_rp.utility.utils_coordinate_system import create_coordinate_system, create_initial_ref_path

    from hmpc_env.commonroad.scenario import load
    from hmpc_env.commonroad.solution import check

    path = Path(job["path"])
    row: dict = {"scenario": path.stem, "planner": "reactive", "solved": False, "counted": False}
    start = time.perf_counter()
    try:
        problem = load(path)
    except Exception as err:  # noqa: BLE001 - a bad file is its row
        row["reason"] = f"error: {err}"
        return row
    row.update(scenario=problem.name, tag=problem.tag)
    if problem.unusable:
        row["reason"] = f"not counted: {problem.unusable}"
        return row
    row["counted"] = True
    times: list[float] = []
    try:
        config = ReactivePlannerConfiguration()
        config.planning.dt = problem.dt
        config.planning.time_steps_computation = 20  # the repository example's 2 s horizon
        config.planning.planning_horizon = config.planning.dt * config.planning.time_steps_computation
        config.planning.replanning_frequency = 3
        config.sampling.t_min, config.sampling.d_min, config.sampling.d_max = 0.4, -3.0, 3.0
        config.general.path_output = config.general.path_logs = str(Path(job["out"]) / "reactive-logs")
        pp = problem.problem
        if getattr(pp.initial_state, "acceleration", None) is None:
            pp.initial_state.acceleration = 0.0
        config.update(scenario=problem.scenario, planning_problem=pp)
        config.planning_problem_set = problem.problems
        ref = create_initial_ref_path(problem.scenario.lanelet_network, pp)
        planner = ReactivePlanner(config)
        planner.set_reference_path(coordinate_system=create_coordinate_system(ref))
        planner.record_state_and_input(planner.x_0)
        last_step = problem.goal_steps()[1]
        reason, optimal = "", None
        while not planner.goal_reached():
            k = len(planner.record_state_list) - 1
            if planner.x_0.time_step >= last_step:
                reason = "the goal's last time step passed"
                break
            phase = k % config.planning.replanning_frequency
            if phase == 0:
                planner.set_desired_velocity(current_speed=planner.x_0.velocity)
                t0 = time.perf_counter()
                optimal = planner.plan()
                times.append(1e3 * (time.perf_counter() - t0))
                if not optimal:
                    reason = "no trajectory found"
                    break
            planner.record_state_and_input(optimal[0].state_list[1 + phase])
            planner.reset(initial_state_cart=planner.record_state_list[-1],
                          initial_state_curv=(optimal[1][1 + phase], optimal[2][1 + phase]),
                          collision_checker=planner.collision_checker, coordinate_system=planner.coordinate_system)
        trajectory = create_full_solution_trajectory(config, planner.record_state_list)
        solution = create_planning_problem_solution(config, trajectory, problem.scenario, pp)
        valid, why, cost = check(problem, solution)
        row.update(solved=valid, reason=why if not valid and not reason else reason if not valid else "", cost=cost)
    except Exception as err:  # noqa: BLE001 - the planner's failures (e.g. outside its curvilinear frame) are data
        row["reason"] = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
    if times:
        row["cycle_ms_p50"] = sorted(times)[len(times) // 2]
        row["cycle_ms_max"] = max(times)
    row["wall_s"] = time.perf_counter() - start
    return row


def main() -> int:
    from hmpc_env.commonroad.command import run_scenario, scenario_files, summary
    from hmpc_env.report import print_table, write_json
    from hmpc_env.stress import run_jobs

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="*", default=[os.environ.get("HMPC_COMMONROAD_DIR", "")])
    ap.add_argument("--out", default="out/commonroad-benchmark")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--controller", default="auto", choices=("auto", "hmpc"))
    args = ap.parse_args()
    files = scenario_files([p for p in args.paths if p])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [{"path": str(f), "controller": args.controller, "out": str(out / "hmpc")} for f in files]
    hmpc = run_jobs(jobs, workers=args.workers, fn=run_scenario, desc="hmpc")
    peer = (run_jobs([{**j, "out": str(out / "reactive")} for j in jobs], workers=args.workers, fn=run_reactive,
                     desc="reactive") if peer_available() else [])
    rows = []
    for k, h in enumerate(hmpc):
        row = {"scenario": h["scenario"], "tag": h.get("tag", ""), "hmpc": h["solved"], "hmpc_reason": h.get("reason", "")}
        if peer:
            row.update(reactive=peer[k]["solved"], reactive_reason=peer[k].get("reason", ""))
        rows.append(row)
    keys = ("scenario", "tag", "hmpc", "reactive", "hmpc_reason", "reactive_reason")
    print_table(rows, keys=keys, short={}, left=("scenario", "tag", "hmpc_reason", "reactive_reason"))
    s_h = summary(hmpc)
    print(f"hmpc ({args.controller}): solved {s_h['solved']} of {s_h['counted']}")
    s_p = summary(peer) if peer else None
    if s_p:
        print(f"reactive planner: solved {s_p['solved']} of {s_p['counted']}")
    else:
        print("reactive planner: not installed (pip install commonroad-reactive-planner)")
    doc = {"hmpc": hmpc, "reactive": peer, "summary": {"hmpc": s_h, "reactive": s_p}}
    write_json(out / "benchmark.json", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
