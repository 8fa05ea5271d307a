"""The lower level's optimal control problem, eq. (17), described independently of any solver.

:func:`build_problem` turns a :class:`ProblemShape` into an :class:`OCP`: the decision vector
``w = [z_0, u_0, z_1, u_1, ..., z_m]`` ordered stage by stage (what hpipm needs), a parameter
vector ``p`` that holds everything that changes from cycle to cycle or from one experiment to
the next (human input, v_ref, every weight, the reference path's coefficients, the obstacles'
predicted ellipses), the objective as a sum of squares plus an L1 slack term (so a
Gauss-Newton Hessian is exact up to the constraints' curvature), and the constraints
``g = [gap_0, con_0, gap_1, con_1, ...]``.

Each stage's input is ``u_k = [delta_dot_k, v_dot_k, sigma_k]``: the paper's two inputs plus
one slack shared by the road boundaries (14) and the collision constraints (16) of the *next*
node z_{k+1}, which is written as f(z_k, u_k) inside con_k.  Thus con_k covers
the nodes 1..m exactly as (16) asks (z_0 is given and cannot be changed), and every stage has
a slack.  The rollover bound (17e) is hard, also on z_{k+1}.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import numpy as np

from planners.lower.model import NX, rk4_step, yaw_rate
from planners.lower.terms import (
    BODY_CORNERS,
    Rows,
    boundary_terms,
    circle_layout,
    collision_terms,
    contouring,
    corner_cover,
    corner_lags,
    corner_terms,
    path_rows,
    window_rows,
)
from planners.poly import piece_index
from planners.types import ObstacleTrack, ReferencePath, VehicleParams

NU = 3  # [delta_dot, v_dot, sigma]: one slack per stage for (14) and (16)
N_WEIGHTS = 7  # beta1, beta21, beta22, beta23, beta3, beta41, beta42 (beta5, beta6 enter per stage)
N_RES_W = 7  # per-node residual scales: sqrt of beta1, beta23, beta3, beta21, beta22 times (1 - e^{-beta5 k}),
#              and of beta41, beta42 times beta6 e^{-beta5 k} (eq. 12); square roots taken in numpy, since
#              the derivative of sqrt at a zero weight is NaN and AD would spread it into the Hessian
OBS_FIELDS = 5  # x, y, phi, a, b of one obstacle at one node
FAR = 1.0e3  # where unused obstacle slots are parked [m]


@dataclass(frozen=True)
class ProblemShape:
    """Everything that fixes the symbolic problem (one built solver per shape)."""

    dts: tuple[float, ...]
    n_obstacles: int
    window: int  # pieces of the reference path visible to one node (see select_windows)
    order: int
    vehicle: VehicleParams
    n_circles: int = 4
    abs_smoothing: float = 1e-3  # |x| <= sqrt(x^2 + eps^2) inside eq. (13) (conservative)
    terminal_cost: bool = True
    body_corners: bool = True  # also keep each body corner inside B_l / B_r (see corner_terms)
    boundary_margin: float = 0.0  # the body keeps this far inside B_l / B_r in (14) and the corners [m]
    regularisation: float = 1e-4  # tiny L2 weight on every input: keeps the QP Hessian regular

    def __post_init__(self) -> None:
        for name in ("n_obstacles", "window", "order", "n_circles"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name in ("n_obstacles", "order") else 1):
                raise ValueError(f"ProblemShape.{name} must be a valid integer, got {value!r}")
        if not self.dts or min(self.dts) <= 0:
            raise ValueError(f"ProblemShape.dts must be positive step lengths, got {self.dts!r}")

    @property
    def m(self) -> int:
        return len(self.dts)



# --------------------------------------------------------------------------------------------
# Geometry shared by the OCP and the numpy side
# --------------------------------------------------------------------------------------------


def ellipse_axes(
    speed: np.ndarray,
    a_min: float,
    b_min: float,
    growth: float = 3.0,
    rate: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Semi-axes of an obstacle's ellipse, eq. (15): a = a_min + 3 (1 - e^{-0.05 v}) v, b = b_min."""
    v = np.abs(np.asarray(speed, dtype=float))
    return a_min + growth * (1.0 - np.exp(-rate * v)) * v, np.full_like(v, b_min)


def track_axes(
    track: ObstacleTrack,
    states: np.ndarray,
    a_min: float | None,
    b_min: float | None,
    growth: float = 3.0,
    rate: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (15)'s semi-axes for ``states`` (rows of ``track.states``): a_min and b default to
    the obstacle's length and width over sqrt(2) (its box's circumscribed ellipse); the ellipse
    of an exact prediction does not grow with its speed (``ObstacleTrack.exact``)."""
    am = track.length / np.sqrt(2.0) if a_min is None else a_min
    bm = track.width / np.sqrt(2.0) if b_min is None else b_min
    speed = np.zeros(len(states)) if track.exact else states[:, 3]
    return ellipse_axes(speed, am, bm, growth, rate)


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamLayout:
    """Slices of the parameter vector p."""

    human: slice  # (a_h, delta_h) of eq. (11)
    v_ref: slice
    slack: slice  # (rho_1, sqrt(rho_2)): L1 and L2 slack penalties
    res_w: slice  # (m + 1) x N_RES_W residual scales, node-major (see N_RES_W)
    ref: slice  # per node 0..m: window + 1 breaks, then 5 * window * (order + 1) coeffs
    obstacles: slice  # n_obs * m * 5: (x, y, phi, a, b) at nodes 1..m
    size: int


def ref_block(shape: ProblemShape) -> int:
    """Parameters per node for its window of the reference path."""
    return shape.window + 1 + 5 * shape.window * (shape.order + 1)


def param_layout(shape: ProblemShape) -> ParamLayout:
    sizes = [
        ("human", 2),
        ("v_ref", 1),
        ("slack", 2),
        ("res_w", (shape.m + 1) * N_RES_W),
        ("ref", (shape.m + 1) * ref_block(shape)),
        ("obstacles", shape.n_obstacles * shape.m * OBS_FIELDS),
    ]
    out, i = {}, 0
    for name, n in sizes:
        out[name] = slice(i, i + n)
        i += n
    return ParamLayout(size=i, **out)


def obstacle_params(
    shape: ProblemShape,
    obstacles: Sequence[ObstacleTrack],
    a_min: float | None,
    b_min: float | None,
    growth: float = 3.0,
    rate: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """(n_obs, m, 5) ellipse data at nodes 1..m and an (n_obs,) activity mask.

    Obstacles beyond the number of slots are dropped (choosing which is the caller's job);
    unused slots are parked far away and flagged inactive (their constraints get lbg = -inf).
    """
    m, n = shape.m, shape.n_obstacles
    data = np.zeros((n, m, OBS_FIELDS))
    data[:, :, 0] = FAR
    data[:, :, 3] = 1.0
    data[:, :, 4] = 1.0
    active = np.zeros(n, dtype=bool)
    radius = circle_layout(shape.vehicle, shape.n_circles)[1]
    for i, ob in enumerate(list(obstacles)[:n]):
        st = np.asarray(ob.states, dtype=float)
        if st.shape != (m + 1, 4):
            raise ValueError(f"ObstacleTrack.states must have shape {(m + 1, 4)}, got {st.shape}")
        a, b = track_axes(ob, st[1:], a_min, b_min, growth, rate)
        grow = corner_cover(a, b, 0.5 * ob.length, 0.5 * ob.width, radius)  # (16) holds the whole box
        data[i, :, 0:3] = st[1:, 0:3]
        data[i, :, 3] = grow * (a + radius) - radius
        data[i, :, 4] = grow * (b + radius) - radius
        active[i] = True
    return data, active


def stage_factors(dts: Sequence[float] | np.ndarray, beta5: float, beta6: float, index: str) -> tuple[np.ndarray, np.ndarray]:
    """(1 - e^{-beta5 k}) and beta6 e^{-beta5 k} of eq. (12) at the nodes 0..m.

    ``index="step"`` uses the node number k (the paper's notation k = t_k); ``"time"`` uses
    t_k / dts[0], i.e. k counted in units of the first step, which differs on the coarse tail.
    """
    if index == "step":
        k = np.arange(len(dts) + 1, dtype=float)
    elif index == "time":
        k = np.concatenate(([0.0], np.cumsum(dts))) / dts[0]
    else:
        raise ValueError(f"decay_index must be 'step' or 'time', got {index!r}")
    decay = np.exp(-beta5 * k)
    return 1.0 - decay, beta6 * decay


def pack_params(
    shape: ProblemShape,
    path: ReferencePath,
    human: tuple[float, float],
    weights: Sequence[float],
    w_track: np.ndarray,
    w_human: np.ndarray,
    slack: tuple[float, float],
    obstacle_data: np.ndarray,
    windows: np.ndarray,
) -> np.ndarray:
    """Fill p (see :class:`ParamLayout`); ``windows`` from :func:`select_windows`."""
    lay = param_layout(shape)
    p = np.zeros(lay.size)
    p[lay.human] = human
    p[lay.v_ref] = path.v_ref
    b1, b21, b22, b23, b3, b41, b42 = weights
    track = np.outer(w_track, [b1, b23, b3, b21, b22])
    human_w = np.outer(w_human, [b41, b42])
    p[lay.res_w] = np.sqrt(np.hstack([track, human_w])).ravel()
    p[lay.slack] = (slack[0], np.sqrt(slack[1]))
    p[lay.ref] = windows.ravel()
    p[lay.obstacles] = obstacle_data.ravel()
    return p


def select_windows(path: ReferencePath, s_nodes: np.ndarray, window: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Per node, the ``window`` consecutive pieces of the path around the guess s_nodes[k].

    Evaluating all P pieces at every node (indicator sums) makes the generated code grow
    with P and dominates the solve; instead each node sees a few pieces picked from the warm
    start, and :func:`windows_cover` checks after the solve that every node's s_k and
    s_k - e_l stayed inside its window (else the caller re-selects and solves again), so the
    converged plan uses exactly the path of :meth:`ReferencePath.evaluate`.  A window that
    holds the path's first or last piece extrapolates it, like ``evaluate``.

    Returns the flat per-node parameter blocks (m + 1, ref_block) and the (m + 1, 2) interval
    [lo, hi] over which each window equals the path.
    """
    breaks = np.asarray(path.breaks, dtype=float)
    coeffs = np.asarray(path.coeffs, dtype=float)
    P = len(breaks) - 1
    if coeffs.ndim != 3 or coeffs.shape[0] != 5 or coeffs.shape[1] != P:
        raise ValueError(f"ReferencePath.coeffs must be (5, {P}, order + 1), got {coeffs.shape}")
    if coeffs.shape[2] > order + 1:
        raise ValueError(f"ReferencePath order {coeffs.shape[2] - 1} exceeds the solver's order {order}")
    c = np.zeros((5, P, order + 1))
    c[:, :, : coeffs.shape[2]] = coeffs
    W = window
    s = np.asarray(s_nodes, dtype=float)
    p = piece_index(breaks, s)
    if W > 2:  # the guess in a middle piece: the body's corners reach L_v / 2 both ways
        p = np.maximum(p - (W - 1) // 2, 0)
    elif W > 1:  # keep the guess away from the window's lower end
        lower_half = (p > 0) & (s - breaks[p] < 0.5 * (breaks[p + 1] - breaks[p]))
        p = p - lower_half
    start = np.clip(np.minimum(p, P - W), 0, None)  # (n,)
    idx = np.minimum(start[:, None] + np.arange(W)[None, :], P - 1)  # (n, W)
    n_real = np.minimum(W, P - start)  # pieces of the window that exist
    wb = np.concatenate([breaks[idx], breaks[idx[:, -1] + 1][:, None]], axis=1)  # (n, W + 1)
    pad = np.arange(W + 1)[None, :] >= n_real[:, None]
    wb = np.where(pad, 1e4 + np.arange(W + 1)[None, :], wb)  # padding pieces: never selected
    wc = np.transpose(c[:, idx, :], (1, 0, 2, 3)).reshape(len(s), -1)  # (n, 5 * W * (order + 1))
    lo = np.where(start == 0, -np.inf, breaks[start])
    hi = np.where(start + n_real >= P, np.inf, breaks[np.minimum(start + n_real, P)])
    return np.hstack([wb, wc]), np.stack([lo, hi], axis=1)


# --------------------------------------------------------------------------------------------
# Symbolic pieces
# --------------------------------------------------------------------------------------------


def _rows(ref: Any, shape: ProblemShape) -> Rows:
    return window_rows(ref, shape.window, shape.order)


@dataclass(frozen=True)
class OCP:
    """The symbolic problem and its numeric constraint structure.

    The NLP is an MX graph that calls one SX function per stage (and one for the terminal
    node), so generated C holds each stage once instead of m times: it compiles in seconds.
    """

    shape: ProblemShape
    w: ca.MX
    p: ca.MX
    f: ca.MX
    g: ca.MX
    hessian: ca.MX  # Gauss-Newton 2 J_r^T J_r of the sum-of-squares part, block diagonal
    lbg: np.ndarray
    ubg: np.ndarray
    n_con: int  # rows of con_k (per stage, without the gap)
    layout: ParamLayout

    @property
    def nw(self) -> int:
        return self.w.numel()

    def hpipm_dims(self) -> dict[str, Any]:
        m = self.shape.m
        return {"N": m, "nx": [NX] * (m + 1), "nu": [NU] * m + [0], "ng": [self.n_con] * m + [0]}

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z (m + 1, 6), u (m, 3)) from w."""
        m = self.shape.m
        w = np.asarray(w, dtype=float).ravel()
        u = w[: m * (NX + NU)].reshape(m, NX + NU)
        z = np.vstack([u[:, :NX], w[m * (NX + NU):][None, :]])
        return z, u[:, NX:]

    def join(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        m = self.shape.m
        return np.concatenate([np.hstack([z[:m], u]).ravel(), z[m]])

    def constraint_bounds(self, active: np.ndarray, inf: float, lat_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """lbg/ubg with inactive obstacle slots switched off and (17e)'s bound lat_max scaled by ``lat_scale``."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        nc = self.shape.n_circles
        per = NX + self.n_con
        rollover = np.arange(self.shape.m) * per + NX  # each stage's first constraint after the gaps
        lbg[rollover] *= lat_scale
        ubg[rollover] *= lat_scale
        for k in range(self.shape.m):
            base = k * per + NX + 3
            for i, on in enumerate(active):
                if not on:
                    lbg[base + i * nc : base + (i + 1) * nc] = -inf
        return np.clip(lbg, -inf, inf), np.clip(ubg, -inf, inf)

    def variable_bounds(self, z0: np.ndarray, inf: float) -> tuple[np.ndarray, np.ndarray]:
        """(17b)-(17c) as box bounds; z_0 fixed to the measured state."""
        veh = self.shape.vehicle
        zlo = np.array([-veh.xy_max, -veh.xy_max, 0.0, -np.pi, -veh.steer_max, 0.0])
        zhi = np.array([veh.xy_max, veh.xy_max, veh.speed_max, np.pi, veh.steer_max, inf])
        ulo = np.array([-veh.steer_rate_max, veh.accel_min, 0.0])
        uhi = np.array([veh.steer_rate_max, veh.accel_max, inf])
        m = self.shape.m
        z_lo = np.tile(zlo, (m + 1, 1))
        z_hi = np.tile(zhi, (m + 1, 1))
        z_lo[0] = z_hi[0] = z0
        lbw = self.join(z_lo, np.tile(ulo, (m, 1)))
        ubw = self.join(z_hi, np.tile(uhi, (m, 1)))
        return lbw, ubw


def clip_initial_state(z0: np.ndarray, vehicle: VehicleParams) -> np.ndarray:
    """Measured z_0 moved into the bounds of (17c) (else the OCP is infeasible by definition)."""
    z = np.array(z0, dtype=float)
    z[2] = np.clip(z[2], 0.0, vehicle.speed_max)
    z[4] = np.clip(z[4], -vehicle.steer_max, vehicle.steer_max)
    return z


N_GLOBAL = 2 + 1 + 2  # human, v_ref, slack penalties


def _stage_functions(shape: ProblemShape) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    """SX functions of one stage k and of the terminal node.

    stage(z_k, u_k, z_{k+1}, glob, rw_k, ref_k, ref_{k+1}, obs_{k+1}, dt)
        -> (gap, con, residual, l1); stage_hess(...) -> 2 J^T J w.r.t. [z_k; u_k];
    term(z_m, glob, rw_m, ref_m) -> residual; term_hess -> 2 J^T J w.r.t. z_m.
    """
    veh = shape.vehicle
    offsets, radius = circle_layout(veh, shape.n_circles)
    nref = ref_block(shape)
    z, zn = ca.SX.sym("z", NX), ca.SX.sym("zn", NX)
    u = ca.SX.sym("u", NU)
    glob = ca.SX.sym("glob", N_GLOBAL)
    rw, dt = ca.SX.sym("rw", N_RES_W), ca.SX.sym("dt")
    ref, ref_n = ca.SX.sym("ref", nref), ca.SX.sym("ref_n", nref)
    obs = ca.SX.sym("obs", OBS_FIELDS * shape.n_obstacles)
    a_h, d_h, v_ref = glob[0], glob[1], glob[2]
    r_ec, r_yaw, r_v, r_acc, r_ddelta, r_hacc, r_hdelta = (rw[i] for i in range(N_RES_W))
    rho1, sqrt_rho2 = glob[3], glob[4]
    reg = np.sqrt(shape.regularisation)

    def tracking(zz: Any, rr: Any) -> list[Any]:
        c = contouring(zz, _rows(rr, shape), veh, shape.abs_smoothing)
        return [
            r_ec * c["e_c"],  # J_r, eq. (7)
            r_yaw * yaw_rate(zz[2], zz[4], veh),  # J_c's yaw-rate term, eq. (9)
            r_v * (zz[2] - v_ref),  # J_s, eq. (10)
        ]

    ddelta, acc, sig = u[0], u[1], u[2]
    res = tracking(z, ref) + [
        r_acc * acc,  # J_c, eq. (9)
        r_ddelta * ddelta,
        r_hacc * (acc - a_h),  # J_h, eq. (11)
        r_hdelta * (z[4] - d_h),
        sqrt_rho2 * sig,  # L2 part of the slack penalty
        reg * ddelta,
        reg * acc,
    ]
    r = ca.vertcat(*res)
    z_next = rk4_step(z, u[:2], dt, veh)  # (17d)
    rows_n = _rows(ref_n, shape)
    c = contouring(z_next, rows_n, veh, shape.abs_smoothing)
    con = [z_next[2] * yaw_rate(z_next[2], z_next[4], veh)]  # (17e)
    mb = shape.boundary_margin
    con += [t + sig for t in boundary_terms(c, mb)]  # (14)
    for i in range(shape.n_obstacles):  # (16)
        con += [t + sig for t in collision_terms(z_next, obs[i * OBS_FIELDS : (i + 1) * OBS_FIELDS], offsets, radius)]
    if shape.body_corners:  # after (16): constraint_bounds indexes the obstacle block from the front
        con += [t - mb + sig for t in corner_terms(z_next, rows_n, c, veh)]
    ins = [z, u, zn, glob, rw, ref, ref_n, obs, dt]
    names = ["z", "u", "zn", "glob", "rw", "ref", "ref_n", "obs", "dt"]
    # Only w = (z, u) is differentiated: derivatives w.r.t. the parameters would be dead code in the
    # generated C (a third of it; sqpmethod never asks for them, calc_lam_p is off in solvers.py)
    diff = {"is_diff_in": [True, True, True] + [False] * (len(ins) - 3)}
    stage = ca.Function(
        "mpcc_stage", ins, [z_next - zn, ca.vertcat(*con), r, rho1 * sig], names, ["gap", "con", "r", "l1"], diff
    )
    zu = ca.vertcat(z, u)
    jac = ca.jacobian(r, zu)
    stage_hess = ca.Function("mpcc_stage_hess", ins, [2 * ca.mtimes(jac.T, jac)], names, ["hess"])
    rt = ca.vertcat(*tracking(z, ref)) if shape.terminal_cost else ca.SX.zeros(1)
    term = ca.Function("mpcc_term", [z, glob, rw, ref], [rt], ["z", "glob", "rw", "ref"], ["r"],
                       {"is_diff_in": [True, False, False, False]})
    jt = ca.jacobian(rt, z)
    term_hess = ca.Function("mpcc_term_hess", [z, glob, rw, ref], [2 * ca.mtimes(jt.T, jt)], ["z", "glob", "rw", "ref"], ["hess"])
    return stage, stage_hess, term, term_hess


def build_problem(shape: ProblemShape) -> OCP:
    """Eq. (17) for one shape; see the module docstring for the layout."""
    m = shape.m
    lay = param_layout(shape)
    stage, stage_hess, term, term_hess = _stage_functions(shape)
    w = ca.MX.sym("w", m * (NX + NU) + NX)
    p = ca.MX.sym("p", lay.size)
    glob = ca.vertcat(p[lay.human], p[lay.v_ref], p[lay.slack])
    rws = ca.reshape(p[lay.res_w], N_RES_W, m + 1)
    nref = ref_block(shape)
    refs = ca.reshape(p[lay.ref], nref, m + 1)
    no = OBS_FIELDS * shape.n_obstacles
    # obstacle block is (n_obs, m, 5) in C order: reorder to one column per node
    obs_all = ca.reshape(p[lay.obstacles], OBS_FIELDS * m, shape.n_obstacles)

    def obs_at(k: int) -> ca.MX:
        return ca.vertcat(*[obs_all[k * OBS_FIELDS : (k + 1) * OBS_FIELDS, i] for i in range(shape.n_obstacles)]) if no else ca.MX(0, 1)

    def zk(k: int) -> ca.MX:
        return w[k * (NX + NU) : k * (NX + NU) + NX]

    def uk(k: int) -> ca.MX:
        return w[k * (NX + NU) + NX : (k + 1) * (NX + NU)]

    f: Any = 0  # an MX from the first stage on
    g: list[ca.MX] = []
    blocks: list[ca.MX] = []
    lbg: list[float] = []
    ubg: list[float] = []
    n_con = 3 + shape.n_obstacles * shape.n_circles + (len(BODY_CORNERS) if shape.body_corners else 0)
    for k in range(m):
        args: list[ca.MX | float] = [zk(k), uk(k), zk(k + 1), glob, rws[:, k], refs[:, k], refs[:, k + 1], obs_at(k),
                                     shape.dts[k]]
        # casadi's stubs type a call as one matrix; a function of four outputs returns a tuple of them
        gap, con, r, l1 = cast("tuple[ca.MX, ca.MX, ca.MX, ca.MX]", stage(*args))
        f = f + ca.sumsqr(r) + l1
        g += [gap, con]
        blocks.append(stage_hess(*args))
        lbg += [0.0] * NX + [-shape.vehicle.lat_max] + [0.0] * (n_con - 1)
        ubg += [0.0] * NX + [shape.vehicle.lat_max] + [np.inf] * (n_con - 1)
    targs = [zk(m), glob, rws[:, m], refs[:, m]]
    f = f + ca.sumsqr(term(*targs))
    blocks.append(term_hess(*targs))
    return OCP(
        shape=shape,
        w=w,
        p=p,
        f=f,
        g=ca.vertcat(*g),
        hessian=ca.diagcat(*blocks),
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        n_con=n_con,
        layout=lay,
    )


def gauss_newton_hessian(ocp: OCP) -> ca.Function:
    """hess_lag for sqpmethod: lam_f * 2 J_r^T J_r (the constraints' curvature is dropped)."""
    sigma = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ocp.g.numel())
    return ca.Function(
        "nlp_hess_l",
        [ocp.w, ocp.p, sigma, lam_g],
        [sigma * ocp.hessian],
        ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )


def reference_point(path: ReferencePath, z: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`planners.lower.contouring` on the whole path, numpy (checks and fallbacks):
    per node s - e_l, e'_c and the rows of the path there."""
    c = contouring(z, path_rows(path))
    return {"s_c": c["s_c"], "e_c": c["e_c"], "Phi": c["Phi_c"], "B_l": c["B_l"], "B_r": c["B_r"]}


def windows_cover(path: ReferencePath, z: np.ndarray, cover: np.ndarray, vehicle: VehicleParams | None = None) -> bool:
    """True when every node's s_k and s_k - e_l (and, given ``vehicle``, each body corner's own
    reference point of :func:`corner_terms`) lie where its window equals the path."""
    c = contouring(z, path_rows(path))
    lo, hi = cover[:, 0] - 1e-6, cover[:, 1] + 1e-6
    s = z[:, 5]
    points = [s, c["s_c"]]
    if vehicle is not None:  # s - e_l of each corner, as corner_terms uses it
        points += [s - e_l for _, _, e_l in corner_lags(z, c, vehicle)]
    return bool(all(np.all((q >= lo) & (q <= hi)) for q in points))
