"""One lower-level MPCC solve per backend on the same recorded inputs, beside a fair plain baseline.

    python benchmarks/lower_level.py [--scenarios left-turn overtake] [--cycles N] [--json PATH] [--plot PATH]

1. **Record**: a closed-loop episode of each scenario (the real env, the default planner,
   ``hmpc_env.controllers.make_controller("hmpc")``, with ``planner.lower.budget=iterations`` so
   that the episode does not depend on the machine's load) records every planning input the lower level gets: ego
   state, reference path, obstacle tracks, human input, weights and limits.
2. **Replay** the inputs, in order, into each of this project's backends (:class:`MPCC` with
   ``rti``, ``sqp``, ``ipopt``: the full cycle of eq. (17) with its warm start and fallback
   chain, timed by ``Plan.solve_ms``) and into the **plain baseline** :class:`PlainIpopt`: what
   a competent CasADi user writes for the same problem. It is the very OCP of
   :func:`planners.lower.problem.build_problem` (same parameters, bounds, reference windows and
   envelope bounds as the MPCC's first solve), solved by ``nlpsol`` + ipopt with the exact
   Hessian, warm started each cycle from its previous solution shifted by one step *and its
   duals* (``warm_start_init_point``), ``tol`` 1e-6, ``acceptable_tol`` 1e-5, the adaptive barrier
   update (about half the iterations of the monotone one from a warm start here), ma27 when
   ipopt has HSL else mumps, no fallbacks, compiled: the same generated C and gcc
   ``-O1`` as the backends (:mod:`planners.lower.codegen`, which is what nlpsol's ``jit`` option
   does, but cached on disk), so compile time is not in its cycles either.
3. **Report** per backend the median, p90, p99 and max of the cycle's solve time, the ratio of the
   baseline's median to it, the same for the median CPU time of the process (``time.process_time``:
   on a machine other jobs load, wall time includes waiting for a core and CPU time does not), and the agreement with the baseline's converged solution on the
   cycles both solved at the first level: the first command's difference and the relative
   cost difference (so speed is not bought with a wrong answer).

Every backend replays with the iteration budget too (``MPCCConfig.budget = "iterations"``; the
planner runs with 16-18 ms of wall clock), so each does its full work and the fallback chain only
serves when a solve really fails.  Build times are reported
apart.  The first solve of each replay (a cold start: no previous solution) is counted.
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planners.lower.envelope import Limits, envelope_violation, state_bounds
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights, _WarmStart
from planners.lower.problem import (
    ProblemShape,
    build_problem,
    clip_initial_state,
    obstacle_params,
    pack_params,
    select_windows,
    stage_factors,
    windows_cover,
)
from planners.lower.solvers import NLPSolver, SolverOptions
from planners.types import EgoState, HumanInput, ObstacleTrack, Plan, PlanLevel, ReferencePath

BACKENDS = ("rti", "sqp", "ipopt")
BASELINE = "plain nlpsol+ipopt"
BUDGET_MS = 1000.0
# the recorded episode runs with the iteration budget (no wall-clock check): on a loaded machine the 18 ms
# budget skips solves, the fallbacks drive another trajectory, and the recorded inputs would depend on the load
RECORD_OVERRIDES = {"planner": {"lower": {"budget": "iterations"}}}


@dataclass(frozen=True)
class Input:
    """One recorded call of the lower level (``MPCC.solve``'s arguments)."""

    ego: EgoState
    path: ReferencePath
    obstacles: tuple[ObstacleTrack, ...]
    human: HumanInput
    weights: MPCCWeights | None
    limits: Limits | None
    auto_weights: MPCCWeights | None = None  # the automation level's (the planner's filter mode sets them)


def record(scenario: str, cycles: int | None, seed: int = 0) -> tuple[MPCCConfig, list[Input]]:
    """The lower level's inputs over one closed-loop episode of ``scenario`` (at most ``cycles``)."""
    from hmpc_env.controllers import make_controller
    from hmpc_env.runner import run_episode
    from hmpc_env.scenario_args import make_env

    env = make_env(scenario, RECORD_OVERRIDES, render=False)
    controller = make_controller("hmpc", env)
    mpcc: MPCC = controller.policy.planner.mpcc
    inputs: list[Input] = []
    solve = mpcc.solve

    def recording(ego, path, obstacles=(), human=None, weights=None, limits=None, budget_ms=None, auto_weights=None):
        inputs.append(Input(ego, path, tuple(obstacles), human or HumanInput(), weights, limits, auto_weights))
        return solve(ego, path, obstacles, human, weights, limits, budget_ms, auto_weights)

    mpcc.solve = recording  # type: ignore[method-assign]
    run_episode(env, controller, seed, max_steps=cycles)
    env.close()
    return mpcc.config, inputs


def recorded(scenarios: list[str], cycles: int | None, seed: int, cache: str | None
             ) -> tuple[MPCCConfig, dict[str, list[Input]]]:
    """The inputs of each scenario's episode, recorded now or read from ``cache`` (a pickle this
    function wrote for the same scenarios, cycles and seed: replays on exactly the same inputs)."""
    key = {"scenarios": list(scenarios), "cycles": cycles, "seed": seed, "format": 5}
    if cache and Path(cache).is_file():
        with open(cache, "rb") as f:
            saved = pickle.load(f)
        if saved["key"] == key:  # Input as plain tuples: the pickle loads whether this file is __main__ or not
            return saved["config"], {name: [Input(*t) for t in rows] for name, rows in saved["episodes"].items()}
    episodes, config = {}, None
    for name in scenarios:
        config, episodes[name] = record(name, cycles, seed)
    assert config is not None
    if cache:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        with open(cache, "wb") as f:
            plain = {name: [(i.ego, i.path, i.obstacles, i.human, i.weights, i.limits, i.auto_weights) for i in rows]
                     for name, rows in episodes.items()}
            pickle.dump({"key": key, "config": config, "episodes": plain}, f)
    return config, episodes


def linear_solver() -> str:
    """ma27 when this ipopt can load HSL, else mumps (the one ipopt always has)."""
    x = ca.SX.sym("x")
    try:
        probe = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2},
                          {"print_time": False, "error_on_fail": False,
                           "ipopt": {"print_level": 0, "sb": "yes", "linear_solver": "ma27"}})
        probe(x0=0)
        return "ma27" if probe.stats()["success"] else "mumps"
    except RuntimeError:
        return "mumps"


class PlainNLP(NLPSolver):
    """:class:`NLPSolver`'s nlpsol + ipopt (its generated C and cache) with the baseline's options:
    exact Hessian, tol 1e-6, primal-dual warm start, the adaptive barrier update."""

    LINEAR_SOLVER = "mumps"

    def _nlpsol_options(self) -> dict[str, Any]:
        return {"print_time": False, "error_on_fail": False, "calc_lam_p": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-6, "acceptable_tol": 1e-5, "acceptable_iter": 5,
                          "max_iter": 200, "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                          "warm_start_mult_bound_push": 1e-6, "mu_strategy": "adaptive", "mu_init": 1e-3,
                          "linear_solver": self.LINEAR_SOLVER}}


class PlainIpopt:
    """The fair plain baseline: the OCP of eq. (17) in nlpsol + ipopt, warm started by shifting.

    Per cycle: the obstacles, parameters and bounds of the MPCC's first solve (its own helpers:
    ``_select_obstacles``, ``_bounds``, ``_guess``; :func:`select_windows`, :func:`state_bounds`),
    the previous primal-dual solution shifted by one cycle, one ipopt solve; again (as the MPCC
    does) while a node left its reference window or the plan its speed envelope. No fallback."""

    def __init__(self, config: MPCCConfig, order: int = 3) -> None:
        self.config = replace(config, budget_ms=BUDGET_MS)
        self.options = SolverOptions(backend="ipopt", quick_flags=None)  # the compiled -O1 library
        self.order = order
        self.helper = MPCC(self.config)  # for the problem's data only, never solves
        self.solvers: dict[ProblemShape, NLPSolver] = {}

    def prepare(self) -> float:
        """Build (or load) every obstacle bucket's solver; seconds taken."""
        t0 = time.perf_counter()
        cfg = self.config
        PlainNLP.LINEAR_SOLVER = linear_solver()
        for n in sorted({cfg.slots(k) for k in range(cfg.n_obstacles + 1)}):
            shape = cfg.shape(self.order, n)
            self.solvers[shape] = PlainNLP(build_problem(shape), self.options)
        for s in self.solvers.values():
            s.wait()
        return time.perf_counter() - t0

    def reset(self) -> None:
        self.helper.reset()

    def solve(self, inp: Input) -> tuple[dict, float, float]:
        """(result, wall ms and CPU ms of the cycle: data, solves and checks)."""
        t0, c0 = time.perf_counter(), time.process_time()
        cfg = self.config
        w_ = self.helper._weights(inp.weights)
        limits = inp.limits or Limits()
        chosen = self.helper._select_obstacles(inp.obstacles)
        shape = cfg.shape(self.order, cfg.slots(len(chosen)))
        solver = self.solvers[shape]
        ocp = solver.ocp
        z0 = clip_initial_state(inp.ego.as_array(), cfg.vehicle)
        obs, active = obstacle_params(shape, chosen, cfg.ellipse_a_min, cfg.ellipse_b_min, cfg.ellipse_growth,
                                      cfg.ellipse_rate)
        w_t, w_h = stage_factors(shape.dts, w_.beta5, w_.beta6, cfg.decay_index)
        # the previous solution shifted by one cycle with its duals (the states rolled out again from
        # z_0: the ego frame moved), or the MPCC's cold guess: MPCC._guess, as the backends start
        z_guess, u_guess, lam_x, lam_g = self.helper._guess(shape, z0, inp.path)
        w0 = ocp.join(z_guess, u_guess)
        times = cfg.horizon.times
        solves = 0
        for _ in range(cfg.max_window_resolves + 1):
            z_guess, _ = ocp.split(w0)
            nodes = state_bounds(inp.path, cfg.vehicle, cfg.envelope, limits, times, float(z0[2]), z_guess[:, 5])
            bounds = self.helper._bounds(ocp, z0, active, nodes)
            windows, cover = select_windows(inp.path, z_guess[:, 5], shape.window, shape.order)
            p = pack_params(shape, inp.path, (inp.human.accel, inp.human.steer), w_.tracking_vector(), w_t, w_h,
                            (cfg.slack_l1, cfg.slack_l2), obs, windows)
            res = solver.solve(w0, p, *bounds, lam_x, lam_g)
            solves += 1
            if not res.success:
                break
            z, _ = ocp.split(res.w)
            covered = windows_cover(inp.path, z, cover, shape.vehicle if shape.body_corners else None)
            inside = envelope_violation(inp.path, cfg.vehicle, cfg.envelope, limits, z, float(z0[2]), times) \
                <= cfg.envelope.tol
            if covered and inside:
                break
            w0, lam_x, lam_g = res.w, res.lam_x, res.lam_g
        ms, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.process_time() - c0)
        z, u = ocp.split(res.w)
        ok = res.success and float(np.max(u[:, 2])) <= cfg.slack_tol
        self.helper._warm = _WarmStart(shape, z, u, res.lam_x, res.lam_g) if res.success else None
        command = Plan(times=times, z=z, u=u[:, :2]).command(cfg.cycle_dt) if ok else None
        return {"ok": ok, "status": res.status, "iterations": res.iterations, "solves": solves, "cost": res.cost,
                "command": command}, ms, cpu


def replay_backend(config: MPCCConfig, backend: str, episodes: dict[str, list[Input]]) -> tuple[dict, float]:
    """Per scenario, the per-cycle results of one project backend over the recorded inputs."""
    cfg = replace(config, budget="iterations", budget_ms=BUDGET_MS,
                  solver=replace(config.solver, backend=backend, quick_flags=None))
    mpcc = MPCC(cfg)
    t0 = time.perf_counter()
    mpcc.prepare(3)
    build_s = time.perf_counter() - t0
    out = {}
    for name, inputs in episodes.items():
        mpcc.reset()
        rows = []
        for inp in inputs:
            c0 = time.process_time()
            plan = mpcc.solve(inp.ego, inp.path, inp.obstacles, inp.human, inp.weights, inp.limits, BUDGET_MS,
                              inp.auto_weights)
            cpu = 1e3 * (time.process_time() - c0)
            first = PlanLevel.AUTO if mpcc._weights(inp.weights).human_free else PlanLevel.SHARED
            rows.append({"ms": plan.solve_ms, "cpu_ms": cpu, "level": str(PlanLevel(plan.status)), "first": PlanLevel(plan.status) is first,
                         "iterations": plan.iterations, "cost": plan.cost, "command": plan.command(cfg.cycle_dt)})
        out[name] = rows
    return out, build_s


def replay_baseline(config: MPCCConfig, episodes: dict[str, list[Input]]) -> tuple[dict, float]:
    base = PlainIpopt(config)
    build_s = base.prepare()
    out = {}
    for name, inputs in episodes.items():
        base.reset()
        rows = []
        for inp in inputs:
            res, ms, cpu = base.solve(inp)
            rows.append({**res, "ms": ms, "cpu_ms": cpu})
        out[name] = rows
    return out, build_s


def stats(ms: list[float]) -> dict:
    a = np.asarray(ms, dtype=float)
    return {"n": int(a.size), "median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def agreement(rows: list[dict], base: list[dict]) -> dict:
    """First command and relative cost against the baseline, on the cycles both solved at the first level."""
    d_acc, d_steer, d_cost = [], [], []
    for r, b in zip(rows, base, strict=True):
        if r["first"] and b["ok"]:
            d_acc.append(abs(r["command"][0] - b["command"][0]))
            d_steer.append(abs(r["command"][1] - b["command"][1]))
            d_cost.append((r["cost"] - b["cost"]) / max(abs(b["cost"]), 1.0))
    if not d_acc:
        return {"cycles": 0}
    q = {"cycles": len(d_acc)}
    for key, vals in (("accel_mps2", d_acc), ("steer_deg", np.degrees(d_steer)), ("cost_rel", d_cost)):
        v = np.asarray(vals)
        q[key] = {"median": float(np.median(np.abs(v))), "p90": float(np.percentile(np.abs(v), 90)),
                  "max": float(np.max(np.abs(v)))}
        if key == "cost_rel":
            q[key]["mean_signed"] = float(np.mean(v))  # > 0: the backend's solutions cost more
    return q


def summarise(per_backend: dict[str, dict], base_name: str) -> dict:
    """The table: per backend, pooled over the scenarios, with per-scenario medians."""
    base_rows = per_backend[base_name]
    base_median = stats([r["ms"] for rows in base_rows.values() for r in rows])["median"]
    base_cpu = float(np.median([r["cpu_ms"] for rows in base_rows.values() for r in rows]))
    table = {}
    for name, by_scenario in per_backend.items():
        rows = [r for rs in by_scenario.values() for r in rs]
        st = stats([r["ms"] for r in rows])
        cpu = float(np.median([r["cpu_ms"] for r in rows]))
        entry = {**st, "ratio_to_baseline": base_median / st["median"], "cpu_median": cpu,
                 "cpu_ratio_to_baseline": base_cpu / cpu,
                 "per_scenario_median": {s: float(np.median([r["ms"] for r in rs])) for s, rs in by_scenario.items()},
                 "iterations_mean": float(np.mean([r["iterations"] for r in rows]))}
        if "level" in rows[0]:
            levels: dict[str, int] = {}
            for r in rows:
                levels[r["level"]] = levels.get(r["level"], 0) + 1
            entry["levels"] = levels
            base_all = [b for s in by_scenario for b in base_rows[s]]
            entry["agreement"] = agreement(rows, base_all)
        else:
            entry["solved"] = int(sum(r["ok"] for r in rows))
        table[name] = entry
    return table


def markdown(table: dict) -> str:
    """The result as a Markdown table (the report includes it)."""
    head = ("| backend | cycles | median ms | p90 | p99 | max | baseline median / this | CPU median ms | "
            "baseline / this (CPU) | first-level cycles | "
            "vs baseline: d_accel m/s^2 (median / max) | d_steer deg (median / max) | cost rel. diff (median) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in table.items():
        a = r.get("agreement", {})
        if a.get("cycles"):
            agree = (f"{a['accel_mps2']['median']:.2g} / {a['accel_mps2']['max']:.2g} | "
                     f"{a['steer_deg']['median']:.2g} / {a['steer_deg']['max']:.2g} | {a['cost_rel']['median']:.2g}")
        else:
            agree = "(the reference) | | " if "solved" in r else "- | - | -"
        first = f"{r['solved']} solved" if "solved" in r else str(a.get("cycles", 0))
        lines.append(f"| {name} | {r['n']} | {r['median']:.2f} | {r['p90']:.2f} | {r['p99']:.2f} | {r['max']:.2f} | "
                     f"{r['ratio_to_baseline']:.1f}x | {r['cpu_median']:.2f} | {r['cpu_ratio_to_baseline']:.1f}x | {first} | {agree} |")
    return "\n".join(lines)


def plot(per_backend: dict[str, dict], path: Path) -> Path:
    """The cycles' solve times per backend as empirical distributions (log time axis)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.8))
    ax = fig.subplots()
    for name, by_scenario in per_backend.items():
        ms = np.sort([r["ms"] for rs in by_scenario.values() for r in rs])
        ax.step(ms, np.arange(1, ms.size + 1) / ms.size, where="post", label=f"{name} (median {np.median(ms):.1f} ms)")
    ax.set_xscale("log")
    ax.set_xlabel("solve time per cycle [ms]")
    ax.set_ylabel("share of cycles")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("lower level on the same recorded inputs", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["left-turn", "overtake"])
    ap.add_argument("--cycles", type=int, default=None, help="at most this many cycles per episode (default: whole)")
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--inputs", help="a pickle of the recorded inputs: read when it holds the same scenarios, cycles "
                                     "and seed, else recorded and written there")
    ap.add_argument("--json", default="out/benchmarks/lower_level.json")
    ap.add_argument("--plot", default="out/benchmarks/lower_level.png")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    config, episodes = recorded(args.scenarios, args.cycles, args.seed, args.inputs)
    record_s = time.perf_counter() - t0
    per_backend, build_s = {}, {}
    per_backend[BASELINE], build_s[BASELINE] = replay_baseline(config, episodes)
    for backend in args.backends.split(","):
        per_backend[backend], build_s[backend] = replay_backend(config, backend, episodes)
    table = summarise(per_backend, BASELINE)
    result = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "casadi": ca.__version__},
              "cycles": {s: len(v) for s, v in episodes.items()}, "record_s": record_s, "build_s": build_s,
              "budget_ms": BUDGET_MS, "table": table,
              "per_cycle": {b: {s: [{k: v for k, v in r.items() if k != "command"} for r in rs] for s, rs in d.items()}
                            for b, d in per_backend.items()}}
    print(f"lower level on the recorded inputs of {', '.join(f'{s} ({n} cycles)' for s, n in result['cycles'].items())}; "
          "solve time per cycle [ms]")
    print(markdown(table))
    print("build [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in build_s.items()))
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, default=str))
    plot(per_backend, Path(args.plot))
    print(f"wrote {out} and {args.plot}")
    return result


if __name__ == "__main__":
    main()
