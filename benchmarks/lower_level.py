"""Timing of one lower-level MPCC solve per backend over a closed-loop Scenario II run.

The loop is the real ``HMPCLeftTurn-v0`` env by default (``--loop synthetic``: the planner-land
left turn of benchmarks/scenario_left_turn.py, without yielding).

    python benchmarks/lower_level.py [--cycles 150] [--json out/benchmarks/lower_level.json]

Each backend of :class:`planners.lower.mpcc.MPCC` drives its own closed loop of the left turn
(benchmarks/scenario_left_turn.py).  Beside it, a plain ``casadi.Opti`` + ipopt formulation of
the same problem (same model, costs, constraints and slack, written the way a user would write
it first: one MX graph, exact Hessian, default ipopt options, warm started from its previous
solution) solves, in shadow, the very inputs of the SQP loop.  The table gives median, p99 and
max solve times, the plain formulation's median over each backend's (the speed-up) and what
happened in each loop.  Build and compile times are measured separately and not in the table.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from scenario_left_turn import CycleInput, EnvLeftTurnLoop, LeftTurnLoop

from planners.lower import terms
from planners.lower.model import rk4_step, yaw_rate
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights
from planners.lower.problem import obstacle_params, stage_factors
from planners.lower.solvers import SolverOptions
from planners.lower.terms import circle_layout
from planners.types import PathStatus, Plan
from planners.upper.planner import UpperConfig


class PlainOpti:
    """Eq. (17) as a first ``casadi.Opti`` formulation: the baseline of the speed-up."""

    def __init__(self, config: MPCCConfig, pieces: int, order: int, n_obstacles: int = 1) -> None:
        self.config = config
        veh, dts = config.vehicle, config.horizon.dts
        m = len(dts)
        opti = ca.Opti()
        Z, U, S = opti.variable(6, m + 1), opti.variable(2, m), opti.variable(1, m)
        z0, hum, v_ref = opti.parameter(6), opti.parameter(2), opti.parameter()
        w_t, w_h = opti.parameter(m + 1), opti.parameter(m + 1)
        beta = opti.parameter(7)
        breaks, coeffs = opti.parameter(pieces + 1), opti.parameter(5 * pieces * (order + 1))
        obs = opti.parameter(5, n_obstacles * m)
        offsets, radius = circle_layout(veh, config.n_circles)
        b1, b21, b22, b23, b3, b41, b42 = (beta[i] for i in range(7))

        rows = terms.window_rows(ca.vertcat(breaks, coeffs), pieces, order)  # the whole path, one window

        cost = 0
        opti.subject_to(Z[:, 0] == z0)
        for k in range(m + 1):
            z = Z[:, k]
            c = terms.contouring(z, rows)
            track = b1 * c["e_c"] ** 2 + b23 * yaw_rate(z[2], z[4], veh) ** 2 + b3 * (z[2] - v_ref) ** 2
            if k == m:
                cost += w_t[k] * track
                break
            u = U[:, k]
            cost += w_t[k] * (track + b21 * u[1] ** 2 + b22 * u[0] ** 2)
            cost += w_h[k] * (b41 * (u[1] - hum[0]) ** 2 + b42 * (z[4] - hum[1]) ** 2)
            cost += config.slack_l1 * S[k] + config.slack_l2 * S[k] ** 2
            opti.subject_to(Z[:, k + 1] == rk4_step(z, u, dts[k], veh))
            opti.subject_to(opti.bounded(-veh.steer_rate_max, u[0], veh.steer_rate_max))
            opti.subject_to(opti.bounded(veh.accel_min, u[1], veh.accel_max))
            opti.subject_to(S[k] >= 0)
            zn = Z[:, k + 1]
            opti.subject_to(opti.bounded(0, zn[2], veh.speed_max))
            opti.subject_to(opti.bounded(-veh.steer_max, zn[4], veh.steer_max))
            opti.subject_to(opti.bounded(-veh.lat_max, zn[2] * yaw_rate(zn[2], zn[4], veh), veh.lat_max))
            cn = terms.contouring(zn, rows, veh, config.abs_smoothing)
            mb = config.boundary_margin
            for t in terms.boundary_terms(cn, mb):
                opti.subject_to(t + S[k] >= 0)
            if config.body_corners:
                for t in terms.corner_terms(zn, rows, cn, veh):
                    opti.subject_to(t - mb + S[k] >= 0)
            for i in range(n_obstacles):
                for t in terms.collision_terms(zn, obs[:, i * m + k], offsets, radius):
                    opti.subject_to(t + S[k] >= 0)
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
        self.opti, self.Z, self.U, self.S = opti, Z, U, S
        self.par = dict(z0=z0, hum=hum, v_ref=v_ref, w_t=w_t, w_h=w_h, beta=beta, breaks=breaks, coeffs=coeffs, obs=obs)
        self.n_obstacles, self.prev = n_obstacles, None

    def solve(self, ci: CycleInput, weights: MPCCWeights) -> tuple[Plan, float]:
        cfg, o = self.config, self.opti
        from planners.lower.problem import ProblemShape

        shape = ProblemShape(tuple(cfg.horizon.dts), self.n_obstacles, 1, 3, cfg.vehicle)
        data, _ = obstacle_params(shape, ci.obstacles, None, None)
        w_t, w_h = stage_factors(cfg.horizon.dts, weights.beta5, weights.beta6, cfg.decay_index)
        values = dict(
            z0=ci.ego.as_array(), hum=[ci.human.accel, ci.human.steer], v_ref=ci.path.v_ref, w_t=w_t, w_h=w_h,
            beta=weights.tracking_vector(), breaks=ci.path.breaks, coeffs=np.asarray(ci.path.coeffs).ravel(),
            obs=np.transpose(data, (2, 0, 1)).reshape(5, -1),
        )
        for key, val in values.items():
            o.set_value(self.par[key], val)
        if self.prev is not None:
            o.set_initial(self.Z, self.prev[0])
            o.set_initial(self.U, self.prev[1])
        t0 = time.perf_counter()
        try:
            sol = o.solve()
            status = "ok"
            z, u = sol.value(self.Z), sol.value(self.U)
        except RuntimeError:
            status = "failed"
            z, u = o.debug.value(self.Z), o.debug.value(self.U)
        ms = (time.perf_counter() - t0) * 1e3
        self.prev = (z, u)
        return Plan(times=cfg.horizon.times, z=np.asarray(z).T, u=np.asarray(u).T, status=status), ms


def make_loop(kind: str, config: MPCCConfig):
    if kind == "env":
        return EnvLeftTurnLoop(horizon=config.horizon, vehicle=config.vehicle)
    return LeftTurnLoop(horizon=config.horizon, vehicle=config.vehicle)


def run_loop(planner: MPCC, cycles: int, shadow: PlainOpti | None = None, kind: str = "env") -> dict:
    """One closed loop driven by ``planner``; ``shadow`` then solves the recorded inputs.

    The shadow runs after the loop, not interleaved with it, so that its large ipopt solves
    do not evict the fast backend's working set from the caches between two cycles."""
    loop = make_loop(kind, planner.config)
    ci = loop.reset()
    ms, iters, status, clear, margin, inputs, commands = [], [], {}, [], [], [], []
    for _ in range(cycles):
        plan = planner.solve(ci.ego, ci.path, ci.obstacles, ci.human)
        ms.append(plan.solve_ms)
        iters.append(plan.iterations)
        status[plan.status] = status.get(plan.status, 0) + 1
        inputs.append(ci)
        commands.append(plan.command() if plan.ok else None)
        ci, done = loop.step(*plan.command())
        clear.append(loop.clearance())
        margin.append(loop.boundary_margin())
        if done:
            break
    out = {
        "solve_ms": ms,
        "iterations": iters,
        "status": status,
        "min_body_gap_m": float(min(clear)),
        "min_lane_margin_m": float(min(margin)),
        "final_time_s": ci.time,
        "final_speed_mps": ci.ego.v,
    }
    if shadow is not None:
        shadow.solve(inputs[0], planner.config.weights)  # ipopt builds on its first solve: not timed
        shadow.prev = None
        plain_ms, diff = [], []
        for ci, cmd in zip(inputs, commands, strict=True):
            ref, t = shadow.solve(ci, planner.config.weights)
            plain_ms.append(t)
            if ref.status is PathStatus.OK and cmd is not None:
                diff.append(np.abs(np.subtract(ref.command(), cmd)))
        d = np.array(diff) if diff else np.zeros((1, 2))
        out["plain_ms"] = plain_ms
        out["plain_vs_sqp_command_diff_median"] = {"accel": float(np.median(d[:, 0])), "steer": float(np.median(d[:, 1]))}
    return out


def human_alone(cycles: int, config: MPCCConfig, kind: str = "env") -> dict:
    """The same loop driven by the human's input alone."""
    loop = make_loop(kind, config)
    ci, gaps = loop.reset(), []
    for _ in range(cycles):
        ci, done = loop.step(ci.human.accel, ci.human.steer)
        gaps.append(loop.clearance())
        if done:
            break
    return {"min_body_gap_m": float(min(gaps)), "at_s": float(config.horizon.dts[0] * (1 + int(np.argmin(gaps))))}


def stats(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": int(a.size)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=300, help="closed-loop cycles of 0.1 s at most (default 300)")
    ap.add_argument("--backends", default="sqp,rti,ipopt")
    ap.add_argument("--no-plain", action="store_true", help="skip the plain Opti baseline")
    ap.add_argument("--json", default="out/benchmarks/lower_level.json")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="SolverOptions field for every backend, e.g. qp_mode=speed")
    ap.add_argument("--loop", choices=("env", "synthetic"), default="env",
                    help="the real HMPCLeftTurn-v0 env (default) or the planner-land left turn")
    ap.add_argument("--mpcc", action="append", default=[], metavar="FIELD=VALUE",
                    help="MPCCConfig field, e.g. boundary_margin=0 or body_corners=false")
    args = ap.parse_args(argv)
    mpcc_fields = {}
    for item in args.mpcc:
        key, _, raw = item.partition("=")
        default = getattr(MPCCConfig(), key)
        mpcc_fields[key] = raw.lower() in ("1", "true", "yes") if isinstance(default, bool) else type(default)(raw)
    overrides = {}
    for item in args.set:
        key, _, raw = item.partition("=")
        default = getattr(SolverOptions(), key)
        overrides[key] = type(default)(raw) if default is not None else float(raw)

    results: dict = {
        "machine": {"cpus": os.cpu_count(), "casadi": ca.__version__},
        "solver_overrides": overrides,
        "mpcc_fields": mpcc_fields,
        "backends": {},
        "build_s": {},
    }
    plain_loop = None
    for backend in args.backends.split(","):
        cfg = MPCCConfig(solver=SolverOptions(backend=backend, **overrides), **mpcc_fields)
        planner = MPCC(cfg)
        t0 = time.perf_counter()
        built = planner.prepare(3)  # every obstacle bucket, cubic pieces
        results["build_s"][backend] = {"seconds": time.perf_counter() - t0, "compiled": all(b.compiled for b in built)}
        shadow = None
        if backend == "sqp" and not args.no_plain:
            t0 = time.perf_counter()
            pieces = UpperConfig().fit_pieces if args.loop == "env" else 8
            shadow = PlainOpti(cfg, pieces=pieces, order=3, n_obstacles=2)
            results["build_s"]["plain_opti"] = {"seconds": time.perf_counter() - t0, "compiled": False}
        res = run_loop(planner, args.cycles, shadow, args.loop)
        if shadow is not None:
            plain_loop = res.pop("plain_ms")
            results["plain_vs_sqp_command_diff_median"] = res.pop("plain_vs_sqp_command_diff_median")
        results["backends"][backend] = {**stats(res["solve_ms"]), **{k: v for k, v in res.items() if k != "solve_ms"}}
        results["backends"][backend]["solve_ms"] = res["solve_ms"]
    if plain_loop is not None:
        results["backends"]["plain_opti_ipopt"] = {**stats(plain_loop), "solve_ms": plain_loop}

    results["human_alone"] = human_alone(args.cycles, MPCCConfig(), args.loop)
    plain_median = results["backends"].get("plain_opti_ipopt", {}).get("median", math.nan)
    print(f"Scenario II closed loop, {args.cycles} cycles of 0.1 s; one MPCC solve per cycle [ms]")
    print(f"{'backend':<18}{'median':>8}{'p99':>8}{'max':>8}{'speed-up':>10}{'iters':>7}  loop")
    for name, r in results["backends"].items():
        ratio = plain_median / r["median"]
        r["speedup_vs_plain"] = ratio
        its = np.mean(r["iterations"]) if "iterations" in r else float("nan")
        loop = ""
        if "status" in r:
            loop = f"{r['status']} min body gap {r['min_body_gap_m']:.2f} m, lane margin {r['min_lane_margin_m']:.2f} m"
        print(f"{name:<18}{r['median']:8.2f}{r['p99']:8.2f}{r['max']:8.2f}{ratio:9.1f}x{its:7.2f}  {loop}")
    h = results["human_alone"]
    print(f"the human alone: min body gap {h['min_body_gap_m']:.2f} m at t = {h['at_s']:.1f} s")
    print("build [s]: " + ", ".join(f"{k} {v['seconds']:.2f}{' (C)' if v['compiled'] else ''}" for k, v in results["build_s"].items()))
    if "plain_vs_sqp_command_diff_median" in results:
        d = results["plain_vs_sqp_command_diff_median"]
        print(f"plain vs sqp first command, median |diff|: accel {d['accel']:.3f} m/s^2, steer {d['steer']:.4f} rad")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
