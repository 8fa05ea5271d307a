"""Figures like the paper's: trajectory by speed over the driving area (Figs. 9-10), human
against applied steering angle (Fig. 11b), and cycle time per step (Fig. 12)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from hmpc_env.road.network import lane_polygons
from planners.geometry import body_corners
from planners.types import PlanLevel

LEVEL_COLOURS = {PlanLevel.SHARED: "tab:blue", PlanLevel.AUTO: "tab:cyan", PlanLevel.SAFE_STOP: "tab:orange",
                 PlanLevel.SHIFTED: "tab:purple", PlanLevel.BRAKE: "tab:red", PlanLevel.HUMAN: "0.5"}
LEVEL_ORDER = list(LEVEL_COLOURS)


def _levels(episode) -> list[PlanLevel | None]:
    return [None if s.get("plan_level") is None else PlanLevel(s["plan_level"]) for s in episode.steps]


def plot_trajectory(env, episode, path: str | Path, title: str = "") -> Path:
    """Ego bodies every 0.2 s coloured by speed, other vehicles fading, over the road."""
    base = env.unwrapped
    net = base.road.network
    ego = np.array(episode.ego)
    xs = np.concatenate([ego[:, 1]] + [np.array(t)[:, 1] for t in episode.others.values()])
    ys = np.concatenate([ego[:, 2]] + [np.array(t)[:, 2] for t in episode.others.values()])
    pad = 15.0
    span_x, span_y = np.ptp(xs) + 2 * pad, np.ptp(ys) + 2 * pad
    fig = Figure(figsize=(11, float(np.clip(11 * span_y / span_x, 3.5, 11))))
    ax = fig.subplots()
    ax.add_collection(PolyCollection(lane_polygons(net, net.lane_indices), facecolor="0.88", edgecolor="none"))
    ax.add_collection(PolyCollection(lane_polygons(net, sorted(base.area.lanes)), facecolor="#bfe3f5",
                                     edgecolor="none", label="driving area"))
    every = max(int(round(0.2 * base.scenario.policy_frequency)), 1)
    vmax = max(float(ego[:, 4].max()), 1.0)
    cmap = matplotlib.colormaps["viridis"]
    p = base.params
    for row in ego[::every]:
        corners = body_corners(row[1:3], row[3], p.length, p.width)
        ax.add_patch(Polygon(corners, closed=True, facecolor=cmap(row[4] / vmax), edgecolor="k", lw=0.3, alpha=0.8))
    for track in episode.others.values():
        tr = np.array(track)
        for j, row in enumerate(tr[::every * 2]):
            corners = body_corners(row[1:3], row[3], p.length, p.width)
            alpha = 0.25 + 0.6 * (1 - j / max(len(tr[::every * 2]) - 1, 1))
            ax.add_patch(Polygon(corners, closed=True, facecolor="tab:green", edgecolor="none", alpha=alpha * 0.6))
    for plan in episode.plans[:: max(len(episode.plans) // 12, 1)]:
        if "reference" in plan:
            ax.plot(*plan["reference"].T, color="tab:orange", lw=0.8, alpha=0.6)
    start, end = ego[0, 1:3], ego[-1, 1:3]
    ax.plot(*start, marker="o", ms=9, color="white", mec="k", mew=1.5, ls="none", zorder=5, label="start")
    ax.plot(*end, marker="X", ms=10, color="tab:red", mec="k", mew=1.0, ls="none", zorder=5, label="end")
    ax.legend(loc="best", fontsize=8)
    sm = ScalarMappable(cmap=cmap, norm=Normalize(0, vmax))
    fig.colorbar(sm, ax=ax, label="ego speed [m/s]", shrink=0.8, pad=0.01)
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    m = episode.metrics
    ax.set_title(title or f"seed {episode.seed}: collided={m.get('collided')} offroad={m.get('offroad')} "
                          f"arrived={m.get('arrived')}")
    return _save(fig, path)


def plot_steering(env, episode, path: str | Path) -> Path:
    """Fig. 11(b): the human's steering angle against the applied one."""
    ego = np.array(episode.ego)
    t = np.array([s["time_s"] for s in episode.steps])
    human = np.degrees([s["human_steer_in"] for s in episode.steps])  # the command each step answered
    levels = _levels(episode)
    shown = any(lv is not None for lv in levels)
    fig = Figure(figsize=(8, 4.5 if shown else 3.5))
    axes = fig.subplots(2 if shown else 1, 1, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": [4, 1]} if shown else None)
    ax = axes[0, 0]
    ax.plot(t, human, label="human input", color="tab:red", ls="--")
    ax.plot(ego[:, 0], np.degrees(ego[:, 5]), label="applied (ego delta)", color="tab:blue")
    ax.set_ylabel("steering angle [deg]")
    ax.legend()
    ax.grid(alpha=0.3)
    if shown:  # which level of the fallback chain served each cycle
        lv_ax = axes[1, 0]
        for level in LEVEL_ORDER:
            sel = np.array([lv is level for lv in levels])
            if sel.any():
                lv_ax.scatter(t[sel], np.full(sel.sum(), LEVEL_ORDER.index(level)), s=6, marker="s",
                              color=LEVEL_COLOURS[level], label=level.value)
        lv_ax.set_yticks(range(len(LEVEL_ORDER)), [lv.value for lv in LEVEL_ORDER], fontsize=7)
        lv_ax.set_ylim(len(LEVEL_ORDER) - 0.5, -0.5)
        lv_ax.set_ylabel("level", fontsize=8)
        lv_ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def plot_cycle_times(episodes_by_name: dict[str, list], path: str | Path, dt: float = 0.1) -> Path | None:
    """Fig. 12: cycle time per step, per scenario, with the paper's 60 ms mean and 120 ms max."""
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    drawn = False
    for name, episodes in episodes_by_name.items():
        for ep in episodes[:1]:
            ms = np.array([s.get("cycle_ms", np.nan) for s in ep.steps], dtype=float)
            if np.isfinite(ms).any():
                t = np.arange(len(ms)) * dt
                ax.plot(t, ms, label=name, lw=0.9)
                levels = _levels(ep)
                for level in LEVEL_ORDER[1:]:  # cycles not served by the shared solve, marked by level
                    sel = np.array([lv is level for lv in levels])
                    if sel.any() and not (level is PlanLevel.AUTO and all(lv is PlanLevel.AUTO for lv in levels)):
                        ax.scatter(t[sel], ms[sel], s=10, color=LEVEL_COLOURS[level], zorder=3,
                                   label=f"{name}: {level.value}")
                drawn = True
    if not drawn:
        return None
    ax.axhline(60, color="0.5", ls=":", label="paper mean (60 ms)")
    ax.axhline(120, color="0.3", ls="--", label="paper max (120 ms)")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("cycle time [ms]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path
