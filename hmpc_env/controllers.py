"""Controllers by name for closed-loop runs: the human alone, or the planner in a mode."""
from __future__ import annotations

from hmpc_env.runner import HumanController

PLANNER_MODES = ("hmpc", "auto", "blend", "filter")
CONTROLLERS = ("hmpc", "auto", "human", "blend", "filter")  # every name make_controller takes


def make_controller(name: str, env):
    """``human`` passes the human's input through; ``hmpc``, ``auto``, ``blend`` and ``filter`` run the
    planner in that mode (planners.hierarchical.PlannerConfig.mode)."""
    if name == "human":
        return HumanController()
    if name in PLANNER_MODES:
        from hmpc_env.shared_control import PlannerController

        return PlannerController(env, mode=name)
    raise ValueError(f"unknown controller '{name}'; known: human, {', '.join(PLANNER_MODES)}")
