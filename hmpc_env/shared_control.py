"""The planner in the loop: a controller for closed-loop runs, and what it draws over the scene."""
from __future__ import annotations

import numpy as np

from hmpc_env.frames import ego_to_map, map_to_sim
from hmpc_env.policy import policy_for
from planners.lower.problem import track_axes
from planners.policy import HMPCPolicy


def _to_map(x, y, pose):
    mx, my, _ = ego_to_map(x, y, np.zeros_like(np.asarray(x, dtype=float)), pose)
    return np.column_stack([mx, my])


def plan_drawing(policy: HMPCPolicy, pose) -> dict:
    """The last cycle's reference path, plan and obstacle ellipses in the map frame."""
    out = {}
    res = policy.last
    if res is None or res.path is None:
        return out
    s = np.linspace(max(res.path.breaks[0], 0.0), res.path.breaks[-1], 80)
    ref = res.path.evaluate(s)
    out["reference"] = _to_map(ref[0], ref[1], pose)
    if res.plan is not None:
        out["plan"] = _to_map(res.plan.z[:, 0], res.plan.z[:, 1], pose)
    inp = policy.last_input
    if inp is not None:
        out["obstacles"] = [_to_map(o.states[:, 0], o.states[:, 1], pose) for o in inp.obstacles]
        out["ellipses"] = [_to_map(e[:, 0], e[:, 1], pose) for o in inp.obstacles
                           for e in _ellipses(o, policy.planner.config.lower)]
    return out


def _ellipses(track, lower, every: int = 5, n: int = 24) -> list[np.ndarray]:
    """The obstacle's ellipses of eqs. (15)-(16) at every ``every``-th horizon node, as outlines
    in the ego frame (semi-axes as the lower level sets them, problem.obstacle_params)."""
    st = np.asarray(track.states, dtype=float)[::every]
    a, b = track_axes(track, st, lower.ellipse_a_min, lower.ellipse_b_min, lower.ellipse_growth, lower.ellipse_rate)
    t = np.linspace(0.0, 2.0 * np.pi, n)
    out = []
    for (x, y, phi, _), ak, bk in zip(st, a, b):
        ex, ey = ak * np.cos(t), bk * np.sin(t)
        out.append(np.column_stack([x + ex * np.cos(phi) - ey * np.sin(phi), y + ex * np.sin(phi) + ey * np.cos(phi)]))
    return out


class PlannerController:
    """Runs :class:`planners.policy.HMPCPolicy` on the human's proposal every step."""

    def __init__(self, env, mode: str = "hmpc"):
        self.name = mode
        self.env = env
        self.policy = policy_for(env, mode=mode)

    def reset(self, env) -> None:
        self.policy.reset()
        env.unwrapped.overlay = self.draw

    def act(self, obs, info) -> tuple[np.ndarray, dict]:
        action, _ = self.policy.predict(obs, human_action=info["human_action"])
        res = self.policy.last
        extra = {"cycle_ms": res.timings.total_ms, "cycle_upper_ms": res.timings.upper_ms,
                 "cycle_lower_ms": res.timings.lower_ms, "cycle_cpu_ms": res.timings.cpu_ms, "plan_level": res.status,
                 "plan_fallback": res.fallback,
                 "plan_obstacle_brake": res.obstacle_brake}
        if res.plan is not None:
            extra.update({"plan_slack": res.plan.max_slack, "plan_iterations": res.plan.iterations,
                          "solver_status": res.plan.solver_status})
        if res.path is not None:
            extra["v_ref"] = res.path.v_ref
            extra["upper_status"] = res.path.status
        if res.upper_error is not None:
            extra["upper_error"] = res.upper_error
        pose = self.policy.last_input.world_pose  # the ego frame's origin on the map
        if pose is not None:
            self._drawing = plan_drawing(self.policy, pose)
            extra["_plan_map"] = self._drawing
        return action, extra

    def draw(self, surface) -> None:
        """Reference path (orange), plan (blue) and the predicted obstacles' ellipses (red) on highway-env's surface."""
        import pygame

        drawing = getattr(self, "_drawing", None) or {}
        for key, colour, width in (("reference", (255, 140, 0), 2), ("plan", (30, 90, 255), 3)):
            pts = drawing.get(key)
            if pts is not None and len(pts) > 1:
                sx, sy = map_to_sim(pts[:, 0], pts[:, 1])
                pygame.draw.lines(surface, colour, False, [surface.pos2pix(a, b) for a, b in zip(sx, sy)], width)
        for outline in drawing.get("ellipses", []):
            sx, sy = map_to_sim(outline[:, 0], outline[:, 1])
            pygame.draw.lines(surface, (220, 40, 40), True, [surface.pos2pix(a, b) for a, b in zip(sx, sy)], 1)
