"""Timing of one upper-level plan (paper Sec. 3.1) and of each stage; a fit-form study.

    python benchmarks/upper_level.py [--reps 500] [--out out/upper_level.json]

Case: a curved three-lane road (3.75 m lanes, gentle bends and a 25 m radius turn), the ego
in the middle lane at 13 m/s (so Q = 10), four surrounding vehicles placed at random per input
(20 inputs, cycled). Prints median / p99 / max of the whole plan and of each stage, and the
fit error of several piecewise-polynomial forms (Remark 3.3's single 8th-order polynomial
against C^{k-1} splines), then writes everything as JSON.

The RoadViews come from tests/roadviews.py (synthetic, real geometry) until the road builders
of the foundation issue are on main.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import pathlib
import platform
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from roadviews import lane_point, left_turn_view, multilane_view

from planners.types import EgoState, ObstacleTrack, PlanningInput, ReferencePath
from planners.upper.fit import fit_breaks, fit_operator, fit_piecewise
from planners.upper.planner import UpperConfig, plan_upper

STAGES = ("lattice", "spirals", "costs", "search", "fit", "total")


def curved(s):
    return 0.015 * np.sin(s / 12.0) + np.where((s > 70.0) & (s < 100.0), 0.04, 0.0)


def make_inputs(n: int, seed: int) -> list[PlanningInput]:
    rng = np.random.default_rng(seed)
    view = multilane_view(curved, n_lanes=3, ego_lane=1, width=3.75, speed_limit=16.0, length=160.0)
    out = []
    for _ in range(n):
        obs = []
        for i in range(4):
            lane, st = int(rng.integers(0, 3)), float(rng.uniform(15.0, 90.0))
            x, y = lane_point(view, lane, st)
            v = float(rng.choice([0.0, 0.0, 8.0]))
            states = np.tile([x, y, 0.0, v], (31, 1))
            states[:, 0] += v * np.linspace(0.0, 5.0, 31)
            obs.append(ObstacleTrack(ident=i, length=4.7, width=1.8, states=states))
        out.append(PlanningInput(ego=EgoState(v=13.0, delta=float(rng.uniform(-0.02, 0.02))),
                                 road=view, obstacles=tuple(obs)))
    return out


def time_plans(inputs: list[PlanningInput], cfg: UpperConfig, reps: int) -> dict:
    for inp in inputs[:5]:
        plan_upper(inp, cfg)  # warm caches (fit operator)
    gc.collect()
    wall, stages, q, n_spirals = [], {k: [] for k in STAGES}, set(), []
    for r in range(reps):
        inp = inputs[r % len(inputs)]
        t = time.perf_counter()
        plan = plan_upper(inp, cfg)
        wall.append((time.perf_counter() - t) * 1e3)
        for k in STAGES:
            stages[k].append(plan.timings_ms[k])
        q.add(plan.lattice.rows)
        n_spirals.append(len(plan.spirals.sf))

    def stats(v):
        v = np.asarray(v)
        return {"median": float(np.median(v)), "p99": float(np.percentile(v, 99)), "max": float(v.max())}

    return {"wall_ms": stats(wall), "stages_ms": {k: stats(v) for k, v in stages.items()},
            "Q": sorted(q), "spirals_per_plan": float(np.mean(n_spirals))}


def fit_study(cases: dict[str, PlanningInput], cfg: UpperConfig) -> list[dict]:
    """Max position / heading error of fit forms against the composed spiral path."""
    forms = [(1, 8, 0.0), (4, 8, 0.0), (8, 5, 0.0), (16, 5, 0.0), (24, 3, 0.0), (24, 5, 0.0),
             (24, 3, cfg.fit_first_piece), (16, 3, cfg.fit_first_piece)]
    rows = []
    for name, inp in cases.items():
        plan = plan_upper(inp, cfg)
        d, s0, s1 = plan.dense, float(plan.path.breaks[0]), float(plan.path.breaks[-1])
        s = np.linspace(s0, s1, 4000)
        x, y, h = d.resample(s)
        for pieces, order, first in forms:
            br = fit_breaks(s0, s1, pieces, first)
            per = max(cfg.fit_per_piece, int(np.ceil(2 * (pieces + order) / pieces)) + 1, 200 // pieces)
            ss = fit_operator(br, order, per)[0]
            xs, ys, hs = d.resample(ss)
            c, _ = fit_piecewise(br, np.stack([xs, ys, hs, hs, hs], axis=1), order, per)
            e = ReferencePath(br, c, 0.0).evaluate(s)
            rows.append({"case": name, "pieces": pieces, "order": order, "first_piece_m": first,
                         "coeffs_per_row": pieces * (order + 1),
                         "max_pos_err_m": float(np.max(np.hypot(e[0] - x, e[1] - y))),
                         "max_heading_err_rad": float(np.max(np.abs(e[2] - h)))})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "upper_level.json")
    args = ap.parse_args(argv)
    cfg = UpperConfig()
    inputs = make_inputs(20, args.seed)
    res = time_plans(inputs, cfg, args.reps)

    print(f"upper level, Q={res['Q']}, 3 lanes, 4 vehicles, {res['spirals_per_plan']:.0f} spirals/plan, "
          f"{args.reps} plans")
    print(f"{'stage':<10}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}")
    for k in STAGES:
        st = res["stages_ms"][k]
        print(f"{k:<10}{st['median']:>11.3f}{st['p99']:>9.3f}{st['max']:>9.3f}")
    w = res["wall_ms"]
    print(f"{'wall':<10}{w['median']:>11.3f}{w['p99']:>9.3f}{w['max']:>9.3f}")

    view2 = multilane_view(curved, n_lanes=2, ego_lane=0)
    cases = {
        "three-lane, 13 m/s": inputs[0],
        "overtake, 6 m/s": PlanningInput(ego=EgoState(v=6.0), road=view2, obstacles=(
            ObstacleTrack(0, 4.7, 1.8, np.tile([*lane_point(view2, 0, 25.0), 0.0, 0.0], (31, 1))),)),
        "left turn, 5 m/s": PlanningInput(ego=EgoState(v=5.0), road=left_turn_view()),
    }
    study = fit_study(cases, cfg)
    print(f"\nfit forms over the whole path (-{cfg.back_length:g} m to v_max * 5 s + margin)")
    print(f"{'case':<20}{'pieces':>7}{'order':>6}{'breaks':>10}{'pos err cm':>12}{'heading err deg':>17}")
    for r in study:
        kind = "uniform" if r["first_piece_m"] == 0 else f"geo {r['first_piece_m']:g}m"
        print(f"{r['case']:<20}{r['pieces']:>7}{r['order']:>6}{kind:>10}{100 * r['max_pos_err_m']:>12.2f}"
              f"{np.degrees(r['max_heading_err_rad']):>17.2f}")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
            "cpus": os.cpu_count(), "loadavg": os.getloadavg(), "reps": args.reps,
            "config": {"fit_pieces": cfg.fit_pieces, "fit_order": cfg.fit_order,
                       "fit_first_piece": cfg.fit_first_piece, "w": cfg.w}}
    args.out.write_text(json.dumps({"meta": meta, "timing": res, "fit_study": study}, indent=2))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
