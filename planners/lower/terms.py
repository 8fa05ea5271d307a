"""The MPCC's geometric terms, eqs. (7), (8), (13), (14), (16), written once for CasADi and numpy.

Like :mod:`planners.lower.model`, each function dispatches on its arguments: in the OCP it gets
one node's symbolic state (a (6,) SX column) and a window of the reference path
(:func:`window_rows`); in the fallback checks it gets states (n, 6) as numpy and the whole path
(:func:`path_rows`). ``rows(s, which)`` returns the path's functions ``which`` (0..4: X, Y, Phi,
B_l, B_r) at s.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from planners.geometry import corner_point
from planners.poly import symbolic as poly_symbolic
from planners.types import ReferencePath, VehicleParams

Rows = Callable[[Any, Sequence[int]], list[Any]]
BODY_CORNERS = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))  # (front +/rear -, left +/right -)


def _lib(a: Any) -> Any:
    return ca if isinstance(a, (ca.SX, ca.MX, ca.DM)) else np


def _state(z: Any) -> tuple[Any, ...]:
    """(x, y, v, phi, delta, s) of one symbolic node or of numpy nodes (n, 6)."""
    if isinstance(z, (ca.SX, ca.MX, ca.DM)):
        return tuple(z[i] for i in range(6))
    z = np.atleast_2d(np.asarray(z, dtype=float))
    return tuple(z[:, i] for i in range(6))


def path_rows(path: ReferencePath) -> Rows:
    """The whole path, numpy."""
    return lambda s, which: list(path.evaluate(s)[list(which)])


def window_rows(ref: Any, pieces: int, order: int) -> Rows:
    """One node's window of the path in the OCP: ``ref`` is its parameter block (breaks, then
    coefficients; see :func:`planners.lower.problem.select_windows`)."""
    return lambda s, which: poly_symbolic(s, ref, pieces, order, which)


def contouring(z: Any, rows: Rows, vehicle: VehicleParams | None = None, abs_smoothing: float = 0.0) -> dict[str, Any]:
    """Eqs. (7)-(8) and (13): the lag error e_l, the corrected reference point s_c = s - e_l,
    the contouring error e'_c there, the boundaries B_l, B_r at s_c and the projected half
    width W' (given ``vehicle``). ``abs_smoothing`` > 0 writes |phi - Phi'| as sqrt(d^2 + eps^2) >= |d| (smooth and
    conservative, for the solver); 0 is the exact |d|."""
    lib = _lib(z)
    x, y, _, phi, _, s = _state(z)
    X, Y, Phi = rows(s, (0, 1, 2))
    e_l = -(x - X) * lib.cos(Phi) - (y - Y) * lib.sin(Phi)
    s_c = s - e_l
    Xc, Yc, Phic, Bl, Br = rows(s_c, (0, 1, 2, 3, 4))
    e_c = -(x - Xc) * lib.sin(Phic) + (y - Yc) * lib.cos(Phic)
    out = {"s": s, "s_c": s_c, "e_l": e_l, "e_c": e_c, "B_l": Bl, "B_r": Br, "X": X, "Y": Y, "Phi": Phi, "Phi_c": Phic}
    if vehicle is not None:
        dphi = phi - Phic
        abs_dphi = lib.sqrt(dphi**2 + abs_smoothing**2)
        out["W"] = vehicle.width / 2 * lib.cos(dphi) + max(vehicle.front_overhang, vehicle.rear_overhang) * lib.sin(abs_dphi)
    return out


def boundary_terms(c: dict[str, Any], margin: float = 0.0) -> tuple[Any, Any]:
    """Eq. (14): (e'_c - B_r - W', B_l - W' - e'_c) less ``margin``, both >= 0 inside."""
    return c["e_c"] - c["B_r"] - c["W"] - margin, c["B_l"] - c["W"] - c["e_c"] - margin


def corner_lags(z: Any, c: dict[str, Any], vehicle: VehicleParams) -> list[tuple[Any, Any, Any]]:
    """Each body corner's own lag error along the path at the centroid's reference point s."""
    lib = _lib(z)
    x, y, _, phi, _, _ = _state(z)
    out = []
    for fwd, left in BODY_CORNERS:
        px, py = corner_point(x, y, phi, fwd * vehicle.length / 2, left * vehicle.width / 2, lib)
        out.append((px, py, -(px - c["X"]) * lib.cos(c["Phi"]) - (py - c["Y"]) * lib.sin(c["Phi"])))
    return out


def corner_terms(z: Any, rows: Rows, c: dict[str, Any], vehicle: VehicleParams) -> list[Any]:
    """Beyond eq. (14): each body corner's own e'_c (eq. 8 at its own corrected reference point)
    inside B_l (left corners) or B_r (right corners), all >= 0 when inside.

    W' of eq. (13) projects the body at the centroid's reference point; on a curve that misses a
    corner by up to about L_v^2 / (8 R) (0.28 m at R = 10 m), enough to put a corner off a 5 m
    junction lane while (14) holds. The corners are the rectangle's extreme points, so with (14)
    kept for the sides this bounds the whole body."""
    lib = _lib(z)
    s = _state(z)[5]
    lags = corner_lags(z, c, vehicle)
    if lib is np:  # numpy: the four corners' reference points in one path evaluation (per-call cost dominates)
        n = len(s)
        both = rows(np.concatenate([s - e_l for _, _, e_l in lags]), (0, 1, 2, 3, 4))
        at = [[row[i * n:(i + 1) * n] for row in both] for i in range(len(lags))]
    else:
        at = [rows(s - e_l, (0, 1, 2, 3, 4)) for _, _, e_l in lags]
    out = []
    for (_, left), (px, py, _), (Xc, Yc, Phic, Bl, Br) in zip(BODY_CORNERS, lags, at, strict=True):
        e_c = -(px - Xc) * lib.sin(Phic) + (py - Yc) * lib.cos(Phic)
        out.append(Bl - e_c if left > 0 else e_c - Br)
    return out


def circle_layout(vehicle: VehicleParams, n: int = 4) -> tuple[np.ndarray, float]:
    """Centres (offsets along the body axis from the centroid) and radius of the n circles
    covering the ego's L_v x W_v rectangle (Fig. 7)."""
    half = vehicle.length / (2 * n)
    offsets = -vehicle.length / 2 + half * (2 * np.arange(n) + 1)
    return offsets, float(np.hypot(half, vehicle.width / 2))


def corner_cover(a: np.ndarray, b: np.ndarray, half_length: float, half_width: float, radius: float) -> np.ndarray:
    """The factor (>= 1) by which eq. (16)'s enlarged ellipse, semi-axes (a + r, b + r), must grow
    to hold the obstacle's box grown by the ego circles' radius r, the Minkowski sum it stands for.
    The box's corners lie on eq. (15)'s (a, b) ellipse, and towards its diagonals the enlarged
    ellipse passes inside the rounded corner: by 2.2 % of its radius for a car at rest (L 4.7 m,
    W 1.8 m, r 1.08 m), 7 cm, more than a plan riding the ellipse within safety_tol keeps (overtake,
    stress seed 30002: pulling out of a queue, the ego's front corner met a stopped car's)."""
    theta = np.linspace(0.0, 0.5 * np.pi, 17)  # the rounded corner's arc
    px, py = half_length + radius * np.cos(theta), half_width + radius * np.sin(theta)
    a, b = np.asarray(a, dtype=float)[..., None], np.asarray(b, dtype=float)[..., None]
    rho = np.sqrt((px / (a + radius)) ** 2 + (py / (b + radius)) ** 2).max(axis=-1)
    out: np.ndarray = np.maximum(rho, 1.0)
    return out


def obstacle_frame(z: Any, obstacle: Any, offsets: np.ndarray) -> list[tuple[Any, Any]]:
    """Each ego circle's centre (``offsets`` along the body axis from the centroid) in the
    obstacle's frame: (d_x, d_y) of eq. (16) per offset. ``obstacle`` starts (x, y, phi), as in
    :func:`collision_terms`, whose broadcasting it shares."""
    lib = _lib(z)
    x, y, _, phi, _, _ = _state(z)
    ox, oy, ophi = obstacle[0], obstacle[1], obstacle[2]
    c, s_ = lib.cos(ophi), lib.sin(ophi)
    out = []
    for off in offsets:
        dx, dy = x + off * lib.cos(phi) - ox, y + off * lib.sin(phi) - oy
        out.append((c * dx + s_ * dy, -s_ * dx + c * dy))
    return out


def collision_terms(z: Any, obstacle: Any, offsets: np.ndarray, radius: float) -> list[Any]:
    """Eq. (16) for one obstacle: for each ego circle,
    sqrt((d_x / (a + r))^2 + (d_y / (b + r))^2) - 1 >= 0 in the obstacle's frame (the circle's
    Minkowski sum with the ellipse approximated by the enlarged ellipse, as in [27]).
    ``obstacle`` is (x, y, phi, a, b), scalars for one node or arrays over the nodes (numpy may
    broadcast: fields (obstacles, n) with one offsets entry of shape (circles, 1, 1)). The square
    root keeps far obstacles' values small: QP solvers replace infinite bounds by a finite
    number (1e4 for hpipm here), which the squared form exceeds beyond ~200 m."""
    lib = _lib(z)
    a, b = obstacle[3], obstacle[4]
    return [lib.sqrt((lon / (a + radius)) ** 2 + (lat / (b + radius)) ** 2 + 1e-6) - 1.0
            for lon, lat in obstacle_frame(z, obstacle, offsets)]
