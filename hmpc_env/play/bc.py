"""Behaviour cloning from recordings: a human-driver surrogate fitted to what people did.

Each recording gives (observation, human command) pairs: the observation the env produced at a
step and the command the human proposed then, in physical units (``Recording.obs``,
``Recording.human``). :func:`fit_bc` builds an SB3 PPO model on the recorded env's spaces and
fits its ``ActorCriticPolicy``'s deterministic action (the Gaussian's mean) to those commands
by supervised regression with torch; the model is saved with ``model.save(PATH)`` beside its
sidecar (``PATH.zip`` -> ``PATH.json``), the learned humans' format ``hmpc-human/1``, so it drives
as ``human: model:PATH``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmpc_env.errors import ConfigError
from hmpc_env.play.recording import Recording, env_of, load
from hmpc_env.rl.imitation import fit_policy

SIDECAR_FORMAT = "hmpc-human/1"  # the learned humans' sidecar (hmpc_env.humans.learned)


def pairs(recordings: list[Recording]) -> tuple[np.ndarray, np.ndarray]:
    """The (observation, human command) pairs of the recordings, stacked; the commands clipped
    to the action space's bounds as the actuators take them."""
    obs = [r.obs for r in recordings]
    dims = {o.shape[1] for o in obs}
    if len(dims) != 1:
        raise ConfigError(f"recordings with different observation sizes {sorted(dims)}: fit one env at a time")
    return (np.concatenate(obs).astype(np.float32),
            np.concatenate([r.human[:len(r.obs)] for r in recordings]).astype(np.float32))


def fit_bc(recordings: list[str | Path | Recording], out_path: str | Path, epochs: int = 200, lr: float = 1e-3,
           batch_size: int = 256, seed: int = 0, command: str = "", env=None) -> Path:
    """Fit a policy to the recordings' human commands; returns the saved model's path (``.zip``).
    ``env``: the recorded env, if at hand (else it is made from the first recording's config)."""
    from stable_baselines3 import PPO

    from hmpc_env.provenance import package_version as version

    recs = [r if isinstance(r, Recording) else load(r) for r in recordings]
    if not recs:
        raise ConfigError("behaviour cloning needs at least one recording")
    envs = {r.meta["env"] for r in recs}
    if len(envs) != 1:
        raise ConfigError(f"recordings of different envs {sorted(envs)}: fit one env at a time")
    action = recs[0].meta["config"].get("action", "physical")
    if action != "physical":
        raise ConfigError(f"recorded env has action: {action}; behaviour cloning fits the human's physical "
                          f"commands (record with the default action: physical)")
    own = env is None
    env = env_of(recs[0]) if own else env
    obs, act = pairs(recs)
    low, high = env.action_space.low, env.action_space.high
    act = np.clip(act, low, high)
    if obs.shape[1:] != env.observation_space.shape:
        raise ConfigError(f"recorded observations have shape {obs.shape[1:]}, the env's {env.observation_space.shape}")
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    loss = fit_policy(model.policy, obs, act, high - low, epochs, lr=lr, batch_size=batch_size, seed=seed)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    saved = out if out.suffix == ".zip" else out.with_name(out.name + ".zip")
    config, meta = recs[0].meta["config"], recs[0].meta
    controller = meta.get("controller", "human")
    sidecar = {"format": SIDECAR_FORMAT, "algo": "ppo", "scenario": meta.get("scenario", ""),
               "env": {"action": config.get("action", "physical"), "observation": config.get("observation", "vector"),
                       "normalize_observation": bool(config.get("normalize_observation", False)),
                       "observed_vehicles": config["observed_vehicles"], "policy_frequency": config["policy_frequency"]},
               "under": "none" if controller == "human" else controller, "hmpc_version": version(), "command": command,
               "trained_by": "behaviour cloning (hmpc_env.play.bc)", "recordings": len(recs), "pairs": len(obs),
               "epochs": epochs, "loss": loss}
    saved.with_suffix(".json").write_text(json.dumps(sidecar, indent=2))
    if own:
        env.close()
    return saved
