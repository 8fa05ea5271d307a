"""The planner as a policy for an hmpc env: the env side of :class:`planners.policy.HMPCPolicy`.

``planners`` never imports the simulator, so the wiring lives here::

    from hmpc_env.policy import policy_for

    policy = policy_for(env, mode="hmpc")   # was HMPCPolicy.from_env(env, mode="hmpc")
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from planners.hierarchical import PlannerConfig
from planners.lower.mpcc import MPCC
from planners.types import VehicleParams

if TYPE_CHECKING:
    from planners.policy import HMPCPolicy


def planner_config_for(env, mode: str | None = None, config: PlannerConfig | None = None) -> PlannerConfig:
    """The planner config for an hmpc env: the scenario's ``planner:`` section unless ``config``
    is given, ``mode`` on top, the env's ego vehicle for both levels (one vehicle: ``env.params``,
    the one the env simulates, from the scenario's ``vehicle`` and ``vehicle_overrides`` keys),
    and the command period of the env's policy frequency."""
    base = env.unwrapped
    return scenario_planner_config(base.scenario, getattr(base, "params", None), mode, config)


def scenario_planner_config(scenario: Any, vehicle: VehicleParams | None, mode: str | None = None,
                            config: PlannerConfig | None = None) -> PlannerConfig:
    """:func:`planner_config_for` from a scenario config (hmpc_env.config.ScenarioConfig) and
    the ego's vehicle (None: the planner config's own)."""
    if config is None:
        config = scenario.planner  # validated with the scenario (hmpc_env.config)
    if mode is not None:
        config = dataclasses.replace(config, mode=mode)
    vehicle = vehicle or config.lower.vehicle
    # the command is held for one env step: plan and warm-start shift on that period
    dt = 1.0 / scenario.policy_frequency
    return dataclasses.replace(config, command_dt=dt,
                               upper=dataclasses.replace(config.upper, vehicle=vehicle),
                               lower=dataclasses.replace(config.lower, cycle_dt=dt, vehicle=vehicle))


def policy_for(env, mode: str | None = None, config: PlannerConfig | None = None) -> HMPCPolicy:
    """An :class:`HMPCPolicy` observing ``env`` through a :class:`PlannerAdapter`, its command
    clipped to the ego's physical bounds; ``policy.reset()`` also resets the adapter. Given no
    human action, ``predict`` takes the env's human's proposal (``info["human_action"]``), so
    SB3's ``evaluate_policy`` runs it on a VecEnv of this one env. Its command is physical: an env
    with ``action: normalized`` takes ``env.unwrapped.action_from_command(command)``."""
    from hmpc_env.adapter import PlannerAdapter
    from planners.policy import HMPCPolicy

    config = planner_config_for(env, mode, config)
    adapter = PlannerAdapter(env, horizon=config.lower.horizon, config=getattr(env.unwrapped.scenario, "adapter", None))
    space = env.unwrapped.physical_space()  # the planner commands in physical units, whatever the env's action key
    base = env.unwrapped
    policy = HMPCPolicy(adapter.planning_input, config, space.low, space.high,
                        observation_shape=env.observation_space.shape,
                        default_human=lambda: base.human_proposal())
    policy.resets.append(adapter.reset)
    return policy


def start_solver_builds(scenario: Any, mode: str) -> list[Any]:
    """Start building the solvers a ``mode`` planner of ``scenario``'s env will use, and return
    them without waiting: hold them until the planner is built, which then finds them in the
    process's solver cache (:data:`planners.lower.mpcc._SOLVERS`). ``hmpc eval`` calls this
    before it imports the simulator, so on a cold cache the compiler runs while highway-env
    imports (CommonRoad reads its scenario file here for the ego's speed bound). Where no ego is
    known (``ScenarioConfig.ego_vehicle`` is None: an unusable planning problem), nothing starts."""
    vehicle = scenario.ego_vehicle()
    if vehicle is None:
        return []
    config = scenario_planner_config(scenario, vehicle, mode, scenario.planner_for(vehicle))
    return MPCC(config.lower).start_builds(config.upper.fit_order, defer_small=True)  # as HierarchicalPlanner
