"""Scenario envs; ids are registered with gymnasium on ``import hmpc_env``."""
from __future__ import annotations

ENVS = {
    "HMPCOvertake-v0": "hmpc_env.envs.scenarios:OvertakeEnv",
    "HMPCLeftTurn-v0": "hmpc_env.envs.scenarios:LeftTurnEnv",
    "HMPCSharedControl-v0": "hmpc_env.envs.scenarios:SharedControlEnv",
    "HMPCMultiLane-v0": "hmpc_env.envs.scenarios:MultiLaneEnv",
    "HMPCGrid-v0": "hmpc_env.envs.scenarios:GridEnv",
    "HMPCMap-v0": "hmpc_env.envs.map_env:MapEnv",
    "HMPCCommonRoad-v0": "hmpc_env.envs.commonroad_env:CommonRoadEnv",
}
# each env's config class (its env's ``Config``), importable without the simulator
CONFIGS = {
    "HMPCOvertake-v0": "hmpc_env.envs.configs:OvertakeConfig",
    "HMPCLeftTurn-v0": "hmpc_env.envs.configs:LeftTurnConfig",
    "HMPCSharedControl-v0": "hmpc_env.envs.configs:SharedControlConfig",
    "HMPCMultiLane-v0": "hmpc_env.envs.configs:MultiLaneConfig",
    "HMPCGrid-v0": "hmpc_env.envs.configs:GridConfig",
    "HMPCMap-v0": "hmpc_env.envs.configs:MapConfig",
    "HMPCCommonRoad-v0": "hmpc_env.envs.configs:CommonRoadConfig",
}


def env_class(env_id: str):
    """The env class registered under ``env_id`` (as named in a scenario file's ``env`` key)."""
    from importlib import import_module

    from hmpc_env.errors import ConfigError

    if env_id not in ENVS:
        raise ConfigError(f"unknown env '{env_id}'; known: {', '.join(ENVS)}")
    module, name = ENVS[env_id].split(":")
    return getattr(import_module(module), name)


def config_class(env_id: str):
    """The config class of the env registered under ``env_id`` (from :mod:`hmpc_env.envs.configs`)."""
    from importlib import import_module

    from hmpc_env.errors import ConfigError

    if env_id not in CONFIGS:
        raise ConfigError(f"unknown env '{env_id}'; known: {', '.join(ENVS)}")
    module, name = CONFIGS[env_id].split(":")
    return getattr(import_module(module), name)
