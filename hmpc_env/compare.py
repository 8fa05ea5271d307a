"""``hmpc compare SCENARIO``: the same seeds driven by a scripted and a learned human, alone and
under each way of sharing control (issue 12), on the sweep engine (:mod:`hmpc_env.sweep`: the
same task runner, backends, resumable store and 95 % t-intervals).

    hmpc compare left-turn --human-model out/lt.zip --under-model out/lt-under.zip --episodes 8 --out out/cmp

The arms (skipped when their driver is not given):

============================  =======================  ===========================================
arm                           driver                   controller
============================  =======================  ===========================================
``scripted``                  the scripted human       none: the human alone
``scripted+hmpc``             the scripted human       shared control (the paper's planner)
``learned``                   ``--human-model``        none
``learned+hmpc``              ``--human-model``        shared control
``learned-under-hmpc+hmpc``   ``--under-model``        shared control (the driver trained under it)
``learned+blend``             ``--human-model``        linear blending u = l u_h + (1 - l) u_auto
``learned+filter``            ``--human-model``        minimal-intervention MPC safety filter
``auto``                      ``--human-model``        full automation (the human is ignored)
============================  =======================  ===========================================

Without ``--human-model`` the blend, filter and auto arms take the scripted human.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from hmpc_env.errors import ConfigError

# column -> (heading, how to read it); "rate" columns are booleans averaged over seeds
COLUMNS = {
    "success": ("success", "rate"),
    "collided": ("collision", "rate"),
    "offroad": ("off-road", "rate"),
    "mean_speed_mps": ("v mean [m/s]", "mean"),
    "time_to_goal_s": ("t goal [s]", "mean"),
    "intervention_steer_mean_deg": ("d steer [deg]", "mean"),
    "intervention_accel_mean": ("d accel [m/s2]", "mean"),
    "jerk_rms": ("jerk rms [m/s3]", "mean"),
    "max_lat_acc_mps2": ("lat acc max [m/s2]", "mean"),
    "cycle_ms_p50": ("cycle p50 [ms]", "mean"),
}


@dataclass(frozen=True)
class Arm:
    name: str
    human: str | None  # None: the scenario's own (scripted) driver
    controller: str


def arms(scripted: str | None, model: str | None, under: str | None) -> list[Arm]:
    """The arms of the comparison, in the order of the module's table."""
    learned = f"model:{model}" if model else None
    out = [Arm("scripted", scripted, "human"), Arm("scripted+hmpc", scripted, "hmpc")]
    if learned:
        out += [Arm("learned", learned, "human"), Arm("learned+hmpc", learned, "hmpc")]
    if under:
        out.append(Arm("learned-under-hmpc+hmpc", f"model:{under}", "hmpc"))
    other = learned or scripted
    prefix = "learned" if learned else "scripted"
    out += [Arm(f"{prefix}+blend", other, "blend"), Arm(f"{prefix}+filter", other, "filter"), Arm("auto", other, "auto")]
    return out


def compare_tasks(scenario: str, arm_list: list[Arm], seeds: list[int], fixed: dict) -> list[dict]:
    """The sweep engine's tasks: one per arm and seed, the arm's index as the task's point."""
    from hmpc_env.sweep.spec import Point
    from hmpc_env.sweep.tasks import make_tasks

    tasks = []
    for k, arm in enumerate(arm_list):
        for task in make_tasks([scenario], [arm.human], arm.controller, [Point(index=k)], seeds, fixed):
            tasks.append({**task, "point_label": arm.name})
    return tasks


def with_success(row: dict) -> dict:
    """``success``: arrived without a collision or leaving the road (nan for an episode that raised)."""
    if row.get("error"):
        return {**row, "success": math.nan}
    ok = bool(row.get("arrived")) and not row.get("collided") and not row.get("offroad")
    return {**row, "success": float(ok)}


def summarize(rows: list[dict], arm_list: list[Arm]) -> list[dict]:
    """Per arm: episodes, errors, and (mean, 95 % half-width) of every column."""
    from hmpc_env.sweep.summary import mean_ci

    out = []
    for k, arm in enumerate(arm_list):
        rs = [with_success(r) for r in rows if r["point"] == k]
        ok = [r for r in rs if not r.get("error")]
        entry: dict = {"arm": arm.name, "human": arm.human or "(scenario's)", "controller": arm.controller,
                       "episodes": len(rs), "errors": len(rs) - len(ok)}
        for col in COLUMNS:
            vals = [r.get(col) for r in ok]
            entry[col] = mean_ci([float(v) for v in vals if v is not None])
        out.append(entry)
    return out


def _cell(mean: float, half: float, kind: str) -> str:
    if not math.isfinite(mean):
        return "-"
    if abs(mean) < 5e-4:
        mean = 0.0  # solver round-off (1e-20 deg of intervention) reads as none
    text = f"{100 * mean:.0f} %" if kind == "rate" else f"{mean:.3g}"
    if math.isfinite(half):
        text += f" ± {100 * half:.0f}" if kind == "rate" else f" ± {half:.2g}"
    return text


def print_comparison(summary: list[dict], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console() if sys.stdout.isatty() else Console(width=220)
    table = Table(title=title)
    for head in ("arm", "eps", "err", *(h for h, _ in COLUMNS.values())):
        table.add_column(head, justify="left" if head == "arm" else "right")
    for s in summary:
        table.add_row(s["arm"], str(s["episodes"]), str(s["errors"]),
                      *(_cell(s[c][0], s[c][1], kind) for c, (_, kind) in COLUMNS.items()))
    console.print(table)


def plot_comparison(summary: list[dict], path: str | Path, title: str) -> Path:
    """Bars of the main columns per arm with their 95 % intervals (no pyplot state)."""
    import numpy as np
    from matplotlib.figure import Figure

    cols = ["success", "collided", "offroad", "intervention_steer_mean_deg", "intervention_accel_mean",
            "mean_speed_mps", "jerk_rms", "cycle_ms_p50"]
    fig = Figure(figsize=(14, 7), layout="constrained")
    axes = fig.subplots(2, 4).ravel()
    names = [s["arm"] for s in summary]
    y = np.arange(len(names))
    colours = ["0.55" if s["controller"] == "human" else "tab:blue" if s["controller"] == "hmpc" else "tab:green"
               for s in summary]
    for ax, col in zip(axes, cols):
        mean = np.array([s[col][0] for s in summary], dtype=float)
        half = np.array([s[col][1] for s in summary], dtype=float)
        scale = 100.0 if COLUMNS[col][1] == "rate" else 1.0
        ax.barh(y, np.nan_to_num(mean * scale), xerr=np.nan_to_num(half * scale), color=colours, capsize=3)
        ax.set_yticks(y, names if ax in (axes[0], axes[4]) else [""] * len(names))
        ax.invert_yaxis()
        ax.set_title(COLUMNS[col][0] + (" [%]" if scale == 100.0 else ""), fontsize=10)
        if scale == 100.0:
            ax.set_xlim(0.0, 105.0)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"{title} (mean and 95 % t-interval over seeds; grey: human alone, blue: shared control)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _model(spec: str | None, flag: str) -> str | None:
    """A learned driver's path (or the name of a shipped one, ``shared-control``), checked now."""
    if spec is None:
        return None
    from hmpc_env.humans.learned import check_spec

    try:
        check_spec(spec)
    except ConfigError as err:
        raise ConfigError(f"{flag} {spec}: {err} (train one with `hmpc train-human`)") from None
    return spec


def cmd_compare(args) -> int:
    from hmpc_env.provenance import package_version
    from hmpc_env.scenario_args import resolve_scenario
    from hmpc_env.sweep.cli import run_settings
    from hmpc_env.sweep.run import run_all
    from hmpc_env.sweep.spec import Point, validate
    from hmpc_env.sweep.store import Store

    scenario = resolve_scenario(args.scenario)
    args.scenarios = [scenario]
    _, humans, seeds, fixed, labels = run_settings(args)
    if len(humans) > 1:
        raise ConfigError(f"--human {','.join(map(str, humans))}: compare takes one scripted human")
    arm_list = arms(humans[0], _model(args.human_model, "--human-model"), _model(args.under_model, "--under-model"))
    validate([scenario], list(dict.fromkeys(a.human for a in arm_list)), [Point(index=0)], fixed, labels)
    out = Path(args.out or f"out/compare-{Path(scenario).stem}")
    spec = {"compare": [a.__dict__ for a in arm_list], "scenarios": [scenario], "episodes": args.episodes,
            "seed": args.seed, "swept": [], "set": args.set, "budget": args.budget, "version": package_version(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    store = Store(out, spec)
    tasks = compare_tasks(scenario, arm_list, seeds, fixed)
    rows = run_all(tasks, args, store, label=f"compare {Path(scenario).stem}")
    if rows is None:
        return 130
    summary = summarize(rows, arm_list)
    title = f"{Path(scenario).stem}: {args.episodes} seeds from {args.seed}"
    print_comparison(summary, title)
    for r in [r for r in rows if r.get("error")][:5]:
        print(f"error: {r['point_label']} seed={r['seed']}: {r['error']}", file=sys.stderr)
    figure = plot_comparison(summary, out / "compare.png", title)
    print(f"wrote {len(rows)} rows to {out}/rows (Parquet) and {out}/rows.csv, and {figure}")
    return 0


def register(sub) -> None:
    from hmpc_env.sweep.cli import add_run_arguments

    p = sub.add_parser("compare", help="a scripted and a learned human, alone and under each kind of shared control",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="a scenario name, gym id or YAML path")
    p.add_argument("--human-model", metavar="PATH", help="a learned human driver (hmpc train-human), or the name of "
                                                         "one shipped with hmpc (shared-control)")
    p.add_argument("--under-model", metavar="PATH",
                   help="a learned human trained under shared control (hmpc train-human --under hmpc)")
    add_run_arguments(p)
    p.set_defaults(controller="hmpc")  # add_run_arguments' --controller is not used: every arm names its own
    p.add_argument("--out", metavar="DIR", help="the comparison's folder (default out/compare-SCENARIO); resumable")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)
