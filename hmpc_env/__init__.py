"""hmpc's world: roads with lane metadata, the paper's ego, scenarios as Gymnasium envs."""
from gymnasium.envs.registration import register, registry

from hmpc_env.envs import ENVS

for _id, _entry in ENVS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry)

__all__ = ["ENVS"]
