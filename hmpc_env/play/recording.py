"""One file per drive, and its exact replay.

A recording (``.npz``, no pickled objects) holds per step the observation the controller saw,
the human's command in physical units as the env used it (float64), the controller's command,
the applied command, the ego's and the other vehicles' states, the planner's level, cycle time,
reference path and plan; and as JSON the resolved config, the seed, the controller, the driver,
the metrics and the hmpc version. Replaying feeds the recorded human commands through the same
controller on the same env and seed (:func:`replay`).

Exactness: the env, the traffic and a ``--controller human`` drive are deterministic, so their
replay is bit-for-bit. Under the default wall-clock budget (``planner.lower.budget: wall``) the
level that serves a cycle depends on the machine's load, so a planner drive replays exactly when
recorded with the deterministic budget, ``planner.lower.budget: iterations``.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hmpc_env.errors import ConfigError
from hmpc_env.runner import Episode, run_episode

FORMAT = "hmpc-recording"
FORMAT_VERSION = 1
STEP_ARRAYS = ("obs", "action", "command", "time", "cycle_ms", "plan_level")  # one row per step


class Recorder:
    """A controller that keeps what ``inner`` saw and answered: the observation and the command."""

    def __init__(self, inner):
        self.inner = inner
        self.name = getattr(inner, "name", "controller")
        self.obs: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def reset(self, env) -> None:
        self.obs, self.actions = [], []
        self.inner.reset(env)

    def act(self, obs, info):
        action, extra = self.inner.act(obs, info)
        self.obs.append(np.array(obs, dtype=np.float32))
        self.actions.append(np.array(action, dtype=float))
        return action, extra


@dataclass
class Recording:
    meta: dict
    arrays: dict[str, np.ndarray]

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def steps(self) -> int:
        return int(len(self.arrays["action"]))

    def save(self, path: str | Path) -> Path:
        """Write to ``path`` (``.npz`` added when missing), the folder created."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {"meta": np.array(json.dumps(self.meta)), **self.arrays}
        np.savez_compressed(path, **arrays)
        return path


def _padded(rows: list[np.ndarray | None], width: int = 2) -> np.ndarray:
    """Ragged (n_k, width) rows as one (N, max n_k, width) array, NaN where absent."""
    n = max([len(r) for r in rows if r is not None], default=0)
    out = np.full((len(rows), n, width), np.nan)
    for k, r in enumerate(rows):
        if r is not None and len(r):
            out[k, :len(r)] = r
    return out


def _obstacles(plans: list[dict]) -> np.ndarray:
    tracks = [p.get("obstacles", []) for p in plans]
    n = max((len(t) for t in tracks), default=0)
    m = max((len(o) for t in tracks for o in t), default=0)
    out = np.full((len(plans), n, m, 2), np.nan)
    for k, t in enumerate(tracks):
        for i, o in enumerate(t):
            out[k, i, :len(o)] = o
    return out


def recording_of(env, episode: Episode, recorder: Recorder, tape: list[np.ndarray], driver: str,
                 command: str = "", scenario: str = "") -> Recording:
    """The recording of an episode run with ``recorder`` as the controller and a
    :class:`hmpc_env.humans.interactive.TapedHuman` as the env's driver."""
    from hmpc_env.config import config_keys
    from hmpc_env.provenance import package_version as version

    base = env.unwrapped
    steps = episode.steps
    plans = episode.plans if len(episode.plans) == len(steps) else [{}] * len(steps)
    others = [(i, *row) for i, track in enumerate(episode.others.values()) for row in track]
    arrays = {
        "obs": np.array(recorder.obs, dtype=np.float32).reshape(len(steps), -1),
        "human": np.array(tape, dtype=float).reshape(-1, 2),  # N + 1: at reset, then after each step
        "action": np.array(recorder.actions, dtype=float).reshape(-1, 2),  # the controller's command
        "command": np.array([[s["applied_accel"], s["applied_steer"]] for s in steps], dtype=float).reshape(-1, 2),
        "ego": np.array(episode.ego, dtype=float),  # N + 1 rows (t, x, y, phi, v, delta), map frame
        "others": np.array(others, dtype=float).reshape(-1, 5),  # (vehicle, t, x, y, phi)
        "time": np.array([s["time_s"] for s in steps], dtype=float),
        "cycle_ms": np.array([s.get("cycle_ms", np.nan) for s in steps], dtype=float),
        "plan_level": np.array([str(s.get("plan_level", "")) for s in steps]),
        "reference": _padded([p.get("reference") for p in plans]),
        "plan": _padded([p.get("plan") for p in plans]),
        "obstacles": _obstacles(plans),
    }
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "hmpc_version": version(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "command": command,
            "env": base.spec.id if base.spec is not None else base.scenario.env,
            "scenario": scenario or base.SCENARIO, "seed": episode.seed,
            "controller": recorder.name, "driver": driver, "policy_frequency": base.scenario.policy_frequency,
            "config": config_keys(base.scenario), "metrics": episode.metrics}
    return Recording(meta, arrays)


def drive(env, controller, seed: int, driver=None, frames: list | None = None, max_steps: int | None = None,
          on_step=None, command: str = "", scenario: str = "") -> tuple[Episode, Recording]:
    """Run one episode with ``driver`` (a HumanDriver; default: the scenario's human) and record it."""
    from hmpc_env.humans import make_human
    from hmpc_env.humans.interactive import TapedHuman

    base = env.unwrapped
    inner = driver if driver is not None else make_human(base.scenario.human, base.scenario)
    tape = TapedHuman(inner)
    previous, base.driver = base.driver, tape
    recorder = Recorder(controller)
    try:
        episode = run_episode(env, recorder, seed, frames=frames, max_steps=max_steps, on_step=on_step)
    finally:
        base.driver = previous
    return episode, recording_of(env, episode, recorder, tape.tape, inner.name, command, scenario)


def load(path: str | Path) -> Recording:
    """A recording written by :meth:`Recording.save`; ConfigError naming the file otherwise."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such recording")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"{path}: not an hmpc recording ({type(err).__name__}: {err})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an hmpc recording (no '{FORMAT}' header)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ConfigError(f"{path}: recording format {meta.get('format_version')!r}, this hmpc reads {FORMAT_VERSION}")
    missing = [k for k in ("obs", "human", "action", "ego") if k not in arrays]
    if missing:
        raise ConfigError(f"{path}: recording lacks {', '.join(missing)}")
    return Recording(meta, arrays)


def env_of(recording: Recording, render: bool = False, overrides: dict | None = None):
    """The recorded drive's env: its resolved config (``overrides`` on top, e.g. a planner key)."""
    import gymnasium as gym

    import hmpc_env  # noqa: F401  (registers the envs)
    from hmpc_env.config import merge

    config = merge(dict(recording.meta["config"]), overrides or {})
    return gym.make(recording.meta["env"], config=config, render_mode="rgb_array" if render else None)


@dataclass
class ReplayCheck:
    steps: int
    recorded_steps: int
    exact: bool  # every ego state and command bit-for-bit the recorded one
    max_state_error: float  # the largest |difference| of the ego states (inf if the lengths differ)

    def __str__(self) -> str:
        if self.exact:
            return f"replay: bit-exact over {self.steps} steps"
        return (f"replay: differs from the recording ({self.steps} steps against {self.recorded_steps}, "
                f"largest ego state difference {self.max_state_error:.3g})")


def check(recording: Recording, again: Recording) -> ReplayCheck:
    a, b = recording.arrays, again.arrays
    same_len = a["ego"].shape == b["ego"].shape
    err = float(np.max(np.abs(a["ego"] - b["ego"]))) if same_len else float("inf")
    exact = same_len and all(np.array_equal(a[k], b[k]) for k in ("ego", "action", "command", "human"))
    return ReplayCheck(len(b["action"]), len(a["action"]), bool(exact), err)


def replay(recording: Recording, controller: str | None = None, frames: list | None = None,
           overrides: dict | None = None) -> tuple[Episode, Recording, ReplayCheck]:
    """Drive the recorded human commands again through ``controller`` (default: the recorded one)
    on the recorded env and seed; the check says whether the trajectory is the recorded one."""
    from hmpc_env.controllers import make_controller
    from hmpc_env.humans.interactive import RecordedHuman

    env = env_of(recording, render=frames is not None, overrides=overrides)
    name = controller or recording.meta["controller"]
    human = RecordedHuman(env.unwrapped.scenario, recording.arrays["human"])
    human.name = recording.meta.get("driver", "recorded")
    episode, again = drive(env, make_controller(name, env), int(recording.meta["seed"]), driver=human,
                           frames=frames, max_steps=recording.steps, scenario=recording.meta.get("scenario", ""))
    env.close()
    return episode, again, check(recording, again)
