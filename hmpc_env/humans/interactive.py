"""Human drivers that are not scripted: a person at the keyboard or a gamepad, a recorded
drive played back, and a tape that keeps what any driver proposed.

None of them is chosen by the scenario's ``human`` key: ``hmpc play`` and ``hmpc replay`` set
one as the env's ``driver`` (:class:`hmpc_env.envs.base.HMPCEnv`), which replaces the scenario's
human for the episodes that follow.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hmpc_env.humans.scripted import HumanDriver
from hmpc_env.play.controls import Keys, gamepad_command, keyboard_command


class KeyboardHuman(HumanDriver):
    """The command of :func:`hmpc_env.play.controls.keyboard_command` from ``keys()``, the held
    keys now (a window's event loop, or a test's injected events)."""

    name = "keyboard"

    def __init__(self, config, keys: Callable[[], Keys]):
        super().__init__(config)
        self.keys = keys
        self.command = np.zeros(2)

    def reset(self, env, rng) -> None:
        super().reset(env, rng)
        self.command = np.zeros(2)

    def act(self, env) -> np.ndarray:
        dt = 1.0 / self.config.policy_frequency
        self.command = keyboard_command(self.keys(), self.command, dt, self.config.controls)
        return self.command.copy()


class GamepadHuman(HumanDriver):
    """The command of :func:`hmpc_env.play.controls.gamepad_command` from ``axes()``."""

    name = "gamepad"

    def __init__(self, config, axes: Callable[[], tuple[float, ...]]):
        super().__init__(config)
        self.axes = axes

    def act(self, env) -> np.ndarray:
        return gamepad_command(self.axes(), self.config.controls)


class RecordedHuman(HumanDriver):
    """Proposes a recorded drive's commands in order (the last one again past the end)."""

    name = "recorded"

    def __init__(self, config, commands: np.ndarray):
        super().__init__(config)
        self.commands = np.asarray(commands, dtype=float)
        self.k = 0

    def reset(self, env, rng) -> None:
        super().reset(env, rng)
        self.k = 0

    def act(self, env) -> np.ndarray:
        command = self.commands[min(self.k, len(self.commands) - 1)].copy()
        self.k += 1
        return command


class TapedHuman(HumanDriver):
    """``inner``'s proposals unchanged, each kept (float64, as the env used them) in ``tape``."""

    def __init__(self, inner: HumanDriver):
        super().__init__(inner.config)
        self.inner = inner
        self.name = inner.name
        self.tape: list[np.ndarray] = []

    def reset(self, env, rng) -> None:
        self.tape = []
        self.inner.reset(env, rng)

    def act(self, env) -> np.ndarray:
        command = np.array(self.inner.act(env), dtype=float)
        self.tape.append(command.copy())
        return command
