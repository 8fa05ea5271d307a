"""The ego's kinematic single-track model, eq. (1), and its RK4 discretisation, eqs. (2)-(3).

One definition serves both CasADi (symbolic, for the OCP) and numpy (for the env's ego, the
fallback plans and the tests' independent checks): the functions dispatch on the type of
``z``.  State z = [x, y, v, phi, delta, s], input u = [delta_dot, v_dot] (Sec. 2.1.2).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from planners.types import VehicleParams

NX = 6  # [x, y, v, phi, delta, s]
NU = 2  # [delta_dot, v_dot]


def _symbolic(a: Any) -> bool:
    return isinstance(a, (ca.SX, ca.MX, ca.DM))


def _stack(items: Sequence[Any], symbolic: bool) -> Any:
    if symbolic:
        return ca.vertcat(*items)
    try:  # the common case, all of one shape: no broadcast (this runs 4 times per RK4 step)
        return np.stack(items, axis=-1)
    except ValueError:
        return np.stack(np.broadcast_arrays(*items), axis=-1)


def yaw_rate(v: Any, delta: Any, params: VehicleParams) -> Any:
    """phi_dot = v tan(delta) / (l_f + l_r), the fourth row of eq. (1)."""
    tan = ca.tan if _symbolic(delta) else np.tan
    return v * tan(delta) / params.wheelbase


def slip_angle(delta: Any, params: VehicleParams) -> Any:
    """beta = arctan(l_r tan(delta) / (l_f + l_r)): the angle between the centroid's velocity
    and the heading in eq. (1)."""
    lib = ca if _symbolic(delta) else np
    return lib.arctan(params.l_r * lib.tan(delta) / params.wheelbase)


def bicycle_rhs(z: Any, u: Any, params: VehicleParams) -> Any:
    """z_dot of eq. (1).  numpy arrays may carry leading batch axes: z (..., 6), u (..., 2)."""
    sym = _symbolic(z) or _symbolic(u)
    lib = ca if sym else np
    if sym:
        v, phi, delta = z[2], z[3], z[4]
        ddelta, dv = u[0], u[1]
    else:
        z, u = np.asarray(z, dtype=float), np.asarray(u, dtype=float)
        v, phi, delta = z[..., 2], z[..., 3], z[..., 4]
        ddelta, dv = u[..., 0], u[..., 1]
    slip = slip_angle(delta, params)
    return _stack(
        [v * lib.cos(phi + slip), v * lib.sin(phi + slip), dv, yaw_rate(v, delta, params), ddelta, v],
        sym,
    )


def rk4_step(z: Any, u: Any, dt: Any, params: VehicleParams) -> Any:
    """z_{k+1} = f(z_k, u_k) of eqs. (2)-(3): one classic RK4 step, u held over dt (a float or symbolic)."""
    k1 = bicycle_rhs(z, u, params)
    k2 = bicycle_rhs(z + dt / 2 * k1, u, params)
    k3 = bicycle_rhs(z + dt / 2 * k2, u, params)
    k4 = bicycle_rhs(z + dt * k3, u, params)
    return z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rollout(z0: np.ndarray, u: np.ndarray, dts: Sequence[float], params: VehicleParams) -> np.ndarray:
    """States z_0..z_m (m + 1, 6) from z0 under inputs u (m, 2) on the grid dts (numpy)."""
    z = np.empty((len(dts) + 1, NX))
    z[0] = z0
    for k, dt in enumerate(dts):
        z[k + 1] = rk4_step(z[k], u[k], dt, params)
    return z
