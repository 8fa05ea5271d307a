"""A sweep's tasks (scenarios x humans x points x seeds) and the pure function that runs one
and returns its row; in a worker process, the env and the planner are built once per scenario,
controller and non-planner overrides, and a grid point that changes only Table 2's weights
(or the budgets) is taken by :meth:`planners.hierarchical.HierarchicalPlanner.retune`, without
rebuilding a solver (the weights are parameters of the compiled solvers)."""
from __future__ import annotations

import hashlib
import json
import time

from hmpc_env.sweep.spec import Point, column_values, swept_types, task_overrides

TIMING_COLUMNS = ("elapsed_s", "cpu_s", *(f"cycle_{stage}ms_{q}" for stage in ("", "upper_", "lower_", "cpu_")
                                           for q in ("p50", "p99", "max")))  # the columns that depend on the machine's load


def task_id(scenario: str, human: str | None, controller: str, seed: int, overrides: dict) -> str:
    """The resume key: a hash of what decides the episode."""
    doc = json.dumps({"scenario": scenario, "human": human, "controller": controller, "seed": int(seed),
                      "overrides": overrides}, sort_keys=True, default=str)
    return hashlib.sha1(doc.encode()).hexdigest()[:16]


def make_tasks(scenarios: list[str], humans: list[str | None], controller: str, points: list[Point],
               seeds: list[int], fixed: dict) -> list[dict]:
    tasks = []
    types = swept_types(points)
    for scenario in scenarios:
        for human in humans:
            for point in points:
                overrides = task_overrides(fixed, human, point)
                for seed in seeds:
                    tasks.append({"task_id": task_id(scenario, human, controller, seed, overrides),
                                  "scenario": scenario, "human": human, "controller": controller, "seed": int(seed),
                                  "point": point.index, "point_label": point.label, "values": column_values(point, types),
                                  "overrides": overrides})
    return tasks


# ---- the worker side ---------------------------------------------------------------------------
_ENVS: dict = {}  # (scenario, non-planner overrides) -> env
_CONTROLLERS: dict = {}  # (scenario, non-planner overrides, controller) -> controller


def _split(overrides: dict) -> tuple[dict, dict]:
    rest = {k: v for k, v in overrides.items() if k != "planner"}
    return rest, overrides.get("planner", {})


def _env_and_controller(scenario: str, controller: str, overrides: dict):
    """The worker's env (built once per scenario and non-planner keys) with the task's resolved
    config, and its controller, retuned to the task's planner keys when that needs no rebuild."""
    from hmpc_env.config import load_scenario
    from hmpc_env.controllers import make_controller
    from hmpc_env.scenario_args import make_env

    config = load_scenario(scenario, overrides=overrides)
    rest, _ = _split(overrides)
    key = (scenario, json.dumps(rest, sort_keys=True, default=str))
    if key not in _ENVS:
        _ENVS[key] = make_env(scenario, overrides, render=False)
    env = _ENVS[key]
    env.unwrapped.scenario = config  # every key of the task, on the file's values
    ckey = (*key, controller)
    ctrl = _CONTROLLERS.get(ckey)
    policy = getattr(ctrl, "policy", None)
    if policy is not None:
        from hmpc_env.policy import planner_config_for

        if not policy.planner.retune(planner_config_for(env, mode=controller)):
            ctrl = None  # a key the solvers are built for changed: build anew
    if ctrl is None:
        ctrl = _CONTROLLERS[ckey] = make_controller(controller, env)
    return env, ctrl, config


def flatten(metrics: dict) -> dict:
    """Episode metrics as columns: ``levels`` as ``levels.shared``, ... (every PlanLevel, 0 if unused)."""
    from planners.types import PlanLevel

    out = {k: v for k, v in metrics.items() if not isinstance(v, dict)}
    levels = metrics.get("levels", {})
    out.update({f"levels.{lv}": int(levels.get(str(lv), 0)) for lv in PlanLevel})
    return out


def run_task(task: dict) -> dict:
    """One episode's row; an exception is recorded in the row's ``error``, never raised."""
    from hmpc_env.provenance import package_version, provenance
    from hmpc_env.runner import run_episode

    t0, c0 = time.perf_counter(), time.process_time()
    row = {k: task[k] for k in ("task_id", "point", "point_label", "scenario", "controller", "seed")}
    row.update(human=task["human"], version=package_version(), error=None, **task["values"])
    try:
        env, controller, config = _env_and_controller(task["scenario"], task["controller"], task["overrides"])
        row["human"] = config.human
        row["config"] = json.dumps(provenance(config, task["overrides"], task["seed"])["config"], sort_keys=True)
        ep = run_episode(env, controller, task["seed"])
        row.update(flatten({k: v for k, v in ep.metrics.items() if k != "seed"}))
    except Exception as exc:  # noqa: BLE001 - a failed episode is a row, not the end of the sweep
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["elapsed_s"] = time.perf_counter() - t0
    # the worker process's CPU time (all its threads: a Ray worker's own included); elapsed_s minus
    # this is time spent waiting for a core, which on a shared machine depends on the other jobs
    row["cpu_s"] = time.process_time() - c0
    return row
