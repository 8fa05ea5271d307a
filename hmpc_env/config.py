"""Scenario configs: YAML files in ``scenarios/`` loaded into validated frozen dataclasses.

Each scenario env declares a config dataclass whose fields carry ``metadata`` with a range
(``min``/``max``), allowed values (``choices``) and a one-line ``doc``. Loading checks every
key: an unknown key or a bad value raises :class:`ConfigError` naming the file (or "config
override") and the key, before anything is built.
"""
from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import yaml

from hmpc_env.errors import ConfigError  # defined apart so that hmpc_env.envs need not import config
from scenarios import scenario_names, scenario_path


def option(default, doc: str, *, min=None, max=None, choices=None):
    """A config field with its documentation and its valid range."""
    meta = {"doc": doc, "min": min, "max": max, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ScenarioConfig:
    """Keys every scenario has."""

    env: str = option("", "registered env id this scenario runs in")
    description: str = option("", "one line shown by `hmpc list`")
    human: str = option("lane-keep", "scripted human driver proposing u^h (hmpc_env.humans)")
    human_speed: float = option(0.0, "target speed of the scripted human [m/s]; 0 = the ego's start speed", min=0.0, max=30.0)
    traffic: int = option(0, "number of extra IDM vehicles", min=0, max=50)
    policy_frequency: int = option(10, "planner / action rate [Hz]", min=1, max=100)
    simulation_frequency: int = option(20, "integration rate [Hz], a multiple of policy_frequency", min=1, max=1000)
    duration: float = option(20.0, "episode length before truncation [s]", min=0.1, max=3600.0)
    ego_speed: float = option(5.0, "ego speed at reset [m/s]", min=0.0, max=16.67)
    randomize: bool = option(True, "randomise the scenario per seed within the documented ranges")
    arrive_margin: float = option(5.0, "distance before the route's end that counts as arrival [m]", min=0.0, max=100.0)
    observed_vehicles: int = option(5, "nearby vehicles in the observation", min=0, max=50)
    planner: dict = option({}, "planner settings passed to planners (validated there)")

    def __post_init__(self):
        if self.simulation_frequency % self.policy_frequency:
            raise ConfigError(
                f"simulation_frequency ({self.simulation_frequency}) must be a multiple of "
                f"policy_frequency ({self.policy_frequency})")


def _check_value(f: dataclasses.Field, hint, value, where: str):
    meta = f.metadata
    if get_origin(hint) is tuple:  # a list of numbers in YAML
        item = get_args(hint)[0]
        ok = int if item is int else (int, float)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, ok) and not isinstance(v, bool) for v in value):
            kind = "integers" if item is int else "numbers"
            raise ConfigError(f"{where}: key '{f.name}' must be a list of {kind}, got {value!r}")
        for v in value:
            _check_range(f, v, where)
            if f.metadata.get("choices") is not None and v not in f.metadata["choices"]:
                raise ConfigError(f"{where}: key '{f.name}' entries must be in {list(f.metadata['choices'])}, got {v!r}")
        return tuple(item(v) for v in value)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(hint, type) and (not isinstance(value, hint) or (hint in (int, float) and isinstance(value, bool))):
        raise ConfigError(f"{where}: key '{f.name}' must be {hint.__name__}, got {value!r}")
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise ConfigError(f"{where}: key '{f.name}' must be one of {list(meta['choices'])}, got {value!r}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        _check_range(f, value, where)
    return value


def _check_range(f: dataclasses.Field, value, where: str) -> None:
    meta = f.metadata
    if value != value:
        raise ConfigError(f"{where}: key '{f.name}' is NaN")
    if meta.get("min") is not None and value < meta["min"]:
        raise ConfigError(f"{where}: key '{f.name}' = {value!r} is below its minimum {meta['min']}")
    if meta.get("max") is not None and value > meta["max"]:
        raise ConfigError(f"{where}: key '{f.name}' = {value!r} is above its maximum {meta['max']}")


def build_config(cls, values: dict[str, Any], where: str, base=None):
    """Validate ``values`` against ``cls`` (on top of ``base``, an instance) and build it."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a mapping of keys to values, got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = get_type_hints(cls)
    checked = {}
    for key, value in values.items():
        if key not in fields:
            close = difflib.get_close_matches(str(key), fields, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(f"{where}: unknown key '{key}'{hint}; known keys: {', '.join(sorted(fields))}")
        checked[key] = _check_value(fields[key], hints[key], value, where)
    try:
        return dataclasses.replace(base, **checked) if base is not None else cls(**checked)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def read_yaml(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        names = ", ".join(scenario_names())
        raise ConfigError(f"{path}: no such scenario file (scenarios: {names})")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a scenario file must be a mapping of keys to values")
    return data


def load_scenario(name: str, cls=None, overrides: dict | None = None):
    """Load ``scenarios/<name>.yaml`` (or a YAML path) into ``cls`` with ``overrides`` on top."""
    path = scenario_path(name)
    data = read_yaml(path)
    if cls is None:
        from hmpc_env.envs import env_class  # the env named in the file decides the schema

        cls = env_class(data.get("env", "")).Config
    config = build_config(cls, data, str(path))
    if overrides:
        config = build_config(cls, overrides, "config override", base=config)
    return config


def describe(cls) -> list[tuple[str, Any, str]]:
    """(key, default, doc) of every key of a config class, for docs and `--help`."""
    out = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out.append((f.name, default, f.metadata.get("doc", "")))
    return out
