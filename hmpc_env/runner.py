"""Closed-loop episodes: a controller drives an env, every step is recorded, metrics summarised."""
from __future__ import annotations

import gc
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from hmpc_env.frames import sim_to_map
from hmpc_env.metrics import summarize
from planners.types import PlanLevel


class HumanController:
    """The human alone: applies ``info["human_action"]`` unchanged (no shared control)."""

    name = "human"

    def reset(self, env) -> None:
        pass

    def act(self, obs, info) -> tuple[np.ndarray, dict]:
        return np.asarray(info["human_action"], dtype=np.float32), {}


@dataclass
class Episode:
    """What one closed-loop episode did: per-step infos, the trajectories, and its metrics."""

    seed: int
    steps: list[dict] = field(default_factory=list)
    ego: list[np.ndarray] = field(default_factory=list)  # map-frame (t, x, y, phi, v, delta)
    others: dict[int, list] = field(default_factory=dict)  # id -> [(t, x, y, phi)]
    plans: list[dict] = field(default_factory=list)  # drawn plans / reference paths, map frame
    metrics: dict = field(default_factory=dict)


def _record(env, ep: Episode) -> None:
    base = env.unwrapped
    ego = base.vehicle
    x, y, phi = sim_to_map(ego.position[0], ego.position[1], ego.heading)
    ep.ego.append(np.array([base.time, x, y, phi, ego.speed, ego.delta], dtype=float))
    for v in base.road.vehicles:
        if v is ego or not getattr(v, "present", True):  # a recorded vehicle not yet or no longer in the scene
            continue
        vx, vy, vh = sim_to_map(v.position[0], v.position[1], v.heading)
        ep.others.setdefault(id(v), []).append((base.time, float(vx), float(vy), float(vh)))


@contextmanager
def frozen_heap():
    """Python's full (generation 2) garbage collections scan every object and paused a control
    cycle by up to 86 ms here. Collect once before the episode and freeze what exists (the env,
    the planner, its solvers, earlier episodes) so that the episode's collections scan only
    what it makes; unfreeze after, so that old episodes can still be freed. A real-time loop
    of one's own can do the same (``gc.collect(); gc.freeze()`` after the first reset)."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def run_episode(env, controller, seed: int, frames: list | None = None, max_steps: int | None = None,
                on_step: Callable[[Episode], bool] | None = None) -> Episode:
    """Run one episode; ``frames`` (a list) collects rendered rgb frames with the HUD
    (:mod:`hmpc_env.play.hud`) when given; ``on_step(episode)`` runs after each step and ends
    the episode early by returning False (``hmpc play``'s window loop)."""
    with frozen_heap():
        return _run_episode(env, controller, seed, frames, max_steps, on_step)


def _run_episode(env, controller, seed: int, frames: list | None, max_steps: int | None,
                 on_step: Callable[[Episode], bool] | None) -> Episode:
    obs, info = env.reset(seed=seed)
    controller.reset(env)
    ep = Episode(seed=seed)
    _record(env, ep)
    done, k = False, 0
    while not done and (max_steps is None or k < max_steps):
        proposal = info["human_action"]  # the human's command this step answers
        action, extra = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.action_from_command(action))
        step = {**info, **{key: val for key, val in extra.items() if not key.startswith("_")}}
        step.pop("applied_action", None), step.pop("human_action", None), step.pop("rewards", None)
        step["human_steer"] = float(info["human_action"][1])
        step["human_accel_in"], step["human_steer_in"] = float(proposal[0]), float(proposal[1])
        ep.steps.append(step)
        if "_plan_map" in extra:
            ep.plans.append(extra["_plan_map"])
        _record(env, ep)
        if frames is not None:
            from hmpc_env.play.hud import frame

            frames.append(frame(env, step, title=getattr(controller, "name", "")))
        done = terminated or truncated
        k += 1
        if on_step is not None and on_step(ep) is False:
            break
    ep.metrics = {"seed": seed, **summarize(ep.steps, 1.0 / env.unwrapped.scenario.policy_frequency)}
    return ep


def summary_over(episodes: list[Episode]) -> dict:
    """Aggregate metrics across episodes: rates for booleans, mean / worst for the rest."""
    rows = [e.metrics for e in episodes]
    out = {"episodes": len(rows)}
    for key in ("collided", "offroad", "arrived"):
        out[f"{key}_rate"] = float(np.mean([r[key] for r in rows]))
    for key in ("min_boundary_margin_m", "min_clearance_m"):
        out[key] = float(np.min([r[key] for r in rows]))
    for key in ("mean_speed_mps", "intervention_steer_mean_deg", "intervention_accel_mean", "jerk_rms"):
        vals = [r[key] for r in rows if key in r and np.isfinite(r[key])]
        if vals:
            out[key] = float(np.mean(vals))
    for key in ("max_lat_acc_mps2", "max_lat_acc_solved_mps2", "max_lat_acc_fallback_mps2", "max_lat_acc_obstacle_brake_mps2",
                "intervention_steer_max_deg", "intervention_accel_max", "cycle_ms_p99", "cycle_ms_max"):
        vals = [r[key] for r in rows if key in r and np.isfinite(r[key])]
        if vals:
            out[key] = float(np.max(vals))
    vals = [r["cycle_ms_p50"] for r in rows if "cycle_ms_p50" in r]
    if vals:
        out["cycle_ms_p50"] = float(np.median(vals))
    counts: dict[str, int] = {}
    for r in rows:
        for level, n in r.get("levels", {}).items():
            counts[level] = counts.get(level, 0) + n
    levels = {str(lv): counts.pop(str(lv)) for lv in PlanLevel if str(lv) in counts}
    out["levels"] = {**levels, **counts}
    out["fallbacks"] = int(sum(r.get("fallbacks", 0) for r in rows))
    cycles = sum(out["levels"].values())
    out["fallback_share"] = out["fallbacks"] / cycles if cycles else float("nan")
    return out
