"""The lower level's shared-control MPCC (Sec. 3.2): configuration and the per-cycle solve.

    mpcc = MPCC(MPCCConfig())
    plan = mpcc.solve(ego, path, obstacles, human)     # never raises on numerical failure
    accel, steer = plan.command()

The solver for a problem shape is built on first use and kept for the object's life (the
compiled C is also cached on disk); every weight of Table 2 is a parameter of the built solver,
so ``solve(..., weights=MPCCWeights(beta41=0, beta42=0))`` sweeps without rebuilding.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from planners.lower.fallback import Replay, braking_plan, plan_is_safe, shift_trajectory
from planners.lower.model import NX
from planners.lower.problem import (
    NU,
    OCP,
    ProblemShape,
    build_problem,
    clip_initial_state,
    obstacle_params,
    pack_params,
    select_windows,
    stage_factors,
    windows_cover,
)
from planners.lower.solvers import NLPSolver, SolveResult, SolverOptions
from planners.types import EgoState, Horizon, HumanInput, ObstacleTrack, Plan, ReferencePath, VehicleParams


@dataclass(frozen=True)
class MPCCWeights:
    """The trajectory planner's coefficients, Table 2 (defaults are the paper's values)."""

    beta1: float = 1.0  # J_r: contouring error e'_c, eq. (7)
    beta21: float = 0.8  # J_c: acceleration v_dot, eq. (9)
    beta22: float = 0.8  # J_c: steering rate delta_dot, eq. (9)
    beta23: float = 0.1  # J_c: yaw rate phi_dot, eq. (9)
    beta3: float = 0.06  # J_s: speed error v - v_ref, eq. (10)
    beta41: float = 1.0  # J_h: acceleration vs. the human's, eq. (11); 0 with beta42 = 0: full automation
    beta42: float = 1.0  # J_h: steering angle vs. the human's, eq. (11)
    beta5: float = 0.25  # decay rate of the human term over the horizon, eq. (12)
    beta6: float = 6.0  # weight of the human term, eq. (12)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"MPCCWeights.{f.name} must be a finite number >= 0, got {v!r}")

    def tracking_vector(self) -> list[float]:
        return [self.beta1, self.beta21, self.beta22, self.beta23, self.beta3, self.beta41, self.beta42]


@dataclass(frozen=True)
class MPCCConfig:
    """Everything the lower level reads; each reading of the paper is a field citing its source."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)  # Sec. 4.1.3
    horizon: Horizon = field(default_factory=Horizon)  # Sec. 4.1.1: 10 x 0.1 s + 20 x 0.2 s
    weights: MPCCWeights = field(default_factory=MPCCWeights)  # Table 2
    # Eq. (17a) prints e^{+beta5 k} on J_h, eq. (12) e^{-beta5 k}; we read eq. (12) (DESIGN.md).
    # "step": k is the node number; "time": k = t_k / dts[0] (faster decay on the 0.2 s tail).
    decay_index: str = "step"
    terminal_cost: bool = True  # J_r + J_s + yaw-rate term also on z_m (the sum of (17a) stops at m - 1)
    n_obstacles: int = 4  # obstacle slots of eq. (16); unused slots are inactive, extra obstacles dropped (farthest first)
    slot_buckets: bool = True  # solve with the smallest of 1, 2, 4, .. slots that holds the obstacles (QP cost grows with slots)
    ellipse_a_min: float | None = None  # a_min of eq. (15); None: the obstacle's length / sqrt(2)
    ellipse_b_min: float | None = None  # b of eq. (15); None: the obstacle's width / sqrt(2)
    ellipse_growth: float = 3.0  # the factor 3 of eq. (15)
    ellipse_rate: float = 0.05  # the rate 0.05 of eq. (15) [s/m]
    n_circles: int = 4  # circles covering the ego, Sec. 3.2.2 / Fig. 7
    body_corners: bool = True  # beyond eq. (14): every body corner inside B_l / B_r (problem.corner_terms)
    # beyond the paper: a margin inside B_l / B_r that absorbs the fitted boundaries' error (about
    # 1 cm, planners.upper.fit) and the accepted slack (slack_tol)
    boundary_margin: float = 0.1
    abs_smoothing: float = 1e-3  # |phi - Phi'| of eq. (13) as sqrt(d^2 + eps^2) >= |d| (smooth, conservative) [rad]
    path_window: int = 3  # reference pieces each node sees (problem.select_windows); 3 keeps the body corners'
    # own reference points (L_v / 2 either side) inside it
    slack_l1: float = 1e4  # L1 penalty on the per-stage slack of (14) and (16); exact only above the
    # multipliers: at 1e3 the Scenario II loop bought 3 cm of ellipse rather than brake against the human
    slack_l2: float = 1e2  # L2 penalty on the same slack
    slack_tol: float = 0.02  # slack above this counts as a failed solve [m for (14), ellipse radii for (16)]
    safety_tol: float = 0.02  # tolerance of the numpy check of a shifted fallback plan
    brake_decel: float = 5.0  # deceleration of the braking fallback [m/s^2]
    cycle_dt: float | None = None  # time between solves for the warm-start shift; None: dts[0]
    max_window_resolves: int = 2  # re-solves when a node left its reference window
    retry_from_brake: bool = True  # on failure, solve again from the braking plan (a non-convex problem's second start)
    solver: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        if self.decay_index not in ("step", "time"):
            raise ValueError(f"MPCCConfig.decay_index must be 'step' or 'time', got {self.decay_index!r}")
        positive = ("slack_l1", "slack_l2", "slack_tol", "safety_tol", "brake_decel", "ellipse_growth", "ellipse_rate")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"MPCCConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("n_obstacles", "max_window_resolves"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise ValueError(f"MPCCConfig.{name} must be an integer >= 0, got {getattr(self, name)!r}")
        for name in ("n_circles", "path_window"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"MPCCConfig.{name} must be an integer >= 1, got {getattr(self, name)!r}")
        for name in ("ellipse_a_min", "ellipse_b_min", "cycle_dt"):
            v = getattr(self, name)
            if v is not None and (not math.isfinite(v) or v <= 0):
                raise ValueError(f"MPCCConfig.{name} must be None or > 0, got {v!r}")
        if not self.horizon.dts or min(self.horizon.dts) <= 0:
            raise ValueError(f"MPCCConfig.horizon.dts must be positive, got {self.horizon.dts!r}")
        if not self.abs_smoothing > 0:
            raise ValueError(f"MPCCConfig.abs_smoothing must be > 0, got {self.abs_smoothing!r}")

    def slots(self, n_present: int) -> int:
        """Obstacle slots of the solver used for n_present obstacles."""
        if not self.slot_buckets or self.n_obstacles == 0:
            return self.n_obstacles
        b = 1
        while b < min(n_present, self.n_obstacles):
            b *= 2
        return min(b, self.n_obstacles)

    def shape(self, order: int, slots: int | None = None) -> ProblemShape:
        return ProblemShape(
            dts=tuple(self.horizon.dts),
            n_obstacles=self.n_obstacles if slots is None else slots,
            window=self.path_window,
            order=order,
            vehicle=self.vehicle,
            n_circles=self.n_circles,
            abs_smoothing=self.abs_smoothing,
            body_corners=self.body_corners,
            boundary_margin=self.boundary_margin,
            terminal_cost=self.terminal_cost,
        )


@dataclass
class _WarmStart:
    shape: ProblemShape
    z: np.ndarray  # (m + 1, 6)
    u: np.ndarray  # (m, 3): inputs and slack
    lam_x: np.ndarray
    lam_g: np.ndarray


class MPCC:
    """The shared-control MPCC of eq. (17) with warm start and fallbacks."""

    def __init__(self, config: MPCCConfig | None = None) -> None:
        self.config = config or MPCCConfig()
        self._solvers: dict[ProblemShape, NLPSolver] = {}
        self._warm: _WarmStart | None = None
        self._last: Plan | None = None
        self._replay = Replay(self.config.horizon.dts, self.config.vehicle)
        self._bound_memo: dict[tuple, tuple[np.ndarray, ...]] = {}

    # ---------------------------------------------------------------- public
    def reset(self) -> None:
        """Forget the previous solution (new episode)."""
        self._warm = None
        self._last = None

    def solver(self, order: int = 3, n_present: int | None = None) -> NLPSolver:
        """The solver for reference paths of polynomial ``order`` and n_present obstacles
        (default: the configured number of slots); built on first use."""
        shape = self.config.shape(order, None if n_present is None else self.config.slots(n_present))
        if shape not in self._solvers:
            self._solvers[shape] = NLPSolver(build_problem(shape), self.config.solver)
        return self._solvers[shape]

    def prepare(self, order: int = 3) -> list[NLPSolver]:
        """Build (and on a fresh machine compile) every obstacle bucket's solver for paths of
        polynomial ``order`` now, so that no later ``solve`` pays for it."""
        sizes = sorted({self.config.slots(n) for n in range(self.config.n_obstacles + 1)})
        return [self.solver(order, n) for n in sizes]

    def solve(
        self,
        ego: EgoState,
        path: ReferencePath,
        obstacles: Sequence[ObstacleTrack] = (),
        human: HumanInput | None = None,
        weights: MPCCWeights | Mapping[str, float] | None = None,
    ) -> Plan:
        """One cycle of eq. (17) in the ego frame; a failed solve yields a fallback plan."""
        t0 = time.perf_counter()
        human = human or HumanInput()
        try:
            plan = self._solve(ego, path, obstacles, human, self._weights(weights), t0)
        except Exception as exc:  # noqa: BLE001 - the planner must always return a command
            self._warm = None
            plan = self._fallback(ego, path, None, None, t0, f"error: {type(exc).__name__}: {exc}", 0, math.nan, math.nan)
        self._last = plan
        return plan

    # ---------------------------------------------------------------- internals
    def _bounds(self, ocp: OCP, z0: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        """lbw, ubw, lbg, ubg; memoised per shape and activity pattern (only z_0 changes)."""
        key = (ocp.shape, tuple(bool(a) for a in active))
        if key not in self._bound_memo:
            inf = self.config.solver.qp_inf
            self._bound_memo[key] = ocp.variable_bounds(np.zeros(NX), inf) + ocp.constraint_bounds(active, inf)
        lbw, ubw, lbg, ubg = self._bound_memo[key]
        lbw, ubw = lbw.copy(), ubw.copy()
        lbw[:NX] = ubw[:NX] = z0
        return lbw, ubw, lbg, ubg

    def _weights(self, weights: MPCCWeights | Mapping[str, float] | None) -> MPCCWeights:
        if weights is None:
            return self.config.weights
        if isinstance(weights, MPCCWeights):
            return weights
        unknown = set(weights) - {f.name for f in fields(MPCCWeights)}
        if unknown:
            raise ValueError(f"unknown weight(s) {sorted(unknown)}; fields of MPCCWeights are beta1 .. beta6")
        return replace(self.config.weights, **dict(weights))

    def _select_obstacles(self, obstacles: Sequence[ObstacleTrack]) -> list[ObstacleTrack]:
        obs = list(obstacles)
        if len(obs) <= self.config.n_obstacles:
            return obs
        dist = [float(np.min(np.hypot(o.states[:, 0], o.states[:, 1]))) for o in obs]
        return [obs[i] for i in np.argsort(dist)[: self.config.n_obstacles]]

    def _guess(self, shape: ProblemShape, z0: np.ndarray, path: ReferencePath) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        cfg = self.config
        times = cfg.horizon.times
        m = shape.m
        warm = self._warm
        if warm is not None and warm.shape.dts == shape.dts:
            dt = cfg.cycle_dt or cfg.horizon.dts[0]
            _, u = shift_trajectory(times, warm.z, warm.u, dt, times)
            z, u[:, :2] = self._replay(z0, u[:, :2])  # no dynamics gaps
            if warm.shape != shape:  # another obstacle bucket: primal warm start only
                return z, u, None, None
            idx = np.clip(np.searchsorted(times, times[:-1] + dt, side="right") - 1, 0, m - 1)
            per = NX + NU
            lx = warm.lam_x[: m * per].reshape(m, per)[idx].ravel()
            lam_x = np.concatenate([lx, warm.lam_x[m * per :]])
            lam_g = warm.lam_g.reshape(m, -1)[idx].ravel()
            return z, u, lam_x, lam_g
        s = max(z0[2], 0.5) * times
        X, Y, Phi = path.evaluate(s)[:3]
        z = np.column_stack([X, Y, np.full(m + 1, z0[2]), Phi, np.full(m + 1, z0[4]), s])
        z[0] = z0
        return z, np.zeros((m, NU)), None, None

    def _solve(
        self,
        ego: EgoState,
        path: ReferencePath,
        obstacles: Sequence[ObstacleTrack],
        human: HumanInput,
        weights: MPCCWeights,
        t0: float,
    ) -> Plan:
        cfg = self.config
        order = int(np.asarray(path.coeffs).shape[2]) - 1
        chosen = self._select_obstacles(obstacles)
        solver = self.solver(max(order, 1), len(chosen))
        ocp, shape = solver.ocp, solver.ocp.shape
        z0 = clip_initial_state(ego.as_array(), cfg.vehicle)
        obs_data, active = obstacle_params(
            shape, chosen, cfg.ellipse_a_min, cfg.ellipse_b_min, cfg.ellipse_growth, cfg.ellipse_rate
        )
        w_t, w_h = stage_factors(shape.dts, weights.beta5, weights.beta6, cfg.decay_index)
        lbw, ubw, lbg, ubg = self._bounds(ocp, z0, active)
        data = (weights.tracking_vector(), w_t, w_h, (cfg.slack_l1, cfg.slack_l2), obs_data)
        guess = self._guess(shape, z0, path)
        rti = cfg.solver.backend == "rti" and guess[2] is not None  # one SQP step when warm
        iters, best = 0, None
        for attempt in ("first", "rescue", "brake"):
            if attempt == "rescue":  # a rejected real-time iteration: converge from it
                if not rti or best is None:
                    continue
                z, u = ocp.split(best[0].w)
                guess = (z, u, best[0].lam_x, best[0].lam_g)
            elif attempt == "brake":  # a second start that stops before what the first drove through
                if not cfg.retry_from_brake:
                    break
                zb, ub = braking_plan(z0, path, np.asarray(shape.dts), cfg.vehicle, cfg.brake_decel)
                guess = (zb, np.hstack([ub, np.zeros((shape.m, NU - 2))]), None, None)
            one = rti and attempt == "first"
            res, n = self._attempt(solver, path, human, data, guess, (lbw, ubw, lbg, ubg), one)
            iters += n
            ok, slack, z = self._verdict(ocp, res, z0, path, obs_data, active, one)
            if z is not None and (best is None or slack < best[1]):
                best = (res, slack, z)
            if ok:
                best = (res, slack, z)
                break
        if best is None:
            self._warm = None
            return self._fallback(ego, path, obs_data, active, t0, res.status, iters, math.nan, res.cost)
        res, max_slack, z = best
        _, u = ocp.split(res.w)
        self._warm = _WarmStart(shape, z, u, res.lam_x, res.lam_g)
        if not ok:
            return self._fallback(ego, path, obs_data, active, t0, res.status, iters, max_slack, res.cost)
        return Plan(
            times=cfg.horizon.times,
            z=z,
            u=u[:, :2].copy(),
            status="ok",
            solver_status=res.status,
            iterations=iters,
            max_slack=max_slack,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            cost=res.cost,
        )

    def _verdict(
        self, ocp: OCP, res: SolveResult, z0: np.ndarray, path: ReferencePath, obs_data: np.ndarray, active: np.ndarray, one: bool
    ) -> tuple[bool, float, np.ndarray | None]:
        """(accepted, max slack, states) of one solver result.

        A converged SQP/ipopt result is accepted when its slack is below slack_tol.  A single
        real-time iteration is not converged: its inputs are replayed through the model and the
        resulting states must also pass the numpy check of (14), (16) and (17e)."""
        cfg = self.config
        if not np.all(np.isfinite(res.w)):
            return False, math.inf, None
        z, u = ocp.split(res.w)
        slack = float(np.max(u[:, 2:]))
        if not one:
            return res.success and slack <= cfg.slack_tol, slack, z
        z, _ = self._replay(z0, u[:, :2])
        safe = res.success and plan_is_safe(z, path, obs_data, active, cfg.vehicle, cfg.safety_tol, cfg.body_corners)
        return safe and slack <= cfg.slack_tol, slack, z

    def _attempt(
        self, solver: NLPSolver, path: ReferencePath, human: HumanInput, data: tuple, guess: tuple, bounds: tuple, one: bool
    ) -> tuple[SolveResult, int]:
        """Solve from one initial guess; re-select the reference windows while a node left its own."""
        ocp, shape = solver.ocp, solver.ocp.shape
        z, u, lam_x, lam_g = guess
        w0 = ocp.join(z, u)
        iters = 0
        for _ in range(self.config.max_window_resolves + 1):
            windows, cover = select_windows(path, z[:, 5], shape.window, shape.order)
            p = pack_params(shape, path, (human.accel, human.steer), *data, windows)
            res = solver.solve(w0, p, *bounds, lam_x, lam_g, one_iteration=one)
            iters += res.iterations
            if not np.all(np.isfinite(res.w)):
                break
            z, _ = ocp.split(res.w)
            if windows_cover(path, z, cover, shape.vehicle if shape.body_corners else None):
                break
            w0, lam_x, lam_g = res.w, res.lam_x, res.lam_g
        return res, iters

    def _fallback(
        self,
        ego: EgoState,
        path: ReferencePath,
        obs_data: np.ndarray | None,
        active: np.ndarray | None,
        t0: float,
        solver_status: str,
        iters: int,
        max_slack: float,
        cost: float,
    ) -> Plan:
        """Shifted previous plan if it is still safe in numpy, else braking along the path."""
        cfg = self.config
        times, dts = cfg.horizon.times, np.asarray(cfg.horizon.dts)
        z0 = np.nan_to_num(clip_initial_state(ego.as_array(), cfg.vehicle))
        status, z, u = "fallback_brake", None, None
        last = self._last
        if last is not None and last.z.shape == (len(times), NX) and np.all(np.isfinite(last.u)):
            try:
                _, us = shift_trajectory(last.times, last.z, last.u, cfg.cycle_dt or dts[0], times)
                zs, us = self._replay(z0, us)
                if obs_data is not None and plan_is_safe(zs, path, obs_data, active, cfg.vehicle, cfg.safety_tol, cfg.body_corners):
                    status, z, u = "fallback_shifted", zs, us
            except Exception:  # noqa: BLE001, S110 - the fallback itself must not raise
                pass
        if z is None:
            z, u = braking_plan(z0, path, dts, cfg.vehicle, cfg.brake_decel)
        return Plan(
            times=times,
            z=z,
            u=u,
            status=status,
            solver_status=solver_status,
            iterations=iters,
            max_slack=max_slack,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            cost=cost,
        )
