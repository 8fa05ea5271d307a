"""A sweep's output folder: ``sweep.json`` (the spec), ``rows/`` (a Parquet dataset, one part
file per flushed batch, each written to a temporary name and renamed, so a killed driver
leaves only complete parts) and ``rows.csv`` (the same rows, rewritten on each flush).

    from hmpc_env.sweep.store import read_rows, read_spec
    table = read_rows("out/sweep")      # a pyarrow.Table, one row per episode
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from hmpc_env.errors import ConfigError

SPEC_FILE, ROWS_DIR, CSV_FILE = "sweep.json", "rows", "rows.csv"
VOLATILE = ("created", "version")  # spec entries that may differ on a resume


def read_spec(out: str | Path) -> dict:
    path = Path(out) / SPEC_FILE
    if not path.exists():
        raise ConfigError(f"{path}: no sweep here (no {SPEC_FILE})")
    return json.loads(path.read_text())


def _parts(out: Path) -> list[Path]:
    folder = out / ROWS_DIR
    return sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []


def read_rows(out: str | Path):
    """Every finished row as one ``pyarrow.Table`` (parts with different columns, e.g. a batch of
    errors only, are unified: a missing column is null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = _parts(Path(out))
    if not parts:
        return pa.table({})
    return pa.concat_tables([pq.read_table(p) for p in parts], promote_options="permissive")


def _metric_types() -> dict[str, str]:
    """The per-episode metrics of :func:`hmpc_env.metrics.summarize` and their Arrow types."""
    from planners.types import PlanLevel

    types = {"steps": "int64", "collided": "bool", "offroad": "bool", "arrived": "bool", "fallbacks": "int64",
             "obstacle_brakes": "int64"}
    for key in ("min_boundary_margin_m", "min_clearance_m", "mean_speed_mps", "time_to_goal_s", "max_lat_acc_mps2",
                "jerk_rms", "intervention_steer_mean_deg", "intervention_steer_max_deg", "intervention_accel_mean",
                "intervention_accel_max", "intervention_share", "fallback_share", "max_lat_acc_solved_mps2",
                "max_lat_acc_fallback_mps2", "max_lat_acc_obstacle_brake_mps2"):
        types[key] = "float64"
    for stage in ("cycle_ms", "cycle_upper_ms", "cycle_lower_ms"):
        for q in ("p50", "p99", "max"):
            types[f"{stage}_{q}"] = "float64"
    types.update({f"levels.{lv}": "int64" for lv in PlanLevel})
    return types


ID_TYPES = {"task_id": "string", "point": "int64", "point_label": "string", "scenario": "string", "human": "string",
            "controller": "string", "seed": "int64", "version": "string", "error": "string", "elapsed_s": "float64",
            "cpu_s": "float64", "config": "string"}


def schema_for(swept: dict[str, str]):
    """Every part's columns, typed (so ``pyarrow.dataset`` reads all parts with one schema):
    the identity columns, one per swept key (``float64`` or ``string``), the metrics."""
    import pyarrow as pa

    types = {**ID_TYPES, **swept, **_metric_types()}
    return pa.schema([(k, pa.bool_() if t == "bool" else getattr(pa, t)()) for k, t in types.items()])


class Store:
    """Appends finished rows in batches and knows which tasks are done (the resume)."""

    def __init__(self, out: str | Path, spec: dict, swept: dict[str, str] | None = None, batch: int = 4):
        self.out = Path(out)
        self.batch = batch
        self.schema = schema_for(swept or {})
        self.pending: list[dict] = []
        self._check_spec(spec)
        rows = read_rows(self.out)
        self.done: set[str] = set(rows.column("task_id").to_pylist()) if rows.num_rows else set()
        self._next = len(_parts(self.out))

    def _check_spec(self, spec: dict) -> None:
        path = self.out / SPEC_FILE
        if path.exists():
            old = json.loads(path.read_text())
            keys = sorted(k for k in set(old) | set(spec) if k not in VOLATILE and old.get(k) != spec.get(k))
            if keys:
                diff = "; ".join(f"{k}: {old.get(k)!r} there, {spec.get(k)!r} now" for k in keys)
                raise ConfigError(f"--out {self.out} holds a different sweep ({diff}); "
                                  f"use another --out, or the same arguments to resume it")
            return
        if _parts(self.out):
            raise ConfigError(f"--out {self.out} has rows but no {SPEC_FILE}: not a sweep folder")
        self.out.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(spec, indent=2))
        os.replace(tmp, path)

    def add(self, row: dict) -> None:
        if row["task_id"] in self.done:
            return  # never a duplicate (a task run twice after a lost result)
        self.done.add(row["task_id"])
        self.pending.append(row)
        if len(self.pending) >= self.batch:
            self.flush()

    def flush(self, csv: bool = True) -> None:
        """Write the pending rows as the next part file (atomically), then the CSV."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.pending:
            folder = self.out / ROWS_DIR
            folder.mkdir(parents=True, exist_ok=True)
            rows = [_clean(r) for r in self.pending]
            known = set(self.schema.names)
            extra = sorted({k for r in rows for k in r} - known)  # a metric this store does not know yet
            schema = self.schema
            if extra:
                inferred = pa.Table.from_pylist([{k: r.get(k) for k in extra} for r in rows]).schema
                schema = pa.schema(list(self.schema) + list(inferred))
            table = pa.Table.from_pylist(rows, schema=schema)
            path = folder / f"part-{self._next:05d}.parquet"
            tmp = folder / f".{path.name}.tmp"
            pq.write_table(table, tmp)
            os.replace(tmp, path)
            self._next += 1
            self.pending = []
            if csv:
                self.write_csv()

    def write_csv(self) -> None:
        import pyarrow.csv as pcsv

        rows = read_rows(self.out)
        if rows.num_rows:
            tmp = self.out / f".{CSV_FILE}.tmp"
            pcsv.write_csv(rows, tmp)
            os.replace(tmp, self.out / CSV_FILE)


def _clean(row: dict) -> dict:
    """numpy scalars as Python ones; NaN stays a float NaN (Parquet keeps it)."""
    out = {}
    for k, v in row.items():
        out[k] = v.item() if hasattr(v, "item") and not isinstance(v, (str, bytes)) else v
    return out
