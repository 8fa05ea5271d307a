"""The planner as a policy: (observation, human action) -> vehicle command.

It follows stable-baselines3's ``predict`` contract (returns ``(actions, state)``, a batch of
observations in, a batch of actions out) so that it drops into code written for SB3 policies,
``stable_baselines3.common.evaluation.evaluate_policy`` included, for one env: a planner plans
for the one scene its ``observe`` callable reads, so a batch of more than one observation is a
``ValueError``. What the planner needs beyond the observation (the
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
    :param observation_shape: the shape of one observation, which tells a batch from a single one
        (without it an observation of more than one dimension is a batch).
    :param default_human: the human's proposal when ``predict`` gets none (e.g. the env's scripted
        human, as SB3's ``evaluate_policy`` passes no human action); without it, no input.
    """

    def __init__(self, observe: Callable[[np.ndarray | None], PlanningInput], config: PlannerConfig | None = None,
                 low: ArrayLike | None = None, high: ArrayLike | None = None,
                 observation_shape: tuple[int, ...] | None = None,
                 default_human: Callable[[], np.ndarray] | None = None) -> None:
        self.observe = observe
        self.observation_shape = observation_shape
        self.default_human = default_human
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

    def _batch_size(self, observation: Any) -> int | None:
        """None for a single observation, else the batch's length."""
        if observation is None:
            return None
        obs = np.asarray(observation)
        one = len(self.observation_shape) if self.observation_shape is not None else 1
        if obs.ndim == one + 1:
            return int(obs.shape[0])
        if obs.ndim == one:
            return None
        raise ValueError(f"HMPCPolicy.predict: an observation of shape {obs.shape} is neither one observation "
                         f"({one}-D) nor a batch of them ({one + 1}-D)")

    def predict(self, observation: Any = None, state: Any = None, episode_start: ArrayLike | None = None,
                deterministic: bool = True, human_action: np.ndarray | None = None) -> tuple[np.ndarray, None]:
        """The command for the current step, shaped like SB3's: (2,) for one observation, (1, 2)
        for a batch of one. ``human_action`` is the human's proposal (``info["human_action"]``,
        or a batch of one); without it ``default_human()``, else no input."""
        batch = self._batch_size(observation)
        if batch is not None and batch != 1:
            raise ValueError(f"HMPCPolicy.predict: got a batch of {batch} observations; the planner plans for the one "
                             f"env its observe callable reads, so use a batch of one (a VecEnv of one env) or one "
                             f"policy per env")
        if episode_start is not None and np.any(episode_start):
            self.reset()
        if human_action is None and self.default_human is not None:
            human_action = self.default_human()
        if human_action is not None:
            human_action = np.asarray(human_action, dtype=float).reshape(-1)
        inp = self.observe(human_action)
        self.last_input = inp
        self.last = self.planner.plan(inp)
        action = np.asarray(self.last.command, dtype=np.float32)
        if self.low is not None:
            action = np.clip(action, self.low, self.high)
        return (action[None] if batch is not None else action), None
