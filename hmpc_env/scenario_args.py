"""Scenario environments from the command line's arguments: scenario names (or gym ids, or YAML
paths), ``--set key=value`` overrides, and the env built from both (shared by ``hmpc eval``,
``hmpc stress`` and the tests)."""
from __future__ import annotations

from pathlib import Path

import yaml

from hmpc_env.errors import ConfigError


def parse_sets(items: list[str]) -> dict:
    """``key=value`` pairs (values read as YAML); ``planner.key=value`` goes to the planner section."""
    return parse_sets_labelled(items)[0]


def parse_sets_labelled(items: list[str]) -> tuple[dict, dict]:
    """The nested overrides of ``--set`` items and, per key path, the item that set it (so an
    error names the item, not the scenario file)."""
    out: dict = {}
    labels: dict = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        *parents, leaf = key.split(".")
        if not all(parents) or not leaf:
            raise ConfigError(f"--set {item}: empty key in {key!r}")
        node = out
        for k, part in enumerate(parents):  # planner.lower.n_obstacles=6 -> {"planner": {"lower": {...}}}
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item}: '{'.'.join(parents[:k + 1])}' is both a value and a section")
        if isinstance(node.get(leaf), dict):
            raise ConfigError(f"--set {item}: '{key}' is both a value and a section")
        node[leaf] = value
        labels[tuple(key.split("."))] = f"--set {item}"
    return out, labels


def _int_at_least(text: str, least: int) -> int:
    import argparse

    n = int(text)
    if n < least:
        raise argparse.ArgumentTypeError(f"must be >= {least}, got {n}")
    return n


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (``--episodes``, ``--workers``, ...)."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (``--dagger``, ``--critic-steps``)."""
    return _int_at_least(text, 0)


def make_env(scenario: str, overrides: dict, render: bool, labels: dict | None = None, config=None):
    """The env of a scenario with ``overrides`` on top; the file and then the overrides are
    validated first, so an error names the file or the ``--set`` item (``labels``). ``config``:
    that validation's result when the caller has it already."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401  (registers the envs)
    from hmpc_env.config import load_scenario

    if config is None:
        config = load_scenario(scenario, overrides=overrides, labels=labels, source="--set")
    return gym.make(config.env, config=overrides, scenario=scenario, render_mode="rgb_array" if render else None)


def env_and_controller(scenario: str, overrides: dict, controller: str, render: bool = False,
                       labels: dict | None = None):
    """:func:`make_env` and its ``controller`` (hmpc_env.controllers.make_controller). On a cold
    solver cache the planner's solvers start compiling after the scenario is read and before the
    simulator is imported (:func:`hmpc_env.policy.start_solver_builds`), so gcc and the imports
    share the cores."""
    from hmpc_env.config import load_scenario
    from hmpc_env.policy import start_solver_builds

    config = load_scenario(scenario, overrides=overrides, labels=labels, source="--set")
    early = start_solver_builds(config, controller) if controller != "human" else []
    from hmpc_env.controllers import make_controller

    env = make_env(scenario, overrides, render, labels=labels, config=config)
    made = make_controller(controller, env)
    del early  # the planner holds them now
    return env, made


def resolve_scenario(name: str) -> str:
    """A scenario name (``left-turn``), a YAML path, or a gym id (``HMPCLeftTurn-v0``: the env's
    default scenario) as the scenario name or path to load; ConfigError with the close names
    otherwise."""
    import difflib

    from hmpc_env.envs import ENVS, env_class
    from scenarios import scenario_names

    names = scenario_names()
    if name in names or Path(name).suffix in (".yaml", ".yml"):
        return name
    ids = {i.lower(): i for i in ENVS}
    if name.lower() in ids:
        return env_class(ids[name.lower()]).SCENARIO
    lowered = {n.lower(): n for n in names}
    if name.lower() in lowered:
        return lowered[name.lower()]
    pool = {**lowered, **ids}
    close = [pool[c] for c in difflib.get_close_matches(name.lower(), list(pool), n=3, cutoff=0.5)]
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    raise ConfigError(f"unknown scenario {name!r}{hint} (scenarios: {', '.join(names)}; gym ids: {', '.join(ENVS)}; "
                      f"or a .yaml path)")
