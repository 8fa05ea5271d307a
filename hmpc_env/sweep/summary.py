"""The sweep's summary: per scenario, human and point, the mean and the 95 % Student-t interval
over the seeds (mean +/- t_{0.975, n-1} s / sqrt(n)) of the main metrics, and the counts of
collisions, off-road episodes and errors."""
from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

MAIN_METRICS = {"intervention_steer_mean_deg": "d_steer", "intervention_accel_mean": "d_acc",
                "min_boundary_margin_m": "margin_m", "min_clearance_m": "clear_m", "mean_speed_mps": "v_mean",
                "jerk_rms": "jerk", "fallback_share": "fb_share", "cycle_ms_p50": "ms_p50"}


def mean_ci(values) -> tuple[float, float]:
    """(mean, half-width of the 95 % t-interval); the half-width is nan for fewer than 2 values."""
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    if v.size < 2:
        return float(v.mean()), math.nan
    half = float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return float(v.mean()), half


def summarize_rows(rows: list[dict]) -> list[dict]:
    """One dict per (scenario, human, point), in point order."""
    groups: dict = defaultdict(list)
    for r in rows:
        groups[(r["scenario"], r["human"], r["point"])].append(r)
    out = []
    for (scenario, human, point), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], str(kv[0][1]), kv[0][2])):
        ok = [r for r in rs if r.get("error") is None]
        entry = {"scenario": scenario, "human": human, "point": point, "point_label": rs[0]["point_label"],
                 "episodes": len(rs), "errors": len(rs) - len(ok),
                 "collisions": sum(bool(r.get("collided")) for r in ok),
                 "offroad": sum(bool(r.get("offroad")) for r in ok)}
        for key in MAIN_METRICS:
            entry[key] = mean_ci(r.get(key) for r in ok)
        out.append(entry)
    return out


def _cell(mean: float, half: float) -> str:
    if not math.isfinite(mean):
        return "-"
    return f"{mean:.3g}" if not math.isfinite(half) else f"{mean:.3g} ± {half:.2g}"


def print_summary(summary: list[dict], console=None) -> None:
    """A rich table per scenario and human: a row per point."""
    from rich.console import Console
    from rich.table import Table

    if console is None:
        console = Console()
        if not console.is_terminal:  # a file or a pipe: wide enough for every column
            console = Console(width=200)
    groups: dict = defaultdict(list)
    for s in summary:
        groups[(s["scenario"], s["human"])].append(s)
    for (scenario, human), entries in groups.items():
        table = Table(title=f"{scenario}, human {human}: mean ± 95 % t-interval over seeds")
        for head in ("point", "eps", "coll", "off", "err", *MAIN_METRICS.values()):
            table.add_column(head, justify="left" if head == "point" else "right")
        for s in entries:
            table.add_row(s["point_label"], str(s["episodes"]), str(s["collisions"]), str(s["offroad"]),
                          str(s["errors"]), *(_cell(*s[k]) for k in MAIN_METRICS))
        console.print(table)
