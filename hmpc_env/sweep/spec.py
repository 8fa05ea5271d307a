"""A sweep's points from the command line: ``--grid KEY=v1,v2,...`` (a full factorial grid, in
the order the keys are given) or ``--random N --range KEY=lo:hi[:log]`` (N points drawn by a
numpy Generator seeded by the sweep's seed). Keys are dotted like ``--set`` (``planner.beta41``,
``ego_speed``); values are read as YAML like ``--set``'s. Each point's overrides are validated
through the typed config layer before any episode runs, so a bad spec fails at once, named."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import yaml

from hmpc_env.errors import ConfigError


@dataclass(frozen=True)
class Range:
    """``KEY=lo:hi[:log]``: uniform in [lo, hi], or log-uniform."""

    key: str
    lo: float
    hi: float
    log: bool = False
    spec: str = ""  # the --range item, for errors


@dataclass(frozen=True)
class Point:
    """One setting of the swept keys."""

    index: int
    values: dict = field(default_factory=dict)  # dotted key -> value
    labels: dict = field(default_factory=dict)  # key path (tuple) -> the spec item that set it

    @property
    def label(self) -> str:
        return " ".join(f"{k}={format_value(v)}" for k, v in self.values.items()) or "(defaults)"

    @property
    def overrides(self) -> dict:
        return nest(self.values)


def format_value(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def nest(values: dict) -> dict:
    """``{"planner.beta41": 1}`` -> ``{"planner": {"beta41": 1}}``."""
    out: dict = {}
    for key, value in values.items():
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def _key(item: str, flag: str) -> tuple[str, str]:
    if "=" not in item:
        raise ConfigError(f"{flag} {item!r}: expected KEY=... (e.g. {flag} planner.beta41=0.5,1,2)")
    key, rest = item.split("=", 1)
    key = key.strip()
    if not key or not all(key.split(".")):
        raise ConfigError(f"{flag} {item!r}: empty key in {key!r}")
    return key, rest


def _yaml(raw: str):
    try:
        return yaml.safe_load(raw)
    except yaml.YAMLError:
        return raw


def parse_grid(items: list[str]) -> dict[str, tuple[list, str]]:
    """``--grid`` items -> dotted key -> (values, the item)."""
    out: dict[str, tuple[list, str]] = {}
    for item in items:
        key, rest = _key(item, "--grid")
        raw = [r.strip() for r in rest.split(",")]
        if not rest.strip() or any(not r for r in raw):
            raise ConfigError(f"--grid {item!r}: empty value in {rest!r}; expected KEY=v1,v2,...")
        if key in out:
            raise ConfigError(f"--grid {item!r}: key {key!r} is already swept by --grid {out[key][1]!r}")
        values = [_yaml(r) for r in raw]
        if len({repr(v) for v in values}) < len(values):
            raise ConfigError(f"--grid {item!r}: a value is repeated")
        out[key] = (values, item)
    return out


def parse_range(item: str) -> Range:
    key, rest = _key(item, "--range")
    parts = rest.split(":")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2].strip() not in ("log", "lin", "")):
        raise ConfigError(f"--range {item!r}: expected KEY=lo:hi or KEY=lo:hi:log")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"--range {item!r}: lo and hi must be numbers, got {parts[0]!r} and {parts[1]!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"--range {item!r}: lo and hi must be finite")
    if lo >= hi:
        raise ConfigError(f"--range {item!r}: lo ({lo:g}) must be below hi ({hi:g})")
    log = len(parts) == 3 and parts[2].strip() == "log"
    if log and lo <= 0:
        raise ConfigError(f"--range {item!r}: a log range needs lo > 0, got {lo:g}")
    return Range(key, lo, hi, log, item)


def parse_ranges(items: list[str]) -> list[Range]:
    ranges = [parse_range(item) for item in items]
    keys = [r.key for r in ranges]
    for k in keys:
        if keys.count(k) > 1:
            raise ConfigError(f"--range: key {k!r} is given twice")
    return ranges


def grid_points(grid: dict[str, tuple[list, str]]) -> list[Point]:
    """Every combination, the last key varying fastest."""
    keys = list(grid)
    labels = {tuple(k.split(".")): f"--grid {grid[k][1]}" for k in keys}
    return [Point(i, dict(zip(keys, combo)), labels)
            for i, combo in enumerate(itertools.product(*(grid[k][0] for k in keys)))]


def random_points(ranges: list[Range], n: int, seed: int) -> list[Point]:
    """``n`` points drawn from a Generator seeded by ``seed`` (the same seed draws the same points)."""
    if n < 1:
        raise ConfigError(f"--random {n}: must be >= 1")
    if not ranges:
        raise ConfigError("--random N needs at least one --range KEY=lo:hi[:log]")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    labels = {tuple(r.key.split(".")): f"--range {r.spec}" for r in ranges}
    points = []
    for i in range(n):
        values = {}
        for r in ranges:
            u = float(rng.uniform())
            v = math.exp(math.log(r.lo) + u * (math.log(r.hi) - math.log(r.lo))) if r.log else r.lo + u * (r.hi - r.lo)
            values[r.key] = float(f"{v:.6g}")  # short, and read back exactly from a label or a CSV
        points.append(Point(i, values, labels))
    return points


def validate(scenarios: list[str], humans: list[str | None], points: list[Point], fixed: dict,
             fixed_labels: dict) -> None:
    """Every (scenario, human, point) through :func:`hmpc_env.config.load_scenario`, before any
    episode runs: an unknown key or a bad value raises ConfigError naming the spec item."""
    from hmpc_env.config import load_scenario, merge

    for scenario in scenarios:
        for human in humans:
            for point in points:
                overrides = task_overrides(fixed, human, point)
                labels = _with_shortcuts({**fixed_labels, **point.labels})
                if human is not None:
                    labels[("human",)] = f"--human {human}"
                load_scenario(scenario, overrides=merge(overrides, {}), labels=labels, source="--set")


def _with_shortcuts(labels: dict) -> dict:
    """Labels also under the path a shortcut key moves to (planner.beta41 -> planner.lower.weights.beta41,
    :data:`hmpc_env.config.SHORTCUTS`), so a check of the moved key names the spec item."""
    import dataclasses

    from hmpc_env.config import SHORTCUTS
    from planners.hierarchical import PlannerConfig

    inner, target = SHORTCUTS[PlannerConfig]
    names = {f.name for f in dataclasses.fields(target)}
    out = dict(labels)
    for path, label in labels.items():
        if len(path) == 2 and path[0] == "planner" and path[1] in names:
            out[("planner", *inner) + (path[1],)] = label
    return out


def task_overrides(fixed: dict, human: str | None, point: Point) -> dict:
    """The scenario overrides of one task: ``--set``, then the point's keys, then the human."""
    from hmpc_env.config import merge

    out = merge(fixed, point.overrides)
    if human is not None:
        out["human"] = human
    return out


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def swept_types(points: list[Point]) -> dict[str, str]:
    """The column type of each swept key: ``float64`` when every value is a number, else ``string``."""
    keys = list(points[0].values) if points else []
    return {k: "float64" if all(_number(p.values[k]) for p in points) else "string" for k in keys}


def column_values(point: Point, types: dict[str, str]) -> dict:
    """The point's values as its row's columns (numbers as floats, anything else as YAML text)."""
    out: dict[str, float | str] = {}
    for k, v in point.values.items():
        if types[k] == "float64":
            out[k] = float(v)
        else:
            out[k] = v if isinstance(v, str) else yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()
    return out
