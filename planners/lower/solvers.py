"""Solver backends for the OCP of :mod:`planners.lower.problem`.

* ``"sqp"``: CasADi ``sqpmethod`` with the Gauss-Newton Hessian of the sum-of-squares cost and
  the structure-exploiting QP solver hpipm (stage-wise variables, dimensions N/nx/nu/ng).
* ``"rti"``: the same with one SQP iteration per warm-started call (real-time iteration);
  the shifted previous solution carries the convergence over the cycles.  Cold starts, and
  iterates the caller rejects, get the full SQP (``solve(..., one_iteration=False)``).
  The one iteration takes the full Gauss-Newton step, without sqpmethod's line search
  (``SolverOptions.rti_line_search``): see that field.
* ``"ipopt"``: interior point with the exact Hessian, primal-dual warm start: slower, robust.

Each backend's NLP functions are generated as C and compiled once (:mod:`codegen`); without
a compiler they run in CasADi's virtual machine (one warning says so).  :meth:`NLPSolver.solve` never raises.
"""
from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from planners.lower.codegen import start_library
from planners.lower.problem import OCP, gauss_newton_hessian
from planners.types import bounded

BACKENDS = ("sqp", "rti", "ipopt")
DEADLINE_STOP = "User_Requested_Stop"  # the status of an SQP solve its Deadline ended
STOPPED = ("Maximum_Iterations_Exceeded", DEADLINE_STOP)  # an SQP solve cut short by its cap or its deadline
SQP_FUNCTIONS = ("nlp_fg", "nlp_jac_fg", "nlp_grad")
IPOPT_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")


@dataclass(frozen=True)
class SolverOptions:
    """How the OCP is solved (separate from what is solved)."""

    backend: Literal["sqp", "rti", "ipopt"] = "sqp"  # sqpmethod + hpipm, its real-time iteration, or ipopt
    max_iter: int = bounded(8, min=1)  # SQP iterations per full solve (also "rti"'s cold starts and rescues)
    tol_pr: float = bounded(1e-5, gt=0.0)  # sqpmethod primal tolerance
    tol_du: float = bounded(0.1, gt=0.0)  # sqpmethod dual tolerance; over the Scenario II loop the first command stays within
    # 1e-4 m/s^2 and 5e-5 rad of a tol_du = 1e-5 solve, with 2.5 instead of 3-4 Gauss-Newton iterations
    accept_pr: float = bounded(1e-3, gt=0.0)  # an SQP iterate that hit max_iter is accepted below this infeasibility
    qp_inf: float = bounded(1e4, gt=0.0)  # hpipm turns infinite bounds into boxes of this size (docs/design.md)
    qp_mode: Literal["speed_abs", "speed", "balance", "robust"] = "robust"  # hpipm mode
    qp_iter_max: int = bounded(50, min=1)
    qp_tol: float | None = bounded(1e-5, gt=0.0)  # hpipm res_g/b/d/m_max (None: the mode's tighter defaults): inexact QPs in the SQP;
    # over Scenario II the command moved < 4e-4 rad, the solve got ~10 % faster (11 -> 9 IPM iterations)
    qp_warm_start: int = bounded(0, min=0, max=2)  # hpipm warm_start: 0 cold, 1 primal guess, 2 primal-dual
    # The real-time iteration's single step is the full QP step, as in RTI schemes (the caller replays
    # its inputs and checks the plan, so no merit function is needed). With sqpmethod's line search
    # the Armijo test on its L1 merit often failed for the steps from the shifted guess (their
    # dynamics gaps are 4-8e-3) and after its 3 trials (1, 0.8, 0.64) 0.64 of the step was taken:
    # after the step in Scenario III every other cycle stopped short, 0.35 deg from the converged
    # command, and the applied steering reversed every step (38 times in 4 s over 1 deg).
    # True restores the line search.
    rti_line_search: bool = False
    # SQP iterations of a fallback level's solve (automation, safe stop; MPCC's chain): a short
    # solve that fails hands over to the next level within the cycle's budget instead of spending it
    fallback_max_iter: int = bounded(4, min=1)
    ipopt_tol: float = bounded(1e-4, gt=0.0)
    ipopt_max_iter: int = bounded(100, min=1)
    codegen: bool = True  # generated C, compiled once and cached on disk
    cache_dir: str | None = None  # default $HMPC_CACHE_DIR or ~/.cache/hmpc
    compile_flags: tuple[str, ...] = ("-O1",)
    # A library not yet cached is first built with these (gcc -O0: ~1 s instead of ~3 s of CPU per library,
    # cycles ~10-20 % slower) and the compile_flags one in a detached niced process, used from the next
    # run on. None: build with compile_flags at once.
    quick_flags: tuple[str, ...] | None = ("-O0",)

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"SolverOptions.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.fallback_max_iter < 1:
            raise ValueError(f"SolverOptions.fallback_max_iter must be >= 1, got {self.fallback_max_iter}")
        if self.max_iter < 1:
            raise ValueError(f"SolverOptions.max_iter must be >= 1, got {self.max_iter}")
        if self.qp_mode not in ("speed_abs", "speed", "balance", "robust"):
            raise ValueError(f"SolverOptions.qp_mode is not an hpipm mode: {self.qp_mode!r}")


@dataclass(frozen=True)
class SolveResult:
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    success: bool
    status: str
    iterations: int
    cost: float
    compiled: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


class Deadline(ca.Callback):
    """sqpmethod's ``iteration_callback``: ends the solve (status ``User_Requested_Stop``) before an
    iteration that would end past :attr:`at` (``time.perf_counter`` seconds; inf: never), judging an
    iteration by the last one's duration. The first step is always taken. Without it a solve ran
    all its ``max_iter`` iterations whatever the budget: a cold start inside an obstacle's ellipse,
    whose QPs take ~10 ms each, took 80 ms."""

    def __init__(self, nw: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nw, "lam_x": nw, "g": ng, "lam_g": ng, "f": 1}
        self.at = math.inf
        self._last: float | None = None
        self.construct("deadline", {})

    def arm(self, at: float) -> None:
        self.at, self._last = at, None

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(n) if n else ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[ca.DM]) -> list[int]:
        now = time.perf_counter()
        last, self._last = self._last, now
        return [int(last is not None and now + (now - last) > self.at)]


class NLPSolver:
    """One CasADi nlpsol for one OCP and one backend.

    With ``codegen`` the constructor only starts the library's build (:func:`codegen.start_library`,
    on a thread pool): construct several solvers, then :meth:`wait` for them, and their libraries
    compile in parallel. :meth:`solve` and :attr:`compiled` wait when still building. ``defer``:
    a library not cached yet is left to the detached build for the next run; such a solver is not
    :attr:`ready`, and :meth:`wait` builds it here after all."""

    def __init__(self, ocp: OCP, options: SolverOptions, defer: bool = False) -> None:
        self.ocp = ocp
        self.options = options
        self._compiled = False
        self._pending = None
        self._deferred: tuple[Any, ...] | None = None
        nlp = {"x": ocp.w, "p": ocp.p, "f": ocp.f, "g": ocp.g}
        self._deadline = Deadline(ocp.nw, len(ocp.lbg)) if options.backend != "ipopt" else None
        self._opts = self._nlpsol_options()
        self._name = f"mpcc_{options.backend}"
        self._plugin = "ipopt" if options.backend == "ipopt" else "sqpmethod"
        solver = ca.nlpsol(self._name, self._plugin, nlp, self._opts)
        if options.codegen:
            oracle = ca.Function("nlp", [ocp.w, ocp.p], [ocp.f, ocp.g], ["x", "p"], ["f", "g"])
            names = IPOPT_FUNCTIONS if self._plugin == "ipopt" else SQP_FUNCTIONS
            funcs = [oracle] + [solver.get_function(n) for n in names]
            if self._plugin == "sqpmethod":
                funcs.append(gauss_newton_hessian(ocp))
            build = functools.partial(start_library, f"mpcc_{self._plugin}", funcs, options.compile_flags,
                                      options.cache_dir, quick_flags=options.quick_flags)
            future = build(defer=defer)
            if future is None:
                self._deferred = (build, nlp, solver)
            else:
                self._pending = (future, nlp, solver)
        else:
            self._finish(nlp, solver)

    @property
    def ready(self) -> bool:
        """Its library is loaded or building (False: deferred, see the class doc)."""
        return self._deferred is None

    def wait(self) -> NLPSolver:
        """Load the compiled library once its build is done (or keep the virtual machine's)."""
        if self._deferred is not None:
            build, nlp, solver = self._deferred
            self._deferred = None
            future = build()
            assert future is not None  # not deferred
            self._pending = (future, nlp, solver)
        if self._pending is not None:
            future, nlp, solver = self._pending
            self._pending = None
            lib = future.result()
            source: dict[str, Any] | str = nlp
            if lib is not None:
                self._opts.pop("hess_lag", None)  # the library exports its own nlp_hess_l
                source = str(lib)
                solver = ca.nlpsol(self._name, self._plugin, source, self._opts)
                self._compiled = True
            self._finish(source, solver)
        return self

    @property
    def compiled(self) -> bool:
        self.wait()
        return self._compiled

    def _finish(self, source: dict[str, Any] | str, solver: ca.Function) -> None:
        self._solver = solver
        self._one = None
        if self.options.backend == "rti":
            one = {**self._opts, "max_iter": 1}
            one.pop("iteration_callback", None)  # one step: nothing to stop
            if not self.options.rti_line_search:
                one["max_iter_ls"] = 0  # the full step (see SolverOptions.rti_line_search)
            self._one = ca.nlpsol(self._name + "_one", self._plugin, source, one)
        self._short = None
        if self._plugin == "sqpmethod" and self.options.fallback_max_iter < self.options.max_iter:
            self._short = ca.nlpsol(self._name + "_short", self._plugin, source,
                                    {**self._opts, "max_iter": self.options.fallback_max_iter})
        self._buffers = (BufferedFunction(solver), BufferedFunction(self._one) if self._one is not None else None,
                         BufferedFunction(self._short) if self._short is not None else None)

    def _nlpsol_options(self) -> dict[str, Any]:
        o = self.options
        common = {"print_time": False, "error_on_fail": False, "calc_lam_p": False}
        if o.backend == "ipopt":
            return {
                **common,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": o.ipopt_tol,
                    "acceptable_tol": 10 * o.ipopt_tol,
                    "max_iter": o.ipopt_max_iter,
                    "warm_start_init_point": "yes",
                    "warm_start_bound_push": 1e-6,
                    "warm_start_mult_bound_push": 1e-6,
                    "mu_init": 1e-2,
                    "linear_solver": "mumps",
                },
            }
        qp = {
            **self.ocp.hpipm_dims(),
            "inf": o.qp_inf,
            "hpipm": {
                "mode": o.qp_mode,
                "iter_max": o.qp_iter_max,
                "warm_start": o.qp_warm_start,
                **({} if o.qp_tol is None else {f"res_{x}_max": o.qp_tol for x in "gbdm"}),
            },
            "error_on_fail": False,
            "print_problem": False,
        }
        return {
            **common,
            "qpsol": "hpipm",
            "qpsol_options": qp,
            "hess_lag": gauss_newton_hessian(self.ocp),
            "max_iter": o.max_iter,
            "tol_pr": o.tol_pr,
            "tol_du": o.tol_du,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "iteration_callback": self._deadline,
        }

    def solve(
        self,
        w0: np.ndarray,
        p: np.ndarray,
        lbw: np.ndarray,
        ubw: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
        one_iteration: bool = False,
        short: bool = False,
        deadline: float = math.inf,
    ) -> SolveResult:
        """Run the backend once; numerical failure is reported, not raised.

        ``one_iteration`` (backend "rti" only) takes a single SQP step and reports success
        whenever the result is finite: the caller checks the resulting plan itself. ``short``
        (SQP backends) stops after ``fallback_max_iter`` iterations. An SQP solve also stops before an
        iteration that would end past ``deadline`` (``time.perf_counter`` seconds; :class:`Deadline`)
        and is then judged as one that hit its iteration cap.
        """
        self.wait()
        if self._deadline is not None:
            self._deadline.arm(deadline)
        one = one_iteration and self._one is not None
        buffer = self._buffers[1] if one else (self._buffers[2] if short and self._buffers[2] is not None else self._buffers[0])
        assert buffer is not None  # the second buffer exists whenever self._one does
        nw, ng = self.ocp.nw, len(lbg)
        args = [w0, p, lbw, ubw, lbg, ubg]
        args += [np.zeros(nw) if lam_x0 is None else lam_x0, np.zeros(ng) if lam_g0 is None else lam_g0]
        try:
            sol, stats = buffer(args)
        except RuntimeError as exc:  # e.g. NaN in a function evaluation
            nan = np.full(nw, np.nan)
            return SolveResult(nan, nan, np.full(ng, np.nan), False, f"exception: {exc}", 0, math.nan, self.compiled)
        w = sol["x"]
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        success = bool(stats.get("success", False))
        if one:
            success = status in ("Maximum_Iterations_Exceeded", "Solve_Succeeded")
        elif not success and self.options.backend != "ipopt" and status in STOPPED:
            g = sol["g"]
            viol = max(np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0))
            success = bool(np.isfinite(viol) and viol <= self.options.accept_pr)
        success = success and bool(np.all(np.isfinite(w)))
        return SolveResult(
            w=w,
            lam_x=sol["lam_x"],
            lam_g=sol["lam_g"],
            success=success,
            status=status,
            iterations=iters,
            cost=float(sol["f"][0]),
            compiled=self.compiled,
        )


class BufferedFunction:
    """A CasADi Function called through its zero-copy buffer interface.

    ``f(x0=..., p=...)`` converts every numpy array to a DM and back (~0.5 ms per solve
    here, a tenth of it); ``Function.buffer`` reads and writes numpy memory directly.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self._names = fn.name_out()
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, o in enumerate(self._out):
            # casadi's stub wants the size in bytes (optional at run time); numpy's declares the buffer
            # protocol from Python 3.12 on only
            self._buf.set_res(i, memoryview(o))  # type: ignore[call-arg,arg-type]

    def __call__(self, args: list[np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        held = [np.ascontiguousarray(a, dtype=float).ravel() for a in args]  # alive until the call returns
        for i, a in enumerate(held):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg,arg-type]  # as set_res above
        self._trigger()
        return {n: o.copy() for n, o in zip(self._names, self._out, strict=True)}, self._buf.stats()
