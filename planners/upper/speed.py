"""Reference speed, Sec. 3.1.4."""
from __future__ import annotations

import math

import numpy as np


def reference_speed(v0: float, endpoint_limits: np.ndarray, stop: bool, dv: float = 6.0,
                    stop_in: float | None = None, stop_decel: float = math.inf) -> float:
    """v_ref = min(v0 + dv, v_limit), v_limit the lowest speed limit among the path's endpoints;
    0 when the ego must stop (Sec. 3.1.4). ``dv`` is the paper's 6 m/s.

    Beyond the paper: with ``stop_in`` (metres to where the ego must stop) and a finite
    ``stop_decel``, v_ref is instead capped by the speed from which the ego stops there at that
    deceleration, sqrt(2 stop_decel stop_in), so a distant stop does not zero v_ref already."""
    if stop and (stop_in is None or not math.isfinite(stop_decel)):
        return 0.0
    limits = np.asarray(endpoint_limits, dtype=float)
    v_limit = float(np.min(limits)) if limits.size else float("inf")
    v = max(0.0, min(v0 + dv, v_limit))
    if stop and stop_in is not None:  # stop_in is given here: the ego stopped above otherwise
        v = min(v, math.sqrt(2.0 * stop_decel * max(stop_in, 0.0)))
    return float(v)
