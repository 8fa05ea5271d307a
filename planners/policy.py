"""The planner as a policy: (observation, human action) -> vehicle command.

It follows stable-baselines3's ``predict`` convention (returns ``(action, state)``) so that it
drops into code written for SB3 policies. What the planner needs beyond the observation (the
road ahead, the other vehicles' predictions) comes from an ``observe`` callable that returns a
:class:`planners.types.PlanningInput`; ``hmpc_env.policy.policy_for(env, mode)`` wires it to an hmpc env.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from planners.hierarchical import CycleResult, HierarchicalPlanner, PlannerConfig
from planners.types import PlanningInput


class HMPCPolicy:
    """Shared-control policy around :class:`HierarchicalPlanner`.

    :param observe: ``observe(human_action) -> PlanningInput`` for the current state.
    :param config: the planner's config (its ``mode`` picks hmpc / auto / human / blend).
    :param low, high: the action space's bounds; the command is clipped to them.
    """

    def __init__(self, observe: Callable[[np.ndarray | None], PlanningInput], config: PlannerConfig | None = None,
                 low: ArrayLike | None = None, high: ArrayLike | None = None) -> None:
        self.observe = observe
        self.planner = HierarchicalPlanner(config)
        self.low = None if low is None else np.asarray(low, dtype=np.float32)
        self.high = None if high is None else np.asarray(high, dtype=np.float32)
        self.last: CycleResult | None = None
        self.last_input: PlanningInput | None = None
        self.resets: list[Callable[[], None]] = []  # called by reset(), e.g. the adapter's

    def reset(self) -> None:
        self.planner.reset()
        for reset in self.resets:
            reset()
        self.last = None

    def predict(self, observation: Any = None, state: Any = None, episode_start: ArrayLike | None = None,
                deterministic: bool = True, human_action: np.ndarray | None = None) -> tuple[np.ndarray, None]:
        """The command for the current step. ``human_action`` is the human's proposal
        (``info["human_action"]``); without it the human is taken to give no input."""
        if episode_start is not None and np.any(episode_start):
            self.reset()
        inp = self.observe(human_action)
        self.last_input = inp
        self.last = self.planner.plan(inp)
        action = np.asarray(self.last.command, dtype=np.float32)
        if self.low is not None:
            action = np.clip(action, self.low, self.high)
        return action, None
