"""Issue 9, item 8: the default backend's commands must not chatter.

After the driver's 36 deg step in Scenario III the human's input is constant, so the applied
steering should settle smoothly. With sqpmethod's line search inside the one real-time
iteration, every other cycle stopped half way to the QP step and the applied steering reversed
direction at every step (38 times in the last 4 s, over a 1 deg band); the full SQP reversed
none. The test counts reversals: sign changes of the command's step-to-step difference, ignoring
differences below 1e-4 rad.
"""
from math import radians

import numpy as np
import pytest

from hmpc_env.cli import _make_env
from hmpc_env.controllers import make_controller
from hmpc_env.runner import run_episode

pytestmark = pytest.mark.slow

EPS = 1e-4  # [rad] differences below this are not a direction


def reversals(x: np.ndarray, eps: float = EPS) -> int:
    """Sign changes of the step-to-step difference of x, differences below eps ignored."""
    d = np.diff(np.asarray(x, dtype=float))
    d = d[np.abs(d) > eps]
    return int(np.sum(np.sign(d[1:]) != np.sign(d[:-1])))


def test_reversals_counts_direction_changes_only():
    assert reversals([0, 1, 2, 3]) == 0
    assert reversals([0, 1, 0, 1, 0]) == 3
    assert reversals([0, 1, 1 + 1e-6, 1, 2]) == 0  # below eps: no direction


def _tail(overrides: dict, seconds: float = 4.0):
    # a generous cycle budget: this checks the commands, not the machine's load
    planner = {"budget_ms": 1000.0, **overrides.get("planner", {})}
    env = _make_env("shared-control", {**overrides, "planner": planner}, render=False)
    ep = run_episode(env, make_controller("hmpc", env), seed=0)
    n = int(round(seconds * env.unwrapped.scenario.policy_frequency))
    applied = np.array([s["applied_steer"] for s in ep.steps])
    human = np.array([s["human_steer"] for s in ep.steps])
    return ep, applied[-n:], human[-n:]


def test_default_backend_does_not_chatter_after_the_step():
    ep, applied, human = _tail({})
    assert ep.metrics["fallbacks"] == 0 and not ep.metrics["offroad"], ep.metrics
    assert reversals(human) == 0  # the human holds the step: any reversal is the planner's
    assert reversals(applied) <= 2, np.degrees(applied)
    # the same commands as the converged SQP, within a small fraction of a degree
    _, converged, _ = _tail({"planner": {"lower": {"solver": {"backend": "sqp"}}}})
    assert np.max(np.abs(applied - converged)) < radians(0.05), np.degrees(applied - converged)
