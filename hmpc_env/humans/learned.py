"""Learned human drivers: ``human: model:PATH`` drives with a stable-baselines3 policy.

**The model format** (shared by ``hmpc train-human`` and any other producer, e.g. behaviour
cloning): an SB3 model zip written by ``model.save(PATH)`` (PPO or SAC) and beside it a sidecar
``PATH`` with the suffix ``.json`` (``human.zip`` -> ``human.json``)::

    {"format": "hmpc-human/1", "algo": "ppo", "scenario": "overtake",
     "env": {"action": "normalized", "observation": "preview", "normalize_observation": true,
             "observed_vehicles": 5, "policy_frequency": 10,
             "human_likeness": {"delay_steps": 2, "action_noise": 0.05, ...}},
     "under": "none", "hmpc_version": "0.1.0", "command": "hmpc train-human ..."}

The driver builds its observation exactly as it was trained (the ``env`` keys: observation kind,
normalisation, vehicles; :class:`hmpc_env.envs.spaces.EgoObservation`), applies its trained
human-likeness (:class:`hmpc_env.humans.likeness.Imperfections`) and maps its action back to
physical units. Without a sidecar the algorithm is found by trying PPO then SAC, and the env's
own keys stand in for the training ones. ``model:PATH`` acts deterministically (the policy's
mean); ``model:PATH?sample`` samples its actions (torch's generator seeded per episode). A bare name
that is no file, ``model:left-turn`` or ``model:shared-control``, is a surrogate shipped in ``hmpc_env/humans/models/``.
"""
from __future__ import annotations

import functools
import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hmpc_env.errors import ConfigError
from hmpc_env.humans.likeness import Imperfections
from hmpc_env.humans.scripted import HumanDriver

if TYPE_CHECKING:
    from hmpc_env.envs.spaces import EgoObservation

FORMAT = "hmpc-human/1"
ENV_KEYS = ("action", "observation", "normalize_observation", "observed_vehicles", "policy_frequency")
SAMPLE_SUFFIX = "?sample"
SHIPPED = Path(__file__).parent / "models"  # surrogates shipped in the package (README, "Learned human drivers")


def parse_spec(arg: str) -> tuple[Path, bool]:
    """``PATH`` or ``PATH?sample`` (the part after ``model:``) as (the zip's path, sample)."""
    sample = arg.endswith(SAMPLE_SUFFIX)
    text = arg[:-len(SAMPLE_SUFFIX)] if sample else arg
    if not text:
        raise ConfigError("key 'human' = 'model:': give the model's path, model:PATH")
    path = Path(text).expanduser()
    if not path.exists() and path.suffix != ".zip" and path.with_name(path.name + ".zip").exists():
        path = path.with_name(path.name + ".zip")  # model.save("x") writes x.zip
    shipped = SHIPPED / f"{text}.zip"
    if not path.exists() and "/" not in text and shipped.exists():
        path = shipped  # a surrogate shipped with hmpc, by name: model:shared-control
    return path, sample


def sidecar_path(path: str | Path) -> Path:
    return Path(path).with_suffix(".json")


def read_sidecar(path: Path) -> dict | None:
    side = sidecar_path(path)
    if not side.exists():
        return None
    try:
        data = json.loads(side.read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{side}: the learned driver's sidecar is not valid JSON: {err}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{side}: not an hmpc learned-driver sidecar (want \"format\": \"{FORMAT}\")")
    return data


def check_spec(arg: str) -> None:
    """ConfigError naming the file unless ``arg`` names an SB3 model zip (no torch import)."""
    path, _ = parse_spec(arg)
    if not path.is_file():
        raise ConfigError(f"key 'human' = 'model:{arg}': no such model file {path}")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError) as err:
        raise ConfigError(f"key 'human' = 'model:{arg}': {path} is not an SB3 model zip ({err})") from None
    if not {"data", "policy.pth"} <= names:
        raise ConfigError(f"key 'human' = 'model:{arg}': {path} is not an SB3 model zip (no 'data' and "
                          f"'policy.pth' in it)")
    read_sidecar(path)


def algorithms() -> dict:
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}


@functools.cache
def _load(path: str, version: tuple):
    import torch

    torch.set_num_threads(1)  # one small MLP per step: threads only add overhead
    meta = read_sidecar(Path(path))
    algos = algorithms()
    if meta is not None:
        algo = meta.get("algo")
        if algo not in algos:
            raise ConfigError(f"{sidecar_path(path)}: key 'algo' = {algo!r}; known: {', '.join(algos)}")
        order = [str(algo)]
    else:
        order = list(algos)
    errors = []
    for name in order:
        try:
            return algos[name].load(path, device="cpu"), meta
        except (KeyError, ValueError, TypeError, AttributeError, RuntimeError, OSError, EOFError) as err:
            # the zip of another algorithm, or not an SB3 model at all
            errors.append(f"{name}: {type(err).__name__}: {err}")
    raise ConfigError(f"{path}: could not load it as an SB3 {' or '.join(order)} model ({'; '.join(errors)})")


def load_model(path: str | Path):
    """(the SB3 model, its sidecar or None), cached per file and the zip's and sidecar's versions."""
    path = Path(path)
    check_spec(str(path))
    side = sidecar_path(path)
    version = (path.stat().st_mtime_ns, side.stat().st_mtime_ns if side.exists() else None)
    return _load(str(path.resolve()), version)


def _space_text(space) -> str:
    lo, hi = np.asarray(space.low).ravel(), np.asarray(space.high).ravel()
    return f"Box(shape={space.shape}, low {lo.min():g}..{lo.max():g}, high {hi.min():g}..{hi.max():g})"


def _same_box(a, b) -> bool:
    return a.shape == b.shape and np.allclose(a.low, b.low) and np.allclose(a.high, b.high)


class LearnedHuman(HumanDriver):
    """A driver replaying an SB3 policy (the module docstring)."""

    name = "model"

    def __init__(self, arg: str, config):
        super().__init__(config)
        self.path, self.sample = parse_spec(arg)
        self.model, self.meta = load_model(self.path)
        self.obs_type: EgoObservation | None = None

    def _keys(self, scenario) -> dict:
        env = dict((self.meta or {}).get("env", {}))
        for key in ENV_KEYS:
            env.setdefault(key, getattr(scenario, key))
        return env

    def reset(self, env, rng: np.random.Generator) -> None:
        from hmpc_env.config import HumanLikenessConfig, build
        from hmpc_env.envs.spaces import action_box

        super().reset(env, rng)
        keys = self._keys(env.scenario)
        self.keys = keys
        from hmpc_env.envs.spaces import EgoObservation

        obs_type = EgoObservation(env, keys["observation"], bool(keys["normalize_observation"]),
                                  int(keys["observed_vehicles"]))
        self.obs_type = obs_type
        want_obs = obs_type.space()
        if not _same_box(want_obs, self.model.observation_space):
            raise ConfigError(f"{self.path}: the model was trained for the observation space "
                              f"{_space_text(self.model.observation_space)}; this env's {keys['observation']} "
                              f"observation with {keys['observed_vehicles']} vehicles is {_space_text(want_obs)}")
        box = action_box(keys["action"], env.params)
        if not _same_box(box, self.model.action_space):
            raise ConfigError(f"{self.path}: the model was trained for the action space "
                              f"{_space_text(self.model.action_space)}, not {keys['action']} "
                              f"{_space_text(box)}")
        if keys["policy_frequency"] != env.scenario.policy_frequency:
            raise ConfigError(f"{self.path}: the model was trained at policy_frequency {keys['policy_frequency']} Hz, "
                              f"this env runs at {env.scenario.policy_frequency} Hz")
        likeness = build(HumanLikenessConfig, keys.get("human_likeness") or {}, f"{sidecar_path(self.path)}")
        self.imperfections = Imperfections(likeness, 1.0 / env.scenario.policy_frequency, box.low, box.high)
        self.imperfections.reset(rng)
        if self.sample:
            import torch

            torch.manual_seed(int(rng.integers(2**31)))

    def act(self, env) -> np.ndarray:
        from hmpc_env.envs.spaces import to_physical

        assert self.obs_type is not None, "reset() builds the observation"
        obs = self.imperfections.observe(self.obs_type.observe())
        action, _ = self.model.predict(obs, deterministic=not self.sample)
        action = self.imperfections.act(np.asarray(action, dtype=np.float32).reshape(-1))
        if self.keys["action"] == "normalized":
            return to_physical(action, env.params)
        return np.asarray(action, dtype=float)


def learned_human(arg: str, config) -> LearnedHuman:
    return LearnedHuman(arg, config)


def write_sidecar(path: str | Path, algo: str, scenario_config, scenario: str, under: str, command: str,
                  **extra) -> Path:
    """The sidecar of a model saved at ``path`` (the module docstring's format)."""
    import dataclasses
    from importlib.metadata import PackageNotFoundError, version

    try:
        hmpc_version = version("hmpc")
    except PackageNotFoundError:
        hmpc_version = "unknown"
    env = {key: getattr(scenario_config, key) for key in ENV_KEYS}
    env["human_likeness"] = dataclasses.asdict(scenario_config.human_likeness)
    doc = {"format": FORMAT, "algo": algo, "scenario": scenario, "env": env, "under": under,
           "hmpc_version": hmpc_version, "command": command, **extra}
    side = sidecar_path(path)
    side.write_text(json.dumps(doc, indent=2) + "\n")
    return side
