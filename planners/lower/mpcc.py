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
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Literal

import numpy as np

from planners.lower.envelope import (
    EnvelopeConfig,
    Limits,
    envelope_violation,
    follower_floor,
    lead_on_path,
    state_bounds,
)
from planners.lower.fallback import (
    Replay,
    blocked_distance,
    box_margin,
    braking_plan,
    present_margins,
    safety_violation,
    shift_trajectory,
)
from planners.lower.model import NX, yaw_rate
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
    track_axes,
    windows_cover,
)
from planners.lower.solvers import DEADLINE_STOP, STOPPED, NLPSolver, SolveResult, SolverOptions
from planners.poly import piece_index
from planners.types import (
    EgoState,
    Horizon,
    HumanInput,
    ObstacleTrack,
    Plan,
    PlanLevel,
    ReferencePath,
    VehicleParams,
    bounded,
    check_bounds,
    ego_vehicle_field,
)


def lean_slow(estimate: float, sample: float) -> float:
    """A running estimate of a wall time that leans to the slow side: a slower sample raises it at
    once to at least half of it, a faster one lowers it by a fifth of the difference."""
    return max(0.8 * estimate + 0.2 * sample, 0.5 * sample)


@dataclass(frozen=True)
class MPCCWeights:
    """The trajectory planner's coefficients, Table 2 (defaults are the paper's values)."""

    beta1: float = bounded(1.0, min=0.0)  # J_r: contouring error e'_c, eq. (7)
    beta21: float = bounded(0.8, min=0.0)  # J_c: acceleration v_dot, eq. (9)
    beta22: float = bounded(0.8, min=0.0)  # J_c: steering rate delta_dot, eq. (9)
    beta23: float = bounded(0.1, min=0.0)  # J_c: yaw rate phi_dot, eq. (9)
    beta3: float = bounded(0.06, min=0.0)  # J_s: speed error v - v_ref, eq. (10)
    beta41: float = bounded(1.0, min=0.0)  # J_h: acceleration vs. the human's, eq. (11); 0 with beta42 = 0: full automation
    beta42: float = bounded(1.0, min=0.0)  # J_h: steering angle vs. the human's, eq. (11)
    beta5: float = bounded(0.25, min=0.0)  # decay rate of the human term over the horizon, eq. (12)
    beta6: float = bounded(6.0, min=0.0)  # weight of the human term, eq. (12)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"MPCCWeights.{f.name} must be a finite number >= 0, got {v!r}")

    def tracking_vector(self) -> list[float]:
        return [self.beta1, self.beta21, self.beta22, self.beta23, self.beta3, self.beta41, self.beta42]

    @property
    def human_free(self) -> bool:
        """No human term: the automation of Sec. 3.2.1."""
        return self.beta41 == 0.0 and self.beta42 == 0.0 or self.beta6 == 0.0

    def automation(self) -> MPCCWeights:
        return replace(self, beta41=0.0, beta42=0.0)


@dataclass(frozen=True)
class MPCCConfig:
    """Everything the lower level reads; each reading of the paper is a field citing its source."""

    vehicle: VehicleParams = ego_vehicle_field()  # Sec. 4.1.3
    horizon: Horizon = field(default_factory=Horizon)  # Sec. 4.1.1: 10 x 0.1 s + 20 x 0.2 s
    weights: MPCCWeights = field(default_factory=MPCCWeights)  # Table 2
    # Eq. (17a) prints e^{+beta5 k} on J_h, eq. (12) e^{-beta5 k}; we read eq. (12) (docs/design.md).
    # "step": k is the node number; "time": k = t_k / dts[0] (faster decay on the 0.2 s tail).
    decay_index: Literal["step", "time"] = "step"
    terminal_cost: bool = True  # J_r + J_s + yaw-rate term also on z_m (the sum of (17a) stops at m - 1)
    n_obstacles: int = bounded(4, min=1)  # obstacle slots of eq. (16); unused slots are inactive, extra obstacles dropped (farthest first)
    slot_buckets: bool = True  # solve with the smallest of 1, 2, 4, .. slots that holds the obstacles (QP cost grows with slots)
    ellipse_a_min: float | None = bounded(None, gt=0.0)  # a_min of eq. (15); None: the obstacle's length / sqrt(2)
    ellipse_b_min: float | None = bounded(None, gt=0.0)  # b of eq. (15); None: the obstacle's width / sqrt(2)
    ellipse_growth: float = bounded(3.0, gt=0.0)  # the factor 3 of eq. (15)
    ellipse_rate: float = bounded(0.05, gt=0.0)  # the rate 0.05 of eq. (15) [s/m]
    n_circles: int = bounded(4, min=2)  # circles covering the ego, Sec. 3.2.2 / Fig. 7
    body_corners: bool = True  # beyond eq. (14): every body corner inside B_l / B_r (problem.corner_terms)
    # beyond the paper: a margin inside B_l / B_r that absorbs the fitted boundaries' error (about
    # 1 cm, planners.upper.fit) and the accepted slack (slack_tol)
    boundary_margin: float = bounded(0.1, min=0.0, lt=1.0)
    abs_smoothing: float = bounded(1e-3, gt=0.0)  # |phi - Phi'| of eq. (13) as sqrt(d^2 + eps^2) >= |d| (smooth, conservative) [rad]
    path_window: int = bounded(3, min=1)  # reference pieces each node sees (problem.select_windows); 3 keeps the body corners'
    # own reference points (L_v / 2 either side) inside it
    slack_l1: float = bounded(1e4, min=1e2)  # L1 penalty on the per-stage slack of (14) and (16); exact only above the
    # multipliers: at 1e3 the Scenario II loop bought 3 cm of ellipse rather than brake against the human
    slack_l2: float = bounded(1e2, gt=0.0)  # L2 penalty on the same slack
    slack_tol: float = bounded(0.02, gt=0.0, max=0.2)  # slack above this counts as a failed solve [m for (14), ellipse radii for (16)]
    safety_tol: float = bounded(0.02, gt=0.0, max=0.2)  # tolerance of the numpy check of a shifted fallback plan
    # slack and check tolerances rise to what the present state itself leaves (14)/(16), up to this
    # [m, ellipse radii]: a plan no worse than where the ego is passes, none deeper in (0: never;
    # with slack_tol at most 0.2, as for slack_tol alone)
    present_tol: float = bounded(0.1, min=0.0, max=0.18)
    # a plan that needs present_tol keeps its circles no nearer an obstacle's box than this, or than
    # z0's circles are if nearer [m] (fallback.box_margin: the ellipse's inner level sets cut into
    # the box's corners)
    present_clearance: float = bounded(0.1, min=0.0, max=1.0)
    # (17e) is planned this fraction inside lat_max: the simulated car, between the nodes and off the
    # model, went up to 1.8 % past a plan at the bound (stress seed 7100: 0.611 m/s^2 against 0.6)
    lat_margin: float = bounded(0.02, min=0.0, max=0.2)
    brake_decel: float = bounded(5.0, min=2.0, max=20.0)  # deceleration of the braking fallback [m/s^2]
    cycle_dt: float | None = bounded(None, gt=0.0)  # time between solves for the warm-start shift; None: dts[0]
    max_window_resolves: int = bounded(2, min=0)  # re-solves when a node left its reference window
    retry_from_brake: bool = True  # on failure, solve again from the braking plan (a non-convex problem's second start)
    # the fallback chain (PlanLevel): shared -> auto -> safe stop -> shifted plan -> braking plan
    fallback_auto: bool = True  # try the automation solve (beta41 = beta42 = 0) when the shared one fails
    fallback_safe_stop: bool = True  # then a solve that stops within the driving area
    budget_ms: float = bounded(16.0, min=2.0, max=1000.0)  # wall-clock budget of one solve (solvers.Deadline cuts an SQP solve at it)
    # wall: budget_ms (and PlannerConfig.budget_ms) bound a solve, so which level serves depends on the
    # machine's load; iterations: no wall-clock check, only the iteration caps (solver.max_iter,
    # solver.fallback_max_iter, max_window_resolves): the same inputs give the same plan on any machine (sweeps)
    budget: Literal["wall", "iterations"] = "wall"
    # a cycle that starts cold (no previous plan) or follows a fallback may take this many budgets. 1:
    # a solve the deadline cuts goes on next cycle from its iterate, so a rescue spreads over two
    # cycles instead of doubling one (stress seed 7100, 48 episodes: with 2, max 45.8 ms, p99 19.3,
    # 133 fallbacks; with 1, max 24.0, p99 17.0, 132 fallbacks)
    recovery_budget_factor: float = bounded(1.0, min=1.0, max=5.0)
    # a real-time iteration still rejected after its rescue (none fitted, or the deadline cut it) is
    # damped towards the last plan shifted, the largest of these fractions of its step whose replay
    # passes being taken (a backtracking line search whose merit is the replay's check; the full step
    # stays the rule, so no chatter): a full Gauss-Newton step from a shifted guess far from the new
    # optimum overshot (17e) on the late nodes by 1-4 m/s^2 (map-e6mini, lane-keep human, stress seed
    # 45009), and the shifted plan served for up to 13 cycles in a row. () : never damped
    rti_damping: tuple[float, ...] = bounded((0.5, 0.25), gt=0.0, lt=1.0)
    # a real-time iteration whose replay left (14)/(16)/(17e) by at most this (fallback.safety_violation:
    # m, ellipse radii, m/s^2) gets a second step; one that missed by more goes to the converged rescue
    rti_retry_violation: float = bounded(0.25, gt=0.0)
    # The replay of an unconverged iterate (a real-time iteration, a solve its deadline cut) runs its
    # inputs open loop, so its linearisation error grows along the horizon, most at speed: every
    # cycle replans long before the late nodes, and a shifted plan is still checked without the
    # allowance. (The CommonRoad sample at 11-12 m/s, stress seed 12200: with replay_slope 0, 164
    # fallbacks in 2,206 cycles, their replays off the road by 0.5-1 m 2-4 s ahead only; with 0.1, 88
    # in 2,150, and 86 with (17e) given the allowance too.)
    replay_firm_s: float = bounded(1.0, min=0.5)  # the replay keeps (14)/(16) within safety_tol up to this time [s]
    # beyond replay_firm_s a replay may miss (14)/(16) by this much more per second [m, ellipse radii
    # per s]; (17e) holds on the whole horizon (0: the whole horizon within safety_tol)
    replay_slope: float = bounded(0.1, min=0.0, max=0.25)
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)  # anticipation: speed envelope, stop, clearance
    solver: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        if self.budget not in ("wall", "iterations"):
            raise ValueError(f"MPCCConfig.budget must be 'wall' or 'iterations', got {self.budget!r}")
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
        # safety keys: values that would remove a constraint are rejected, naming the key
        if not isinstance(self.boundary_margin, (int, float)) or not 0.0 <= self.boundary_margin < 1.0:
            raise ValueError(f"MPCCConfig.boundary_margin must be in [0, 1) m (a negative margin lets the body "
                             f"leave the road), got {self.boundary_margin!r}")
        if self.slack_l1 < 1e2:
            raise ValueError(f"MPCCConfig.slack_l1 must be >= 100 (a small L1 penalty buys constraint violations "
                             f"instead of braking), got {self.slack_l1!r}")
        if max(self.slack_tol, self.safety_tol) + self.present_tol > 0.2:
            raise ValueError(f"MPCCConfig.slack_tol and safety_tol, each with present_tol, must be <= 0.2 (larger "
                             f"accepts plans that cross a boundary or an ellipse), got {self.slack_tol!r}, "
                             f"{self.safety_tol!r} and {self.present_tol!r}")
        if self.brake_decel < 2.0 or self.brake_decel > -self.vehicle.accel_min:
            raise ValueError(f"MPCCConfig.brake_decel must be in [2, {-self.vehicle.accel_min}] m/s^2, got {self.brake_decel!r}")
        if self.n_obstacles < 1:
            raise ValueError(f"MPCCConfig.n_obstacles must be >= 1 (0 ignores every other vehicle), got {self.n_obstacles!r}")
        if self.n_circles < 2:
            raise ValueError(f"MPCCConfig.n_circles must be >= 2 (one circle does not cover the body), got {self.n_circles!r}")
        if not all(isinstance(a, (int, float)) and 0.0 < a < 1.0 for a in self.rti_damping):
            raise ValueError(f"MPCCConfig.rti_damping must hold fractions of a step in (0, 1), got {self.rti_damping!r}")
        check_bounds(self)  # every other range, as bounded() declares it (budget_ms, recovery_budget_factor, ...)
        stop_time = self.vehicle.speed_max / self.brake_decel
        if sum(self.horizon.dts) < stop_time:
            raise ValueError(f"MPCCConfig.horizon.dts must span at least a stop from full speed at brake_decel "
                             f"({stop_time:.1f} s), got {sum(self.horizon.dts):.2f} s")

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


# an initial guess: (z, u, lam_x, lam_g), the duals None for a primal-only guess
_Guess = tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]
# pack_params' weights, tracking and human factors, slack penalties and obstacle data
_Data = tuple[list[float], np.ndarray, np.ndarray, tuple[float, float], np.ndarray]


PRESENT_EPS = 1e-3  # how much deeper than the present state a plan may be (14)/(16) [m, ellipse radii]


class _Tolerances:
    """One cycle's accepted slack (slack_tol) and numpy-check violation (safety_tol), each raised
    to what the present state z0 itself leaves (14)/(16), up to present_tol: a plan no worse than
    where the ego is passes, and none deeper in. (The base tolerance added on top of z0's let
    every cycle's plan go safety_tol deeper than the last: overtake, stress seed 30002, the ego
    inside a queued car's ellipse crept 0.015 -> 0.036 radii in three cycles and clipped its
    corner.) A plan that needs the raise also keeps its circles no nearer the obstacles' boxes
    than min(z0's distance, present_clearance): inside an ellipse its level sets cut into the
    box's corners, and the shifted plan slid along one, 0.08 radii in, from 0.69 m off the
    queued car's body to contact (the same seed). z0's margins (0.5-1.4 ms of numpy) are
    evaluated only for a value between a base tolerance and the widest, which few cycles see."""

    def __init__(self, cfg: MPCCConfig, margins: Callable[[], tuple[float, float]] | None = None,
                 boxes: Callable[[np.ndarray | None], float] | None = None) -> None:
        self._cfg, self._margins, self._boxes = cfg, margins, boxes
        self._widened: tuple[float, float] | None = None if margins is not None and cfg.present_tol > 0 else (
            cfg.slack_tol, cfg.safety_tol)
        self._clearance: float | None = None

    def _widen(self) -> tuple[float, float]:
        if self._widened is None:
            assert self._margins is not None  # None only with _widened set
            cfg, (bound, ellipse) = self._cfg, self._margins()

            def now(margin: float) -> float:
                return min(cfg.present_tol, max(0.0, margin - bound, -ellipse))

            # PRESENT_EPS: a plan that holds the present state needs its slack to the solver's precision
            self._widened = (max(cfg.slack_tol, now(cfg.boundary_margin) + PRESENT_EPS),
                             max(cfg.safety_tol, now(0.0) + PRESENT_EPS))
        return self._widened

    def _clear(self, z: np.ndarray) -> bool:
        """The plan's circles no nearer the boxes than z0's, or than present_clearance [m]."""
        if self._boxes is None:
            return True
        if self._clearance is None:
            self._clearance = min(self._boxes(None), self._cfg.present_clearance)
        return self._boxes(z) >= self._clearance - PRESENT_EPS

    def slack_ok(self, slack: float, z: np.ndarray) -> bool:
        return slack <= self._cfg.slack_tol or (slack <= self._cfg.present_tol + PRESENT_EPS
                                                and slack <= self._widen()[0] and self._clear(z))

    def safe(self, violation: float, z: np.ndarray) -> bool:
        return violation <= self._cfg.safety_tol or (violation <= self._cfg.present_tol + PRESENT_EPS
                                                     and violation <= self._widen()[1] and self._clear(z))


@dataclass
class _WarmStart:
    shape: ProblemShape
    z: np.ndarray  # (m + 1, 6)
    u: np.ndarray  # (m, 3): inputs and slack
    lam_x: np.ndarray | None  # None: a fallback plan, primal only
    lam_g: np.ndarray | None


@dataclass
class _Attempt:
    """One solve from one initial guess, with its window / envelope re-solves."""

    res: SolveResult
    iterations: int
    z: np.ndarray | None  # the plan's states (replayed for a real-time iteration)
    ok: bool
    slack: float
    why: str  # why it was rejected ("" when ok)
    guess: _Guess | None  # (z, u, lam_x, lam_g) of the last iterate: a warm start for the next level
    violation: float = 0.0  # a real-time iteration's: how far its replay left (14)/(16)/(17e) (fallback.safety_violation)
    one: bool = False  # a single real-time iteration

    @property
    def cut_short(self) -> bool:
        """An SQP solve that stopped before it could converge: a single real-time iteration, or a
        solve its deadline ended; its iterate and duals are where the next cycle goes on."""
        return self.one or self.res.status == DEADLINE_STOP


# The solvers of this process by (shape, options). A solver keeps no state between solves (the warm
# start is the MPCC's), so every MPCC of a process shares it: a second planner costs nothing, and
# a caller may start the builds before it builds the planner (MPCC.start_builds, see
# hmpc_env.policy.start_solver_builds). Weak: a solver lives while some MPCC holds it. One MPCC
# per thread at a time: the solvers' buffers are not for concurrent calls.
_SOLVERS: weakref.WeakValueDictionary[tuple[ProblemShape, SolverOptions], NLPSolver] = weakref.WeakValueDictionary()


class MPCC:
    """The shared-control MPCC of eq. (17) with warm start and fallbacks."""

    def __init__(self, config: MPCCConfig | None = None) -> None:
        self.config = config or MPCCConfig()
        self._solvers: dict[ProblemShape, NLPSolver] = {}
        self._warm: _WarmStart | None = None
        self._last: Plan | None = None
        self._replay = Replay(self.config.horizon.dts, self.config.vehicle)
        self._bound_memo: dict[tuple[ProblemShape, tuple[bool, ...]], tuple[np.ndarray, ...]] = {}
        self._ms_iter = 1.5  # wall time of one SQP iteration, running estimate for the budget [ms]
        self._tol = _Tolerances(self.config)  # this cycle's accepted slack and check violation
        # wall time of what follows the last solve of a cycle that falls back (the damped step, the
        # shifted plan's check, the braking plan), kept free at the budget's end [ms]
        self._ms_tail = 3.0
        # (last plan, z0, its shift) of this cycle's _shifted_last
        self._shifted_memo: tuple[Plan, np.ndarray, tuple[np.ndarray, np.ndarray]] | None = None
        self._ms_floor = 0.0  # wall time of a cycle's part no budget cuts: to its first attempt's end, then a fallback [ms]
        # the last solve's attempts: (level, start, accepted, why rejected, SQP iterations, ms)
        self.trace: list[tuple[PlanLevel, str, bool, str, int, float]] = []

    # ---------------------------------------------------------------- public
    def reset(self) -> None:
        """Forget the previous solution (new episode)."""
        self._warm = None
        self._last = None
        self._shifted_memo = None

    def solver(self, order: int = 3, n_present: int | None = None, defer: bool = False) -> NLPSolver:
        """The solver for reference paths of polynomial ``order`` and n_present obstacles
        (default: the configured number of slots); built on first use (``defer``: see
        :class:`NLPSolver`)."""
        shape = self.config.shape(order, None if n_present is None else self.config.slots(n_present))
        if shape not in self._solvers:
            key = (shape, self.config.solver)
            solver = _SOLVERS.get(key)
            if solver is None:
                solver = _SOLVERS[key] = NLPSolver(build_problem(shape), self.config.solver, defer)
            self._solvers[shape] = solver
        return self._solvers[shape]

    def _buckets(self) -> list[int]:
        """The obstacle slots of every bucket's solver, largest first."""
        return sorted({self.config.slots(n) for n in range(self.config.n_obstacles + 1)}, reverse=True)

    def start_builds(self, order: int = 3, defer_small: bool = False) -> list[NLPSolver]:
        """Every obstacle bucket's solver for paths of polynomial ``order``, their libraries
        building (largest first: it takes longest) without waiting for them. ``defer_small``: on
        a cold cache only the largest builds now, the others for the next run (a first run then
        starts planning after one build, its cycles on the largest, which holds any number of
        obstacles: 5-15 % slower than their own bucket's); not with ``budget="iterations"``,
        whose plans must not depend on what the cache held."""
        defer = defer_small and self.config.budget == "wall"
        return [self.solver(order, n, defer and i > 0) for i, n in enumerate(self._buckets())]

    def _ready_solver(self, order: int, n_present: int) -> NLPSolver:
        """The solver of n_present obstacles' bucket or, while its library is deferred, the
        smallest larger bucket's that is there (its extra slots inactive); with
        ``budget="iterations"`` always its own (built now if need be: the plan must not depend on
        what the cache held)."""
        wanted = self.solver(order, n_present)
        if not wanted.ready and self.config.budget == "wall":
            larger = [self.solver(order, n) for n in reversed(self._buckets()) if n > wanted.ocp.shape.n_obstacles]
            wanted = next((s for s in larger if s.ready), wanted)
        return wanted.wait()

    def prepare(self, order: int = 3, defer_small: bool = False) -> list[NLPSolver]:
        """Build (and on a fresh machine compile) every obstacle bucket's solver for paths of
        polynomial ``order`` now (``defer_small``: see :meth:`start_builds`), and run each once
        on a straight road: no later ``solve`` pays for building, loading the library or a
        first call's allocations (tens of ms)."""
        from planners.lower.paths import straight_path

        solvers = [s for s in self.start_builds(order, defer_small) if s.ready]  # building in parallel
        for s in solvers:
            s.wait()  # before any solve: the SQP time estimate must not count a build
        solvers.sort(key=lambda s: s.ocp.shape.n_obstacles)
        sizes = [s.ocp.shape.n_obstacles for s in solvers]
        path = straight_path(120.0, 2.0, -2.0, v_ref=8.0, order=order)
        far = np.tile([60.0, -30.0, 0.0, 0.0], (self.config.horizon.m + 1, 1))
        for n in sizes:
            self.reset()
            tracks = [ObstacleTrack(ident=i, length=4.5, width=1.8, states=far + [0.0, -10.0 * i, 0.0, 0.0])
                      for i in range(n)]
            self.solve(EgoState(v=5.0), path, tracks, HumanInput(), budget_ms=1000.0)
        self.reset()
        return solvers

    def solve(
        self,
        ego: EgoState,
        path: ReferencePath,
        obstacles: Sequence[ObstacleTrack] = (),
        human: HumanInput | None = None,
        weights: MPCCWeights | Mapping[str, float] | None = None,
        limits: Limits | None = None,
        budget_ms: float | None = None,
        auto_weights: MPCCWeights | None = None,
    ) -> Plan:
        """One cycle of eq. (17) in the ego frame, through the fallback chain of
        :class:`planners.types.PlanLevel`: the shared-control solve (or the automation solve when
        ``weights`` have no human term), the automation solve warm-started from the failed one, a
        safe-stop solve, the previous plan shifted, a braking plan. Each level is tried only when
        the one before fails, and no SQP solve starts that would end past ``budget_ms`` (default
        ``config.budget_ms``; with ``config.budget == "iterations"`` only the iteration caps
        bound the solves). ``auto_weights``: the automation level's weights (default:
        ``weights`` without J_h). Never raises."""
        t0 = time.perf_counter()
        human = human or HumanInput()
        limits = limits or Limits()
        budget = self.config.budget_ms if budget_ms is None else budget_ms
        try:
            plan = self._chain(ego, path, obstacles, human, self._weights(weights), limits, t0, budget, auto_weights)
        except Exception as exc:  # noqa: BLE001 - the planner must always return a command
            self._warm = None
            plan = self._fallback(ego, path, None, None, t0, f"error: {type(exc).__name__}: {exc}", 0, math.nan, math.nan)
        self._last = plan
        return plan

    @property
    def floor_ms(self) -> float:
        """What a solve takes at the least, as measured so far: its set-up and first attempt (one
        real-time iteration, warm), which no budget cuts, then the fallback that may follow [ms];
        0 until a warm real-time iteration ran (the ``sqp`` backend's first solve is cut by the deadline)."""
        return self._ms_floor

    # ---------------------------------------------------------------- internals
    def _bounds(self, ocp: OCP, z0: np.ndarray, active: np.ndarray, nodes: dict[str, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """lbw, ubw, lbg, ubg; memoised per shape and activity pattern (only z_0 and the
        per-node bounds of :func:`planners.lower.envelope.state_bounds` change)."""
        key = (ocp.shape, tuple(bool(a) for a in active))
        inf = self.config.solver.qp_inf
        if key not in self._bound_memo:
            self._bound_memo[key] = ocp.variable_bounds(np.zeros(NX), inf) + ocp.constraint_bounds(
                active, inf, 1.0 - self.config.lat_margin)
        lbw, ubw, lbg, ubg = self._bound_memo[key]
        lbw, ubw = lbw.copy(), ubw.copy()
        lbw[:NX] = ubw[:NX] = z0
        if nodes is not None:
            per = NX + NU
            k = np.arange(1, ocp.shape.m + 1) * per
            ubw[k + 2] = np.minimum(ubw[k + 2], np.minimum(nodes["v_hi"][1:], inf))
            ubw[k + 5] = np.minimum(ubw[k + 5], np.minimum(nodes["s_hi"][1:], inf))
            lbw[k + 5] = np.maximum(lbw[k + 5], nodes["s_lo"][1:])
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
            if warm.shape != shape or warm.lam_x is None or warm.lam_g is None:  # another obstacle bucket, or a fallback plan: primal only
                return z, u, None, None
            idx = piece_index(times, times[:-1] + dt)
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

    def _chain(
        self,
        ego: EgoState,
        path: ReferencePath,
        obstacles: Sequence[ObstacleTrack],
        human: HumanInput,
        weights: MPCCWeights,
        limits: Limits,
        t0: float,
        budget_ms: float,
        auto_weights: MPCCWeights | None = None,
    ) -> Plan:
        cfg = self.config
        order = int(np.asarray(path.coeffs).shape[2]) - 1
        # a follower's distance is its own duty: it bounds no plan (a recorded follower, which does
        # not react, made every plan that kept ahead of it infeasible, and the braking fallback got
        # the ego rear-ended); it still counts for the upper level's J_dynamic
        chosen = self._select_obstacles([o for o in obstacles if not o.follower])
        t_build = time.perf_counter()
        solver = self._ready_solver(max(order, 1), len(chosen))  # built on first use: not part of the budget
        built = time.perf_counter() - t_build
        # a cold cycle or one after a fallback (a streak) gets the recovery budget
        streak = self._warm is None or (self._last is not None and not self._last.status.solved)
        if streak:
            budget_ms *= cfg.recovery_budget_factor
        # the solves end early enough for the fallback levels to run within the budget after them
        deadline = t0 + 1e-3 * (budget_ms - self._ms_tail) + built
        if cfg.budget == "iterations":  # deterministic: every check against the deadline passes
            deadline = math.inf
        ocp, shape = solver.ocp, solver.ocp.shape
        z0 = clip_initial_state(ego.as_array(), cfg.vehicle)
        obs_data, active = obstacle_params(
            shape, chosen, cfg.ellipse_a_min, cfg.ellipse_b_min, cfg.ellipse_growth, cfg.ellipse_rate
        )
        def semi_axis(ob: ObstacleTrack) -> np.ndarray:
            return track_axes(ob, ob.states, cfg.ellipse_a_min, cfg.ellipse_b_min, cfg.ellipse_growth, cfg.ellipse_rate)[0]

        if cfg.envelope.enabled and limits.lead is None:
            limits = replace(limits, lead=lead_on_path(path, chosen, cfg.vehicle, semi_axis))
        if cfg.envelope.enabled and cfg.envelope.follower_floor and limits.follower is None:
            limits = replace(limits, follower=follower_floor(path, obstacles, cfg.vehicle, cfg.envelope.follower_gap))
        clear = limits.must_clear(float(z0[2]), cfg.envelope.decel) if cfg.envelope.enabled else None
        if clear is not None and limits.blocker is None and np.any(active):
            limits = replace(limits, blocker=blocked_distance(path, obs_data, active, cfg.vehicle, cfg.n_circles, clear))
        dts = np.asarray(shape.dts)
        levels = [PlanLevel.AUTO if weights.human_free else PlanLevel.SHARED]
        if cfg.fallback_auto and levels[0] is PlanLevel.SHARED:
            levels.append(PlanLevel.AUTO)
        if cfg.fallback_safe_stop:
            levels.append(PlanLevel.SAFE_STOP)
        warm = self._guess(shape, z0, path)
        # what the ego's present state already needs in (14) / (16) (stopped by a braking plan just
        # inside a parked car's ellipse, say): a plan is accepted no worse than that, up to
        # present_tol, or no plan ever passed again and the braking fallback served until the
        # episode ended (overtake, aggressive human, stress seed 7103: 464 of 500 cycles)
        boxes = np.ones((shape.n_obstacles, 2))  # (length, width) per slot, as obstacle_params fills them
        for i, o in enumerate(chosen[: shape.n_obstacles]):
            boxes[i] = o.length, o.width

        def box_margin_of(z: np.ndarray | None) -> float:  # z None: z0 against the predictions at node 1
            nodes, data = (z0[None], obs_data[:, :1]) if z is None else (z[1:], obs_data)
            return box_margin(nodes, data, active, boxes, cfg.vehicle, cfg.n_circles)

        self._tol = _Tolerances(cfg, lambda: present_margins(z0, path, obs_data, active, cfg.vehicle,
                                                             cfg.body_corners, cfg.n_circles), box_margin_of)
        brake_guess = None
        brake_plan: tuple[np.ndarray, np.ndarray, bool] | None = None
        iters, failed, last = 0, None, None
        t_solved = time.perf_counter()  # when the last solve of this cycle ended: the tail starts there
        self.trace = []

        def solve_from(kind: str, start: _Guess, one_step: bool, short_solve: bool = False) -> _Attempt:
            """One attempt at this level (lpath, data, level: the loop's), timed into the trace."""
            nonlocal t_solved
            t_a = time.perf_counter()
            res = self._attempt(solver, lpath, human, data, start, z0, obs_data, active, limits, level, one_step,
                                deadline, short_solve)
            t_solved = time.perf_counter()
            self.trace.append((level, kind, res.ok, res.why, res.iterations, 1e3 * (t_solved - t_a)))
            return res

        for level in levels:
            w = weights if level is PlanLevel.SHARED else (auto_weights or weights.automation())
            lpath = replace(path, v_ref=0.0) if level is PlanLevel.SAFE_STOP else path
            w_t, w_h = stage_factors(dts, w.beta5, w.beta6, cfg.decay_index)
            data: _Data = (w.tracking_vector(), w_t, w_h, (cfg.slack_l1, cfg.slack_l2), obs_data)
            # initial guesses: the shifted last plan for the first level, the failed level's iterate and
            # duals for the automation solve; then (a non-convex problem's second start) the braking plan,
            # which stops before what the first drove through; only the braking plan for the safe stop
            starts: list[_Guess | None] = []
            if level is levels[0]:
                starts.append(warm)
            elif level is PlanLevel.AUTO and failed is not None:
                starts.append(failed)
            if level is PlanLevel.SAFE_STOP or cfg.retry_from_brake:
                starts.append(None)
            for guess in starts:
                first = level is levels[0] and guess is warm
                one = first and cfg.solver.backend == "rti" and self._warm is not None  # warm: one SQP step
                short = level is not levels[0]  # a fallback level's solve is short (SolverOptions.fallback_max_iter)
                n_exp = 1 if one else (cfg.solver.fallback_max_iter if short else
                                       3 if guess is not None and guess[2] is not None else cfg.solver.max_iter)
                if not first and time.perf_counter() + 1e-3 * self._expected_ms(n_exp) > deadline:
                    continue  # over budget: hand over to the next level
                if guess is None:
                    if brake_guess is None:
                        zb, ub, hard = braking_plan(z0, path, dts, cfg.vehicle, cfg.brake_decel,
                                                    obstacle_data=obs_data, active=active, n_circles=cfg.n_circles)
                        brake_plan = (zb, ub, hard)
                        brake_guess = (zb, np.hstack([ub, np.zeros((shape.m, NU - 2))]), None, None)
                    guess = brake_guess
                kind = "rti" if one else ("warm" if first else ("brake" if guess is brake_guess else "failed"))
                out = solve_from(kind, guess, one, short)
                if one:  # a warm real-time iteration: what every cycle spends (a cold or full solve is cut by the deadline)
                    self._ms_floor = lean_slow(self._ms_floor, 1e3 * (time.perf_counter() - t0 - built) + self._ms_tail)
                if one and out.why == "unsafe replay" and out.guess is not None and \
                        out.violation <= cfg.rti_retry_violation and \
                        time.perf_counter() + 1e-3 * self._expected_ms(1) <= deadline:
                    # a second real-time iteration from the first's iterate and duals: the replay of a
                    # single step often misses (14)/(16)/(17e) by the linearisation error only, which
                    # one more step removes at a fraction of a converged rescue's cost (a step that missed
                    # by more went astray: the rescue gets the time)
                    iters += out.iterations
                    out = solve_from("rti2", out.guess, True)
                # a rejected real-time iteration is converged from at the same level, when two SQP
                # iterations still fit: the deadline cuts the rescue, and one cut goes on next cycle from
                # its iterate (the fallback serves meanwhile), so a rescue never waits for a cycle with
                # room for all its iterations (under CPU load the shifted plan served until the car crawled)
                if one and not out.ok and out.guess is not None and \
                        time.perf_counter() + 1e-3 * self._expected_ms(2) <= deadline:
                    iters += out.iterations
                    out = solve_from("rescue", out.guess, False)
                if one and not out.ok and out.guess is not None and cfg.rti_damping:
                    # no rescue fitted, or it was cut short: a shorter step (two replays and checks, 1-2 ms
                    # beside CommonRoad's obstacles; part of the tail when it fails too)
                    t_a = time.perf_counter()
                    out = self._damped(ocp, guess, out, path, z0, obs_data, active)
                    self.trace.append((level, "damped", out.ok, out.why, 0, 1e3 * (time.perf_counter() - t_a)))
                iters += out.iterations
                last = out
                if out.ok:
                    assert out.z is not None  # an accepted attempt has states
                    _, u = ocp.split(out.res.w)
                    z = self._first_step_within_rollover(z0, out.z, u, path, obs_data, active)
                    self._warm = _WarmStart(shape, z, u, out.res.lam_x, out.res.lam_g)
                    return Plan(times=cfg.horizon.times, z=z, u=u[:, :2].copy(), status=level,
                                solver_status=out.res.status, iterations=iters, max_slack=out.slack,
                                solve_ms=(time.perf_counter() - t0) * 1e3, cost=out.res.cost)
                if out.guess is not None:
                    failed = out.guess
        why = "over budget" if last is None else f"{last.res.status}; rejected: {last.why}"
        plan = self._fallback(ego, path, obs_data, active, t0, why, iters,
                              math.nan if last is None else last.slack, math.nan if last is None else last.res.cost,
                              brake_plan)
        # the tail: the damped step's replays, the shifted check, the braking plan (its five rollouts
        # when the first collides: 2-3 ms beside an obstacle). A tail that made the braking plan is the
        # full cost and raises the estimate at once (one that reused the chain's braking plan says
        # less); the first solve of the next cycle ends that much before the budget's end (reserving
        # the fallback alone, the damped step's ~1 ms ran past it: CommonRoad cells at p99 20-24 ms)
        ms = 1e3 * (time.perf_counter() - t_solved)
        self._ms_tail = max(0.9 * self._ms_tail + 0.1 * ms, ms if brake_plan is None else 0.0)
        if last is not None and last.guess is not None and last.cut_short:
            # a solve the deadline cut short, or a real-time iteration with no time left for its rescue,
            # goes on next cycle from its iterate and duals (a real-time iteration's idea; its slack
            # says nothing yet): restarted from the fallback plan,
            # a rescue that needs more than one cycle's time never converged, and the shifted plan
            # served until the car crawled (left-turn, drift human, seed 7103, traffic 6: each restart's
            # first step went as far astray as the last, 76 fallbacks in 350 cycles; going on: 33)
            self._warm = _WarmStart(shape, *last.guess)
        else:
            # the next cycle starts from the fallback plan (primal only): a cold start would drive
            # into what the failed solve could not avoid and fail again
            self._warm = _WarmStart(shape, plan.z, np.hstack([plan.u, np.zeros((shape.m, NU - 2))]), None, None)
        return plan

    def _first_step_within_rollover(self, z0: np.ndarray, z: np.ndarray, u: np.ndarray, path: ReferencePath,
                                    obs_data: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The accepted plan's states, its first steering step (``u[0, 0]``, changed in place)
        shortened so that node 1, the state the command reaches, keeps (17e) exactly: a plan is
        accepted within the solver's and the replay's tolerances (slack_tol, safety_tol), and the
        car reached 0.601-0.607 m/s^2 under such plans (stress seeds 45009, 47000, 49002). The states
        are replayed; the shortened plan is kept when it keeps (14)/(16) within the check's
        tolerance or no worse than the accepted plan (a converged plan is accepted on its slack).
        Later nodes' (17e) stays the accepted plan's: a shorter first step moves them by far less
        than its tolerance."""
        cfg, veh = self.config, self.config.vehicle
        dt = float(cfg.horizon.dts[0])
        v1 = float(z[1, 2])
        if abs(v1 * yaw_rate(v1, z[1, 4], veh)) <= veh.lat_max or v1 < 0.1:
            return z
        bound = math.atan(veh.lat_max * veh.wheelbase / v1**2) * (1.0 - 1e-6)
        tried = u.copy()
        tried[0, 0] = (math.copysign(bound, z[1, 4]) - z0[4]) / dt
        zs, tried[:, :2] = self._replay(z0, tried[:, :2])
        # (14)/(16) only: node 1's (17e) is what changed
        shortened = self._violation(zs, path, obs_data, active, replayed=True, rollover=False)
        if not (self._tol.safe(shortened, zs)
                or shortened <= self._violation(z, path, obs_data, active, replayed=True, rollover=False) + PRESENT_EPS):
            return z  # the shorter step would take a later node out of (14)/(16): no worse than accepted
        u[0, 0] = tried[0, 0]
        return zs

    def _shifted_last(self, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The last cycle's plan shifted by one cycle and replayed from ``z0``: (states, inputs),
        or None without a finite last plan of this horizon."""
        cfg = self.config
        times, last = cfg.horizon.times, self._last
        if last is None or last.z.shape != (len(times), NX) or not np.all(np.isfinite(last.u)):
            return None
        memo = self._shifted_memo  # the damped step and the fallback of one cycle ask for the same plan
        if memo is not None and memo[0] is last and np.array_equal(memo[1], z0):
            return memo[2]
        _, us = shift_trajectory(last.times, last.z, last.u, cfg.cycle_dt or cfg.horizon.dts[0], times)
        shifted = self._replay(z0, us)
        self._shifted_memo = (last, z0.copy(), shifted)
        return shifted

    def _damped(self, ocp: OCP, start: _Guess, out: _Attempt, path: ReferencePath, z0: np.ndarray,
                obs_data: np.ndarray, active: np.ndarray) -> _Attempt:
        """The rejected real-time iteration ``out`` shortened towards the last plan shifted (the
        plan that served; else the guess ``start``) by the fractions MPCCConfig.rti_damping: the
        longest step whose replay keeps (14)/(16)/(17e) and whose slack passes, as an accepted
        attempt (duals: the full step's); else ``out`` unchanged."""
        cfg = self.config
        assert out.guess is not None  # the caller checks it
        u_step = out.guess[1]
        shifted = self._shifted_last(z0)
        u_start = start[1] if shifted is None else np.hstack([shifted[1], np.zeros((len(u_step), u_step.shape[1] - 2))])
        for alpha in cfg.rti_damping:
            u = u_start + alpha * (u_step - u_start)
            z, u[:, :2] = self._replay(z0, u[:, :2])
            slack = float(np.max(u[:, 2:]))
            violation = self._violation(z, path, obs_data, active, replayed=True)
            if self._tol.slack_ok(slack, z) and self._tol.safe(violation, z):
                res = replace(out.res, w=ocp.join(z, u), status=f"{out.res.status}; step x{alpha:g}")
                return _Attempt(res, out.iterations, z, True, slack, "", (z, u, res.lam_x, res.lam_g), violation, True)
        return out

    def _expected_ms(self, iterations: int) -> float:
        """A guess of an attempt's wall time from the SQP iterations it may take and the time per
        iteration measured so far (a running estimate leaning to the slow side)."""
        return self._ms_iter * iterations

    def _record_ms(self, ms: float, iterations: int) -> None:
        self._ms_iter = lean_slow(self._ms_iter, ms / max(iterations, 1))

    def _violation(self, z: np.ndarray, path: ReferencePath, obs_data: np.ndarray, active: np.ndarray,
                   replayed: bool = False, rollover: bool = True) -> float:
        """fallback.safety_violation of states ``z`` with this MPCC's vehicle and body; ``replayed``:
        an unconverged iterate's replay, with the late nodes' allowance (MPCCConfig.replay_slope)."""
        cfg = self.config
        return safety_violation(z, path, obs_data, active, cfg.vehicle, cfg.body_corners, cfg.n_circles,
                                self._replay_allowance() if replayed else 0.0, rollover)

    def _replay_allowance(self) -> np.ndarray:
        """What a replay may leave (14)/(16) by at nodes 1..m (MPCCConfig.replay_slope)."""
        cfg = self.config
        return cfg.replay_slope * np.maximum(np.asarray(cfg.horizon.times)[1:] - cfg.replay_firm_s, 0.0)

    def _verdict(
        self, ocp: OCP, res: SolveResult, z0: np.ndarray, path: ReferencePath, obs_data: np.ndarray, active: np.ndarray, one: bool
    ) -> tuple[bool, float, np.ndarray | None, float]:
        """(accepted, max slack, states, the replay's violation) of one solver result.

        A converged SQP/ipopt result is accepted when its slack is below slack_tol.  A single
        real-time iteration, or a solve stopped short (its cap or deadline) and not within accept_pr,
        is not converged: its inputs are replayed through the model and the resulting states must
        also pass the numpy check of (14), (16) and (17e)."""
        if not np.all(np.isfinite(res.w)):
            return False, math.inf, None, math.inf
        z, u = ocp.split(res.w)
        slack = float(np.max(u[:, 2:]))
        slack_ok = self._tol.slack_ok(slack, z)
        # an SQP solve its cap or deadline stopped short of accept_pr is an unconverged iterate like a
        # real-time iteration's, and judged the same way (a rescue the deadline cut after 2 iterations
        # was rejected, though its replay kept (14)/(16)/(17e) as well as the one iteration it began from)
        cut = not one and not res.success and res.status in STOPPED
        if not (one or cut):
            return res.success and slack_ok, slack, z, 0.0
        z, _ = self._replay(z0, u[:, :2])
        violation = self._violation(z, path, obs_data, active, replayed=True)
        return (res.success or cut) and self._tol.safe(violation, z) and slack_ok, slack, z, violation

    def _attempt(
        self, solver: NLPSolver, path: ReferencePath, human: HumanInput, data: _Data, guess: _Guess, z0: np.ndarray,
        obs_data: np.ndarray, active: np.ndarray, limits: Limits, level: PlanLevel, one: bool, deadline: float,
        short: bool = False,
    ) -> _Attempt:
        """Solve from one initial guess; solve again (within the budget) while a node left its
        reference window or the plan left the speed envelope taken at the guess's distances."""
        cfg = self.config
        ocp, shape = solver.ocp, solver.ocp.shape
        z, u, lam_x, lam_g = guess
        w0 = ocp.join(z, u)
        times = cfg.horizon.times
        safe_stop = level is PlanLevel.SAFE_STOP
        iters, why = 0, "budget"
        for _ in range(cfg.max_window_resolves + 1):
            nodes = state_bounds(path, cfg.vehicle, cfg.envelope, limits, times, float(z0[2]), z[:, 5], safe_stop)
            if safe_stop:
                nodes["v_hi"][-1] = 0.0  # at rest by the horizon's end (5 s: enough from any speed)
            bounds = self._bounds(ocp, z0, active, nodes)
            windows, cover = select_windows(path, z[:, 5], shape.window, shape.order)
            p = pack_params(shape, path, (human.accel, human.steer), *data, windows)
            t_start = time.perf_counter()
            res = solver.solve(w0, p, *bounds, lam_x, lam_g, one_iteration=one, short=short, deadline=deadline)
            self._record_ms(1e3 * (time.perf_counter() - t_start), res.iterations)
            iters += res.iterations
            ok, slack, zs, violation = self._verdict(ocp, res, z0, path, obs_data, active, one)
            if zs is None:
                return _Attempt(res, iters, None, False, slack, "not finite", None)
            z, uu = ocp.split(res.w)
            nxt = (z, uu, res.lam_x, res.lam_g)
            covered = windows_cover(path, z, cover, shape.vehicle if shape.body_corners else None)
            inside = envelope_violation(path, cfg.vehicle, cfg.envelope, limits, z, float(z0[2]), times) <= cfg.envelope.tol
            if not ok:
                why = "slack" if not self._tol.slack_ok(slack, z) else ("unsafe replay" if one else "not converged")
                return _Attempt(res, iters, zs, False, slack, why, nxt, violation, one)
            if (covered and inside) or one:  # a real-time iteration's replay passed the numpy check on the whole path
                return _Attempt(res, iters, zs, True, slack, "", nxt)
            why = "window" if not covered else "envelope"
            if time.perf_counter() + 1e-3 * self._expected_ms(2) > deadline:
                break
            w0, lam_x, lam_g = res.w, res.lam_x, res.lam_g
        assert zs is not None  # the loop returned on None
        if why == "window" and inside and self._tol.safe(self._violation(zs, path, obs_data, active), zs):
            # the windows kept moving between two local solutions (a car ahead: follow or pass);
            # the plan satisfies (14), (16) and (17e) on the whole path in numpy: accept it
            return _Attempt(res, iters, zs, True, slack, "", nxt)
        return _Attempt(res, iters, zs, False, slack, why, nxt)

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
        brake: tuple[np.ndarray, np.ndarray, bool] | None = None,
    ) -> Plan:
        """Shifted previous plan if it is still safe in numpy, else braking along the path
        (``brake``: the braking plan of this cycle, when the chain already made it)."""
        cfg = self.config
        times, dts = cfg.horizon.times, np.asarray(cfg.horizon.dts)
        z0 = np.nan_to_num(clip_initial_state(ego.as_array(), cfg.vehicle))
        status, z, u, hard = PlanLevel.BRAKE, None, None, False
        try:
            shifted = self._shifted_last(z0)
            if shifted is not None and obs_data is not None and active is not None and \
                    self._tol.safe(self._violation(shifted[0], path, obs_data, active), shifted[0]):
                status, (z, u) = PlanLevel.SHIFTED, shifted
        except Exception:  # noqa: BLE001, S110 - the fallback itself must not raise
            pass
        if z is None or u is None:  # both or neither
            z, u, hard = brake if brake is not None else braking_plan(
                z0, path, dts, cfg.vehicle, cfg.brake_decel, obstacle_data=obs_data, active=active, n_circles=cfg.n_circles)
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
            obstacle_brake=hard,
        )
