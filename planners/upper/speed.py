"""Reference speed, Sec. 3.1.4."""
from __future__ import annotations

import numpy as np


def reference_speed(v0: float, endpoint_limits: np.ndarray, stop: bool, dv: float = 6.0) -> float:
    """v_ref = min(v0 + dv, v_limit), v_limit the lowest speed limit among the path's endpoints;
    0 when the ego must stop (Sec. 3.1.4). ``dv`` is the paper's 6 m/s."""
    if stop:
        return 0.0
    limits = np.asarray(endpoint_limits, dtype=float)
    v_limit = float(np.min(limits)) if limits.size else float("inf")
    return float(max(0.0, min(v0 + dv, v_limit)))
