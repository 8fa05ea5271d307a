"""Tables and JSON of episode metrics, as ``hmpc eval`` and ``hmpc stress`` print and write them."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

TABLE_KEYS = ("seed", "collided", "offroad", "arrived", "min_boundary_margin_m", "min_clearance_m",
              "mean_speed_mps", "max_lat_acc_mps2", "intervention_steer_mean_deg", "intervention_steer_max_deg",
              "intervention_accel_mean", "intervention_accel_max", "cycle_ms_p50", "cycle_ms_p99", "fallbacks",
              "fallback_share")
SHORT = {"min_boundary_margin_m": "margin_m", "min_clearance_m": "clear_m", "mean_speed_mps": "v_mean",
         "max_lat_acc_mps2": "lat_acc", "intervention_steer_mean_deg": "d_steer_mean",
         "intervention_steer_max_deg": "d_steer_max", "intervention_accel_mean": "d_acc_mean",
         "intervention_accel_max": "d_acc_max", "cycle_ms_p50": "ms_p50", "cycle_ms_p99": "ms_p99",
         "fallback_share": "fb_share"}


def write_json(path, doc) -> Path:
    """``doc`` as indented JSON (inf / nan as null) at ``path``, its folder made; says so on stdout."""
    import json

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(finite(doc), indent=2, allow_nan=False))
    print(f"wrote {path}")
    return path


def finite(obj):
    """JSON has no inf / nan: write them as null."""
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if isinstance(obj, np.generic):
        return finite(obj.item())
    return obj


def fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "-"
    if isinstance(value, float):
        return f"{value:.2f}" if np.isfinite(value) else "nan" if value != value else "inf"
    return str(value)


def print_table(rows: list[dict], file=None, keys=TABLE_KEYS, short=SHORT, left=()) -> None:
    """The columns of ``keys`` that some row has, headed by their ``short`` names; the ``left``
    columns are left-aligned."""
    file = file or sys.stdout
    keys = [k for k in keys if any(k in r for r in rows)]
    heads = [short.get(k, k) for k in keys]
    cells = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(heads)]

    def line(values):
        return "  ".join(v.ljust(w) if k in left else v.rjust(w) for k, v, w in zip(keys, values, widths))

    print(line(heads), file=file)
    for c in cells:
        print(line(c), file=file)

