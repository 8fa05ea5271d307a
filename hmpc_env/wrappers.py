"""Gymnasium wrappers around the hmpc envs."""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from hmpc_env.envs.spaces import to_physical
from hmpc_env.humans.likeness import Imperfections


class SharedControl(gym.Wrapper):
    """The agent drives as the human; the planner's command is what the car receives.

    The agent's action (the human's input u^h, in the wrapped env's action space, physical or
    normalized) goes through the policy's ``predict(obs, human_action=...)`` in physical units;
    the reward is the wrapped env's, computed on what the car did. ``info`` gains ``human_input``
    (what the agent gave, physical), ``plan_level`` (the :class:`planners.types.PlanLevel` that
    served the cycle), ``plan_fallback`` and ``cycle_ms``. Any agent, an SB3 one included, can
    train or be evaluated "under the planner" this way (``hmpc train-human --under hmpc``).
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
        base = self.env.unwrapped
        human = np.asarray(action, dtype=np.float32)
        if base.scenario.action == "normalized":
            human = to_physical(base.check_action(human), base.params).astype(np.float32)
        command, _ = self.policy.predict(self._obs, human_action=human)
        obs, reward, terminated, truncated, info = self.env.step(base.action_from_command(command))
        self._obs = obs
        res = self.policy.last
        applied = info["applied_action"]
        info = dict(info, human_input=human, plan_level=res.status, plan_fallback=res.fallback,
                    plan_obstacle_brake=res.obstacle_brake, cycle_ms=res.timings.total_ms,
                    # the intervention is against the agent driving as the human, not the scripted one
                    intervention_accel=float(applied[0] - human[0]), intervention_steer=float(applied[1] - human[1]))
        return obs, reward, terminated, truncated, info


class HumanLikeness(gym.Wrapper):
    """The agent as an imperfect human: its actions reach the env ``delay_steps`` late and noisy,
    and during attention lapses it sees a frozen observation (:class:`Imperfections`). Seeded by
    ``reset(seed=...)``; the keys default to the scenario's ``human_likeness:`` section."""

    def __init__(self, env: gym.Env, config=None):
        super().__init__(env)
        scenario = env.unwrapped.scenario  # type: ignore[attr-defined]  # an hmpc env
        space = env.action_space
        assert isinstance(space, gym.spaces.Box), "a Box action space"
        self.imperfections = Imperfections(config or scenario.human_likeness, 1.0 / scenario.policy_frequency,
                                           space.low, space.high)
        self._rng = np.random.default_rng()

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0x4C1])  # its own stream: the env's draws stay as they were
        self.imperfections.reset(self._rng)
        return self.imperfections.observe(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.imperfections.act(action))
        return self.imperfections.observe(obs), reward, terminated, truncated, info
