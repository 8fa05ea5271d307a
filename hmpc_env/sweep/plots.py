"""Figures of a finished (or partly finished) sweep folder: ``hmpc plot-sweep DIR``.

A sweep folder holds ``sweep.json`` (the spec: ``swept`` dotted keys, ``scenarios``, ``humans``,
``controller``), ``rows/`` (a Parquet dataset, one row per episode) and ``rows.csv`` beside it.
Each row has ``point`` / ``point_label`` (the grid point), ``scenario``, ``human``, ``seed``,
``error`` (null when the episode finished), a column per swept key and the per-episode metrics
of :func:`hmpc_env.metrics.summarize`.

:func:`plot_sweep` writes three figures, each faceted per scenario x human:

1. a metric (mean over seeds) over two swept keys as an annotated heatmap (a line plot when one
   key is swept; with more, the two keys with the largest effect, the others averaged); grid
   points where an episode collided or left the road are marked;
2. the steering intervention against the minimum safety margin (the smaller of clearance and
   boundary margin) per grid point with 95 % t-intervals over seeds, the Pareto front (less
   intervention, more margin) drawn and labelled;
3. the cycle time per grid point (p50: median over episodes; p99 and max: worst episode).

Figures are matplotlib ``Figure`` objects on the Agg canvas, as in :mod:`hmpc_env.plots`: no
pyplot state and no ``MPLBACKEND`` set here.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hmpc_env.errors import ConfigError

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn: `hmpc --help` stays fast
    from matplotlib.figure import Figure

DEFAULT_METRIC = "intervention_steer_mean_deg"
INTERVENTION = "intervention_steer_mean_deg"
MARGINS = ("min_clearance_m", "min_boundary_margin_m")
MAX_LEVELS = 10  # a swept key with more distinct values (a random search) is binned into BINS bins
BINS = 6
# columns of a row that are bookkeeping, not metrics
META = ("task_id", "point", "point_label", "scenario", "human", "controller", "seed", "version", "error",
        "elapsed_s", "cpu_s", "config")


@dataclass
class Sweep:
    """A sweep folder read into numpy columns (finished rows only; ``errors`` counts the others)."""

    folder: Path
    spec: dict
    swept: list[str]
    columns: dict[str, np.ndarray]
    errors: int

    @property
    def n(self) -> int:
        return len(self.columns["point"])

    def numeric(self) -> list[str]:
        return sorted(k for k, v in self.columns.items() if k not in META and v.dtype.kind in "fiub")

    def facets(self) -> list[tuple[str, str]]:
        pairs = zip(self.columns["scenario"], self.columns["human"], strict=True)
        return sorted({(str(s), str(h)) for s, h in pairs})

    def facet_mask(self, facet: tuple[str, str]) -> np.ndarray:
        return (self.columns["scenario"].astype(str) == facet[0]) & (self.columns["human"].astype(str) == facet[1])


def _column(table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    values = col.to_numpy(zero_copy_only=False)
    if values.dtype == object and all(v is None or isinstance(v, (bool, int, float)) for v in values):
        values = np.array([np.nan if v is None else float(v) for v in values])  # booleans / numbers with nulls
    return values


def read_sweep(folder: str | Path) -> Sweep:
    """The finished rows of a sweep folder; ConfigError when it is not one or none finished."""
    import pyarrow.csv
    import pyarrow.dataset

    folder = Path(folder)
    spec_path = folder / "sweep.json"
    if not spec_path.is_file():
        raise ConfigError(f"{folder}: not a sweep folder (no sweep.json; `hmpc sweep ... --out DIR` writes one)")
    try:
        spec = json.loads(spec_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{spec_path}: not readable as JSON ({exc})") from exc
    swept = spec.get("swept") if isinstance(spec, dict) else None
    if not isinstance(swept, list) or not all(isinstance(k, str) for k in swept):
        raise ConfigError(f"{spec_path}: key 'swept' must be a list of dotted keys, got {swept!r}")
    if (folder / "rows").is_dir() and any((folder / "rows").rglob("*.parquet")):
        table = pyarrow.dataset.dataset(folder / "rows", format="parquet").to_table()
    elif (folder / "rows.csv").is_file():
        table = pyarrow.csv.read_csv(folder / "rows.csv")
    else:
        raise ConfigError(f"{folder}: no rows yet (neither rows/*.parquet nor rows.csv)")
    missing = [k for k in ("point", "scenario", "human", "seed", *swept) if k not in table.column_names]
    if missing:
        raise ConfigError(f"{folder}: the rows lack the column(s) {', '.join(missing)} (columns: "
                          f"{', '.join(table.column_names)})")
    columns = {name: _column(table, name) for name in table.column_names}
    if "error" in columns:
        finished = np.array([e is None or (isinstance(e, float) and np.isnan(e)) or e == "" for e in columns["error"]])
    else:
        finished = np.ones(table.num_rows, dtype=bool)
    if not finished.any():
        raise ConfigError(f"{folder}: no row has finished ({table.num_rows} rows, all with an error)")
    columns = {k: v[finished] for k, v in columns.items()}
    if "point_label" not in columns:
        columns["point_label"] = np.array([f"point {p}" for p in columns["point"]])
    return Sweep(folder, spec, list(swept), columns, int((~finished).sum()))


# --------------------------------------------------------------------------------------------
# Pure helpers
# --------------------------------------------------------------------------------------------


def pareto_front(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> np.ndarray:
    """Mask of the points no other point dominates, with x to minimise and y to maximise.

    A point dominates another when it is no worse in both and better in one; points with a
    non-finite coordinate are never on the front (an infinite margin means no other vehicle
    was met, which says nothing of the setting)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(x.shape, dtype=bool)
    for i in np.flatnonzero(ok):
        better_eq = ok & (x <= x[i]) & (y >= y[i])
        strictly = (x < x[i]) | (y > y[i])
        front[i] = not np.any(better_eq & strictly)
    return front


def interval95(values: np.ndarray) -> tuple[float, float]:
    """(mean, half-width of the 95 % t-interval) of the finite values; half-width nan for n < 2."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    if v.size < 2:
        return float(v.mean()), float("nan")
    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size)
    return float(v.mean()), float(half)


def safety_margin(columns: dict[str, np.ndarray]) -> np.ndarray:
    """Per episode, the smaller of the body clearance and the boundary margin [m]."""
    have = [columns[k].astype(float) for k in MARGINS if k in columns]
    if not have:
        return np.full(len(columns["point"]), np.nan)
    return np.minimum.reduce(have)


def _levels(values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Per row, the index of its value's level, and the levels' labels (binned when many numbers)."""
    if values.dtype.kind not in "fiub":  # a key swept over names (string column): one level per name
        names = sorted({str(x) for x in values})
        return np.array([names.index(str(x)) for x in values], dtype=int), names
    v = values.astype(float)
    uniq = np.unique(v[np.isfinite(v)])
    if uniq.size <= MAX_LEVELS:
        return np.searchsorted(uniq, v), [f"{u:g}" for u in uniq]
    log = uniq[0] > 0 and uniq[-1] / uniq[0] > 10
    edges = np.geomspace(uniq[0], uniq[-1], BINS + 1) if log else np.linspace(uniq[0], uniq[-1], BINS + 1)
    idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, BINS - 1)
    centres = np.sqrt(edges[:-1] * edges[1:]) if log else 0.5 * (edges[:-1] + edges[1:])
    return idx, [f"~{c:.3g}" for c in centres]


def effect_sizes(sweep: Sweep, metric: str) -> dict[str, float]:
    """Per swept key, the range of the metric's mean over that key's levels (others averaged)."""
    y = sweep.columns[metric].astype(float)
    out = {}
    for key in sweep.swept:
        idx, labels = _levels(sweep.columns[key])
        means = [np.nanmean(y[idx == i]) if np.any((idx == i) & np.isfinite(y)) else np.nan for i in range(len(labels))]
        finite = [m for m in means if np.isfinite(m)]
        out[key] = float(max(finite) - min(finite)) if len(finite) > 1 else 0.0
    return out


def _failed(sweep: Sweep) -> np.ndarray:
    bad = np.zeros(sweep.n, dtype=bool)
    for key in ("collided", "offroad"):
        if key in sweep.columns:
            bad |= np.nan_to_num(sweep.columns[key].astype(float)) > 0
    return bad


def _figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height))


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 3)
    return (n + cols - 1) // cols, cols


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _short(key: str) -> str:
    return key.split(".")[-1]


# --------------------------------------------------------------------------------------------
# The three figures
# --------------------------------------------------------------------------------------------


def plot_metric(sweep: Sweep, metric: str, path: Path) -> Path:
    """Figure 1: the metric over the swept keys (heatmap, or line plot for one key)."""
    facets = sweep.facets()
    rows, cols = _grid(len(facets))
    keys = list(sweep.swept)
    note = ""
    if len(keys) > 2:
        eff = effect_sizes(sweep, metric)
        keys = sorted(keys, key=lambda k: -eff[k])[:2]
        rest = [k for k in sweep.swept if k not in keys]
        note = f" (largest effects; averaged over {', '.join(_short(k) for k in rest)})"
    y = sweep.columns[metric].astype(float)
    bad = _failed(sweep)
    fig = _figure(5.2 * cols, 4.2 * rows)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[len(facets):]:
        ax.set_visible(False)
    for ax, facet in zip(axes.ravel(), facets, strict=False):
        sel = sweep.facet_mask(facet)
        title = f"{facet[0]} / {facet[1]}"
        if not keys:  # nothing swept (one point): a bar per point
            ax.bar([0], [np.nanmean(y[sel])], color="tab:blue")
            ax.set_xticks([0], ["all"])
        elif len(keys) == 1:
            idx, labels = _levels(sweep.columns[keys[0]])
            stats = [interval95(y[sel & (idx == i)]) for i in range(len(labels))]
            mean, half = np.array(stats).T
            xs = np.arange(len(labels))
            ax.errorbar(xs, mean, yerr=half, marker="o", capsize=3, color="tab:blue")
            for i in range(len(labels)):
                if np.any(sel & (idx == i) & bad):
                    ax.plot(xs[i], mean[i], marker="X", ms=12, color="tab:red", ls="none")
            ax.set_xticks(xs, labels)
            ax.set_xlabel(keys[0])
            ax.set_ylabel(metric)
        else:
            ix, xl = _levels(sweep.columns[keys[0]])
            iy, yl = _levels(sweep.columns[keys[1]])
            grid = np.full((len(yl), len(xl)), np.nan)
            failed = np.zeros_like(grid, dtype=bool)
            for a in range(len(xl)):
                for b in range(len(yl)):
                    cell = sel & (ix == a) & (iy == b)
                    vals = y[cell]
                    if np.isfinite(vals).any():
                        grid[b, a] = np.nanmean(vals)
                    failed[b, a] = bool(np.any(bad[cell]))
            image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", cmap="viridis", aspect="auto")
            fig.colorbar(image, ax=ax, label=metric, shrink=0.85)
            lo, hi = np.nanmin(grid) if np.isfinite(grid).any() else 0.0, np.nanmax(grid) if np.isfinite(grid).any() else 1.0
            for a in range(len(xl)):
                for b in range(len(yl)):
                    if np.isfinite(grid[b, a]):
                        light = (grid[b, a] - lo) < 0.5 * (hi - lo)
                        ax.text(a, b, f"{grid[b, a]:.3g}", ha="center", va="center", fontsize=8,
                                color="white" if light else "black")
                    if failed[b, a]:  # an episode collided or left the road at this point
                        ax.add_patch(_cell_frame(a, b))
            ax.set_xticks(range(len(xl)), xl)
            ax.set_yticks(range(len(yl)), yl)
            ax.set_xlabel(keys[0])
            ax.set_ylabel(keys[1])
            if failed.any():
                title += " (red: collided / off-road)"
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{metric}, mean over seeds{note}", fontsize=10)
    return _save(fig, path)


def _cell_frame(a: int, b: int):
    from matplotlib.patches import Rectangle

    return Rectangle((a - 0.5, b - 0.5), 1.0, 1.0, fill=False, edgecolor="tab:red", lw=2.5, hatch="//")


def point_table(sweep: Sweep, sel: np.ndarray) -> list[dict]:
    """Per grid point within ``sel``: label, intervention and margin with 95 % half-widths, failures."""
    margin = safety_margin(sweep.columns)
    inter = sweep.columns[INTERVENTION].astype(float) if INTERVENTION in sweep.columns else np.full(sweep.n, np.nan)
    bad = _failed(sweep)
    out = []
    for point in np.unique(sweep.columns["point"][sel]):
        rows = sel & (sweep.columns["point"] == point)
        mi, hi = interval95(inter[rows])
        mm, hm = interval95(margin[rows])
        out.append({"point": point, "label": str(sweep.columns["point_label"][rows][0]), "intervention": mi,
                    "intervention_ci": hi, "margin": mm, "margin_ci": hm, "failed": bool(bad[rows].any()),
                    "n": int(rows.sum())})
    return out


def plot_pareto(sweep: Sweep, path: Path) -> Path:
    """Figure 2: intervention against the minimum safety margin per grid point, Pareto front marked."""
    facets = sweep.facets()
    rows, cols = _grid(len(facets))
    fig = _figure(5.5 * cols, 4.5 * rows)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[len(facets):]:
        ax.set_visible(False)
    for ax, facet in zip(axes.ravel(), facets, strict=False):
        table = point_table(sweep, sweep.facet_mask(facet))
        x = np.array([r["intervention"] for r in table])
        y = np.array([r["margin"] for r in table])
        front = pareto_front(x, y)
        ax.errorbar(x, y, xerr=[r["intervention_ci"] for r in table], yerr=[r["margin_ci"] for r in table],
                    fmt="o", color="0.55", ecolor="0.75", capsize=2, label="grid point (95 % interval)")
        bad = np.array([r["failed"] for r in table])
        if bad.any():
            ax.plot(x[bad], y[bad], "X", ms=10, color="tab:red", ls="none", label="collided / off-road")
        if front.any():
            order = np.argsort(x[front])
            ax.plot(x[front][order], y[front][order], "-o", color="tab:blue", label="Pareto front")
            spots: dict[tuple[float, float], list[str]] = {}  # coincident points share one label
            for i in np.flatnonzero(front):
                spots.setdefault((float(f"{x[i]:.3g}"), float(f"{y[i]:.3g}")), []).append(table[i]["label"])
            for j, ((px, py), names) in enumerate(sorted(spots.items())):
                ax.annotate("\n".join(names), (px, py), textcoords="offset points", xytext=(5, 5 if j % 2 else -12),
                            fontsize=7, color="tab:blue")
        ax.set_xlabel(f"{INTERVENTION} (less is better)")
        ax.set_ylabel("min(clearance, boundary margin) [m] (more is better)")
        ax.set_title(f"{facet[0]} / {facet[1]}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)


def plot_cycle_time(sweep: Sweep, path: Path) -> Path:
    """Figure 3: cycle time per grid point: p50 (median over episodes), p99 and max (worst episode)."""
    labels = {int(p): str(lab) for p, lab in zip(sweep.columns["point"], sweep.columns["point_label"], strict=True)}
    points = sorted(labels)
    fig = _figure(max(6.0, 0.6 * len(points) + 3), 4.2)
    ax = fig.subplots()
    facets = sweep.facets()
    width = 0.8 / max(len(facets), 1)
    for j, facet in enumerate(facets):
        sel = sweep.facet_mask(facet)
        xs = np.arange(len(points)) + (j - (len(facets) - 1) / 2) * width
        for key, agg, marker in (("cycle_ms_p50", np.nanmedian, "o"), ("cycle_ms_p99", np.nanmax, "^"),
                                 ("cycle_ms_max", np.nanmax, "x")):
            if key not in sweep.columns:
                continue
            col = sweep.columns[key].astype(float)
            vals = [agg(col[sel & (sweep.columns["point"] == p)]) if np.isfinite(col[sel & (sweep.columns["point"] == p)]).any()
                    else np.nan for p in points]
            ax.plot(xs, vals, marker=marker, ls="none", color=f"C{j}",
                    label=f"{facet[0]} / {facet[1]}: {key.removeprefix('cycle_ms_')}")
    ax.set_xticks(range(len(points)), [labels[p] for p in points], rotation=30, ha="right", fontsize=7)
    ax.set_ylabel("cycle time [ms]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("planning cycle time per grid point", fontsize=10)
    return _save(fig, path)


def plot_sweep(folder: str | Path, metric: str = DEFAULT_METRIC, out: str | Path | None = None) -> list[Path]:
    """Write the three figures of a sweep folder into ``out`` (default ``folder/plots``)."""
    sweep = read_sweep(folder)
    numeric = sweep.numeric()
    if metric not in numeric:
        raise ConfigError(f"--metric {metric!r}: not a numeric column of {sweep.folder}/rows; columns: "
                          f"{', '.join(numeric)}")
    target = Path(out) if out is not None else sweep.folder / "plots"
    written = [plot_metric(sweep, metric, target / f"metric_{metric}.png")]
    if INTERVENTION in sweep.columns:
        written.append(plot_pareto(sweep, target / "intervention_vs_margin.png"))
    if "cycle_ms_p50" in sweep.columns:
        written.append(plot_cycle_time(sweep, target / "cycle_time.png"))
    return written


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def register(sub) -> None:
    """``hmpc plot-sweep DIR [--metric M] [--out FOLDER]``."""
    ps = sub.add_parser("plot-sweep", help="figures of a sweep folder: a metric over the swept keys, "
                                           "intervention against safety margin, cycle time")
    ps.add_argument("dir", help="the sweep's output folder (holds sweep.json and rows/)")
    ps.add_argument("--metric", default=DEFAULT_METRIC, help=f"a metric column for the first figure (default {DEFAULT_METRIC})")
    ps.add_argument("--out", help="folder for the figures (default DIR/plots)")
    ps.set_defaults(func=cmd_plot_sweep)


def cmd_plot_sweep(args) -> int:
    for path in plot_sweep(args.dir, metric=args.metric, out=args.out):
        print(path)
    return 0
