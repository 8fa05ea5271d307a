"""The env a surrogate driver learns in, built from names and plain values only, so that a
``functools.partial`` of :func:`make_training_env` is the factory SubprocVecEnv workers pickle.

The agent's action is the human's command: with ``under="none"`` it drives the car alone; with
``under="hmpc"`` or ``"blend"`` the planner shares control inside ``step``
(:class:`hmpc_env.wrappers.SharedControl`) and the reward is computed on what the car did. The
agent is an imperfect human through :class:`hmpc_env.wrappers.HumanLikeness` (the scenario's
``human_likeness:`` keys).
"""
from __future__ import annotations

import gymnasium as gym

from hmpc_env.config import merge

UNDER = ("none", "hmpc", "blend")
# what a learning agent needs by default; --set wins over each
TRAINING_DEFAULTS = {"action": "normalized", "observation": "preview", "normalize_observation": True, "human": "idle",
                     "measure_clearance": False}


def training_overrides(overrides: dict | None) -> dict:
    """The training defaults with the user's overrides on top."""
    return merge(TRAINING_DEFAULTS, overrides or {})


def make_training_env(scenario: str, overrides: dict | None = None, under: str = "none") -> gym.Env:
    """The env of ``scenario`` (a name or a YAML path) with ``overrides`` (already merged with
    :func:`training_overrides` by the caller when wanted), the planner on top for ``under``, and
    the human-likeness wrapper outermost."""
    import hmpc_env  # noqa: F401  (registers the ids in a fresh worker)
    from hmpc_env.config import load_scenario
    from hmpc_env.wrappers import HumanLikeness, SharedControl

    if under not in UNDER:
        raise ValueError(f"under must be one of {', '.join(UNDER)}, got {under!r}")
    config = load_scenario(scenario, overrides=overrides)
    env = gym.make(config.env, config=dict(overrides or {}), scenario=scenario)
    if under != "none":
        env = SharedControl(env, mode=under)
    return HumanLikeness(env)
