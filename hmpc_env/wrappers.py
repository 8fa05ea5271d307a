"""Gymnasium wrappers around the hmpc envs."""
from __future__ import annotations

import gymnasium as gym
import numpy as np


class SharedControl(gym.Wrapper):
    """The agent drives as the human; the planner's command is what the car receives.

    The wrapped env's action (the human's input u^h, same space) goes through the policy's
    ``predict(obs, human_action=...)``; ``info`` gains ``human_input`` (what the agent gave),
    ``plan_level`` (the :class:`planners.types.PlanLevel` that served the cycle), ``plan_fallback`` and
    ``cycle_ms``. Any agent, an SB3 one included, can train or be
    evaluated "under the planner" this way.
    """

    def __init__(self, env: gym.Env, policy=None, mode: str = "hmpc"):
        super().__init__(env)
        if policy is None:
            from hmpc_env.policy import policy_for

            policy = policy_for(env, mode=mode)
        self.policy = policy
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.policy.reset()
        self._obs = obs
        return obs, info

    def step(self, action):
        human = np.asarray(action, dtype=np.float32)
        command, _ = self.policy.predict(self._obs, human_action=human)
        obs, reward, terminated, truncated, info = self.env.step(command)
        self._obs = obs
        res = self.policy.last
        applied = info["applied_action"]
        info = dict(info, human_input=human, plan_level=res.status, plan_fallback=res.fallback, cycle_ms=res.timings.total_ms,
                    # the intervention is against the agent driving as the human, not the scripted one
                    intervention_accel=float(applied[0] - human[0]), intervention_steer=float(applied[1] - human[1]))
        return obs, reward, terminated, truncated, info
