"""The planner as a policy for an hmpc env: the env side of :class:`planners.policy.HMPCPolicy`.

``planners`` never imports the simulator, so the wiring lives here::

    from hmpc_env.policy import policy_for

    policy = policy_for(env, mode="hmpc")   # was HMPCPolicy.from_env(env, mode="hmpc")
"""
from __future__ import annotations

import dataclasses

from hmpc_env.adapter import PlannerAdapter
from planners.hierarchical import PlannerConfig
from planners.policy import HMPCPolicy


def planner_config_for(env, mode: str | None = None, config: PlannerConfig | None = None) -> PlannerConfig:
    """The planner config for an hmpc env: the scenario's ``planner:`` section unless ``config``
    is given, ``mode`` on top, the env's ego vehicle for both levels (one vehicle), and the
    command period of the env's policy frequency."""
    base = env.unwrapped
    if config is None:
        config = base.scenario.planner  # validated with the scenario (hmpc_env.config)
    if mode is not None:
        config = dataclasses.replace(config, mode=mode)
    vehicle = getattr(base, "params", None) or config.lower.vehicle
    # the command is held for one env step: plan and warm-start shift on that period
    dt = 1.0 / base.scenario.policy_frequency
    return dataclasses.replace(config, command_dt=dt,
                               upper=dataclasses.replace(config.upper, vehicle=vehicle),
                               lower=dataclasses.replace(config.lower, cycle_dt=dt, vehicle=vehicle))


def policy_for(env, mode: str | None = None, config: PlannerConfig | None = None) -> HMPCPolicy:
    """An :class:`HMPCPolicy` observing ``env`` through a :class:`PlannerAdapter`, its command
    clipped to the ego's physical bounds; ``policy.reset()`` also resets the adapter. Given no
    human action, ``predict`` takes the env's human's proposal (``info["human_action"]``), so
    SB3's ``evaluate_policy`` runs it on a VecEnv of this one env. Its command is physical: an env
    with ``action: normalized`` takes ``env.unwrapped.action_from_command(command)``."""
    config = planner_config_for(env, mode, config)
    adapter = PlannerAdapter(env, horizon=config.lower.horizon, config=getattr(env.unwrapped.scenario, "adapter", None))
    space = env.unwrapped.physical_space()  # the planner commands in physical units, whatever the env's action key
    base = env.unwrapped
    policy = HMPCPolicy(adapter.planning_input, config, space.low, space.high,
                        observation_shape=env.observation_space.shape,
                        default_human=lambda: base.human_proposal())
    policy.resets.append(adapter.reset)
    return policy
