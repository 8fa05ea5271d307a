"""A human's input device as a pure function: (key state or gamepad axes, previous command, dt)
-> the command u^h = (acceleration [m/s^2], steering angle [rad, positive left]).

The keyboard's steering wheel holds its angle while no steering key is held and returns to the
centre slowly; throttle and brake are held levels. The rates are the scenario's ``controls:``
keys (:class:`hmpc_env.config.ControlsConfig`), so they are validated and listed with every other key.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import radians

import numpy as np

from hmpc_env.config import ControlsConfig


@dataclass(frozen=True)
class Keys:
    """Which driving keys are held (arrows or WASD)."""

    left: bool = False
    right: bool = False
    throttle: bool = False
    brake: bool = False


def keyboard_command(keys: Keys, previous: np.ndarray, dt: float, cfg: ControlsConfig) -> np.ndarray:
    """The next command from the held keys: the wheel turns at ``steer_rate_deg`` while one
    steering key is held, holds with both, returns to the centre at ``return_rate_deg`` (without
    overshooting it) with none; brake wins over throttle."""
    steer = float(previous[1])
    turn = int(keys.left) - int(keys.right)
    if turn:
        steer += turn * radians(cfg.steer_rate_deg) * dt
    elif not (keys.left and keys.right):
        back = radians(cfg.return_rate_deg) * dt
        steer = float(np.sign(steer)) * max(abs(steer) - back, 0.0)
    limit = radians(cfg.steer_max_deg)
    steer = min(max(steer, -limit), limit)
    accel = -cfg.brake if keys.brake else cfg.throttle if keys.throttle else cfg.coast
    return np.array([accel, steer])


def _dead(value: float, deadzone: float) -> float:
    if abs(value) <= deadzone:
        return 0.0
    return float(np.sign(value)) * (abs(value) - deadzone) / (1.0 - deadzone)


def gamepad_command(axes: tuple[float, ...], cfg: ControlsConfig) -> np.ndarray:
    """The command from a gamepad's axes in [-1, 1]: the stick's x steers (left positive), the
    triggers (at rest -1) give throttle and brake in proportion."""
    def axis(k: int, rest: float = 0.0) -> float:
        return float(axes[k]) if k < len(axes) else rest

    steer = -_dead(axis(cfg.steer_axis), cfg.deadzone) * radians(cfg.steer_max_deg)
    pull = [_dead(0.5 * (axis(k, -1.0) + 1.0), cfg.deadzone) for k in (cfg.throttle_axis, cfg.brake_axis)]
    accel = -cfg.brake * pull[1] if pull[1] > 0 else cfg.throttle * pull[0] if pull[0] > 0 else cfg.coast
    return np.array([accel, steer])
