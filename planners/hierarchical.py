"""One hierarchical planning cycle (Fig. 4): the upper level's reference path, then the MPCC.

The upper level runs every ``replan_period`` cycles; in between, the last reference path is
moved into the new ego frame (a rigid transform of its polynomials) and reused.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from planners.lower.envelope import Limits
from planners.lower.fallback import prepare_braking
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights, lean_slow
from planners.lower.solvers import SolverOptions
from planners.types import (
    CycleTimings,
    PathStatus,
    Plan,
    PlanLevel,
    PlanningInput,
    ReferencePath,
    RoadView,
    bounded,
    check_bounds,
)
from planners.upper.planner import UpperConfig, plan_reference

Mode = Literal["hmpc", "auto", "human", "blend", "filter"]
MODES = get_args(Mode)


@dataclass(frozen=True)
class PlannerConfig:
    """The whole planner. ``mode``: ``hmpc`` shared control with Table 2's weights; ``auto``
    full automation (beta41 = beta42 = 0, Sec. 3.2.1); ``human`` the human's input unchanged;
    ``blend`` the linear blend u = lambda u_h + (1 - lambda) u_auto of refs. [22-26]; ``filter``
    a minimal-intervention safety filter (Wabersich and Zeilinger's predictive safety filter on
    this MPCC): eq. (17) with every constraint and J_h as its only cost, concentrated on the
    first nodes by ``filter_decay`` (the beta5 of eq. (12)); when that solve fails, the chain's
    automation level uses Table 2's weights without J_h."""

    upper: UpperConfig = field(default_factory=UpperConfig)
    # one SQP step per cycle (real-time iteration, rescued by the full SQP when the step is
    # rejected): over Scenario II in the env 2.7 ms median against the full SQP's 4.3 ms, with the
    # same outcome (benchmarks/lower_level.py); `lower: {solver: {backend: sqp}}` to converge fully
    lower: MPCCConfig = field(default_factory=lambda: MPCCConfig(solver=SolverOptions(backend="rti")))
    mode: Mode = "hmpc"  # hmpc: shared control; auto: beta41 = beta42 = 0; human: pass through; blend: linear
    # blend; filter: a minimal-intervention safety filter (only J_h as cost, all constraints)
    blend_lambda: float = bounded(0.5, min=0.0, max=1.0)  # lambda of mode blend
    # beta5 of J_h in mode filter: the human's command weighs e^{-filter_decay k} at node k, so the
    # filter keeps the first commands and leaves the rest of the horizon free to find a safe continuation
    filter_decay: float = bounded(1.0, min=0.0, max=10.0)
    replan_period: int = bounded(1, min=1)  # upper-level runs every N cycles
    command_dt: float | None = bounded(None, gt=0.0, max=1.0)  # how long the command is
    # held (the env's policy period) [s]; None: dts[0]
    reuse_max_offset: float = bounded(1.0, min=0.0)  # a kept reference path must pass within this of the ego [m]
    # wall-clock budget of a whole cycle; the lower level gets what the upper left [ms]. 18, not 20:
    # a cycle that spends its budget ends 1-3 ms past it (the fallback's numpy, a QP the deadline
    # cannot cut), so the cycles stay within 20 ms (issue 9's p99)
    budget_ms: float = bounded(18.0, min=5.0, max=1000.0)
    # beyond the paper: a cycle the upper level would push past budget_ms (its running time estimate
    # plus the lower level's floor, MPCC.floor_ms: the set-up, the first attempt and a fallback, which
    # no deadline cuts) keeps the last reference path when it is still valid (reuse_max_offset), at
    # most this many cycles in a row (0: never; the lower level re-solves against every obstacle and
    # bound each cycle, so the path is a reference no older than this many periods). Only with
    # lower.budget "wall": the iteration budget's plans do not depend on the machine.
    late_reuse_max: int = bounded(2, min=0, max=10)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"PlannerConfig.mode must be one of {MODES}, got {self.mode!r}")
        check_bounds(self)  # the ranges bounded() declares (blend_lambda, filter_decay, budget_ms, ...)
        if not isinstance(self.late_reuse_max, int):
            raise ValueError(f"PlannerConfig.late_reuse_max must be an integer >= 0, got {self.late_reuse_max!r}")
        if not isinstance(self.replan_period, int):
            raise ValueError(f"PlannerConfig.replan_period must be an integer >= 1, got {self.replan_period!r}")
        if self.upper.vehicle != self.lower.vehicle:
            raise ValueError("PlannerConfig: upper.vehicle and lower.vehicle must be the same vehicle, got "
                             f"{self.upper.vehicle!r} and {self.lower.vehicle!r}")
        # one horizon: the lattice is sized for the lower level's, which a PlannerConfig copies in
        # (always: a copy kept from before ``lower`` was replaced is no choice of the user's)
        horizon = float(sum(self.lower.horizon.dts))
        if self.upper.horizon != horizon:
            object.__setattr__(self, "upper", dataclasses.replace(self.upper, horizon=horizon))


@dataclass(frozen=True)
class CycleResult:
    """What one cycle produced: the path, the plan, the command applied, timings."""

    path: ReferencePath | None
    plan: Plan | None
    command: tuple[float, float]  # (acceleration, steering angle)
    status: PlanLevel  # the fallback level that served the cycle
    timings: CycleTimings
    replanned: bool = True
    fallback: bool = False  # not served by the mode's first level (shared in hmpc, auto in auto / blend)
    upper_error: str | None = None  # what the upper level raised, when the last path was reused instead

    @property
    def obstacle_brake(self) -> bool:
        """Served by a braking plan that left the comfortable one for an obstacle or the edge."""
        return self.plan is not None and self.plan.obstacle_brake


def move_path(path: ReferencePath, dx: float, dy: float, dphi: float) -> ReferencePath:
    """Express a reference path in a frame whose origin is (dx, dy) and heading dphi in the
    path's current frame: X' = c (X - dx) + s (Y - dy), Y' = -s (X - dx) + c (Y - dy),
    Phi' = Phi - dphi; B_l and B_r are unchanged."""
    c, s = math.cos(dphi), math.sin(dphi)
    coeffs = path.coeffs.copy()
    x, y = path.coeffs[0].copy(), path.coeffs[1].copy()
    x[:, 0] -= dx
    y[:, 0] -= dy
    coeffs[0], coeffs[1] = c * x + s * y, -s * x + c * y
    coeffs[2, :, 0] -= dphi
    return dataclasses.replace(path, coeffs=coeffs)


def shift_path(path: ReferencePath, s0: float) -> ReferencePath:
    """The same path with its arc length counted from s0 (the lower level wants the ego at s = 0)."""
    return dataclasses.replace(path, breaks=path.breaks - s0)


def project_origin(path: ReferencePath, samples: int = 400) -> tuple[float, float]:
    """Arc length of the point of the path nearest to the origin (the ego), and its distance."""
    s = np.linspace(path.breaks[0], path.breaks[-1], samples)
    xy = path.evaluate(s)[:2]
    d2 = xy[0] ** 2 + xy[1] ** 2
    k = int(np.argmin(d2))
    return float(s[k]), float(np.sqrt(d2[k]))


class HierarchicalPlanner:
    """Upper level, then lower level, with per-stage timings (Sec. 3, Fig. 4)."""

    _upper_error: str | None  # the upper level's error in this cycle, set in plan()

    def __init__(self, config: PlannerConfig | None = None):
        self.config = config or PlannerConfig()
        self.mpcc = MPCC(self.config.lower)
        self._ms_upper = 0.0  # the upper level's wall time, running estimate (lean_slow) [ms]
        self.mpcc.start_builds(self.config.upper.fit_order, defer_small=True)
        self._warm_upper()  # while the solvers compile (on a cold cache)
        # build / load the solvers now, not in the first cycle (a first run: the largest bucket's only)
        self.mpcc.prepare(self.config.upper.fit_order, defer_small=True)
        self._set_weights()
        self.warm_up()

    def _set_weights(self) -> None:
        w = self.config.lower.weights
        self._auto_weights = w.automation()
        # mode filter: J_h alone (the tracking, comfort and speed terms of (7), (9), (10) off)
        self._filter_weights = dataclasses.replace(w, beta1=0.0, beta21=0.0, beta22=0.0, beta23=0.0, beta3=0.0,
                                                   beta5=self.config.filter_decay)

    def _warm_upper(self) -> None:
        """The upper level once on the warm-up road: its first call imports scipy.interpolate and
        fills the lattice and fit caches (0.3-0.7 s)."""
        from planners.warmup import straight_input

        plan_reference(straight_input(self.config.lower.horizon.times, obstacle=False), self.config.upper)

    def warm_up(self) -> None:
        """One cycle on a synthetic straight road (:mod:`planners.warmup`), then a reset: the first
        call of a process is slow (lazy imports, allocations, loading the compiled solvers)."""
        from planners.warmup import straight_input

        for obstacle in (False, True):
            self.reset()
            result = self.plan(straight_input(self.config.lower.horizon.times, obstacle=obstacle))
        if result.path is not None:  # the braking fallback's rollout functions, built for this path shape
            prepare_braking(result.path, self.config.lower.horizon.dts, self.config.lower.vehicle)
        self.reset()

    def retune(self, config: PlannerConfig) -> bool:
        """Take ``config`` without rebuilding anything when it differs from the current one only
        in what the built solvers take as parameters (Table 2's weights, eqs. (7)-(12)) or what
        is read per cycle (mode, blend_lambda, the budgets); True if taken. Otherwise nothing
        changes and the caller builds a new planner (a sweep over the betas never does)."""
        if _solver_part(config) != _solver_part(self.config):
            return False
        self.config = config
        self.mpcc.config = config.lower
        self._set_weights()
        return True

    def reset(self) -> None:
        self.mpcc.reset()
        self._path: ReferencePath | None = None
        self._pose: tuple[float, float, float] | None = None
        self._cycle = 0
        self._kept = 0  # cycles in a row that kept the last reference path

    def _previous_here(self, inp: PlanningInput) -> tuple[ReferencePath, float]:
        """The last reference path in the current ego frame, re-based so the ego is at s = 0,
        and the ego's distance from it."""
        assert self._path is not None  # callers check it
        x0, y0, p0 = self._pose or (0.0, 0.0, 0.0)
        x1, y1, p1 = inp.world_pose or (0.0, 0.0, 0.0)
        c, s = math.cos(p0), math.sin(p0)
        path = move_path(self._path, c * (x1 - x0) + s * (y1 - y0), -s * (x1 - x0) + c * (y1 - y0), p1 - p0)
        s0, offset = project_origin(path)
        return shift_path(path, s0), offset

    def _reference(self, inp: PlanningInput, stages: dict[str, float]) -> tuple[ReferencePath, bool]:
        """The reference path in the current ego frame (ego at s = 0), and whether it is new."""
        cfg = self.config
        late = (cfg.lower.budget == "wall" and self._kept < cfg.late_reuse_max
                and self._ms_upper + self.mpcc.floor_ms > cfg.budget_ms)
        reuse = (self._path is not None and self._pose is not None and inp.world_pose is not None
                 and (self._cycle % cfg.replan_period != 0 or late) and self._path.status is PathStatus.OK)
        if reuse:
            path, offset = self._previous_here(inp)
            horizon = sum(cfg.lower.horizon.dts) * max(inp.ego.v, 1.0)
            if offset <= cfg.reuse_max_offset and path.length >= horizon:  # still valid: keep it
                self._kept += 1
                return path, False
        self._kept = 0
        upper: dict[str, float] = {}
        try:
            t0 = time.perf_counter()
            path = plan_reference(inp, cfg.upper, self._path, timings=upper)
            self._ms_upper = lean_slow(self._ms_upper, 1e3 * (time.perf_counter() - t0))
        except Exception as exc:
            if self._path is None:
                raise
            path, _ = self._previous_here(inp)
            self._upper_error = f"{type(exc).__name__}: {exc}"
            return dataclasses.replace(path, status=PathStatus.REUSED), False
        stages.update({f"upper_{k}": v for k, v in upper.items()})
        self._path, self._pose = path, inp.world_pose
        return path, True

    def plan(self, inp: PlanningInput) -> CycleResult:
        cfg = self.config
        t0, c0 = time.perf_counter(), time.thread_time()
        human = (inp.human.accel, inp.human.steer)
        if cfg.mode == "human":
            ms = 1e3 * (time.perf_counter() - t0)
            return CycleResult(None, None, human, PlanLevel.HUMAN, CycleTimings(0.0, 0.0, ms), replanned=False)
        stages: dict[str, float] = {}
        self._upper_error = None
        try:
            path, replanned = self._reference(inp, stages)
        except Exception as exc:  # noqa: BLE001 - no previous path to fall back on: brake in place
            ms = 1e3 * (time.perf_counter() - t0)
            p = cfg.lower.vehicle
            brake = (max(-cfg.lower.brake_decel, p.accel_min) if inp.ego.v > 0 else 0.0, float(inp.ego.delta))
            return CycleResult(None, None, brake, PlanLevel.BRAKE, CycleTimings(ms, 0.0, ms), replanned=False,
                               fallback=True, upper_error=f"{type(exc).__name__}: {exc}")
        t1 = time.perf_counter()
        weights = {"auto": self._auto_weights, "blend": self._auto_weights, "filter": self._filter_weights}.get(cfg.mode)
        left = cfg.budget_ms - 1e3 * (t1 - t0)
        plan = self.mpcc.solve(inp.ego, path, inp.obstacles, inp.human, weights=weights, limits=road_limits(inp.road),
                               budget_ms=max(left, 2.0),
                               auto_weights=self._auto_weights if cfg.mode == "filter" else None)
        t2 = time.perf_counter()
        accel, steer = plan.command(cfg.command_dt)
        if cfg.mode == "blend":
            lam = cfg.blend_lambda
            accel = lam * human[0] + (1 - lam) * accel
            steer = lam * human[1] + (1 - lam) * steer
        self._cycle += 1
        timings = CycleTimings(upper_ms=1e3 * (t1 - t0), lower_ms=1e3 * (t2 - t1), total_ms=1e3 * (t2 - t0),
                               cpu_ms=1e3 * (time.thread_time() - c0), stages=stages)
        first = PlanLevel.SHARED if cfg.mode in ("hmpc", "filter") else PlanLevel.AUTO
        return CycleResult(path, plan, (float(accel), float(steer)), plan.status, timings, replanned,
                           fallback=plan.status is not first, upper_error=self._upper_error)


def _solver_part(config: PlannerConfig) -> PlannerConfig:
    """``config`` with the fields :meth:`HierarchicalPlanner.retune` may change set to their defaults."""
    lower = dataclasses.replace(config.lower, weights=MPCCWeights(), budget_ms=MPCCConfig.budget_ms, budget="wall")
    return dataclasses.replace(config, mode="hmpc", blend_lambda=PlannerConfig.blend_lambda, filter_decay=PlannerConfig.filter_decay,
                               budget_ms=PlannerConfig.budget_ms, late_reuse_max=PlannerConfig.late_reuse_max, lower=lower)


def road_limits(road: RoadView) -> Limits:
    """What the road view asks of the lower level beyond the path: a stop before a conflict
    area the ego yields at or at the end of its route (Sec. 3.1.4; the upper level's v_ref
    stops there too), or the committed area it must clear, and the route lane's heading for the
    speed envelope."""
    lane = road.lanes[road.ego_lane] if road.lanes else None
    heading = (lane.station, lane.heading) if lane is not None and len(lane.station) > 1 else None
    c = road.conflict
    stops = [d for d in (None if c is None else c.stop, road.stop_station) if d is not None]
    return Limits(stop=min(stops) if stops else None, conflict=c, road_heading=heading, goal=road.goal)
