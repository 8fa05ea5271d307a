"""Human-likeness (issue 12 item 2): a driver's reaction delay, action noise and attention
lapses, applied to a learned driver's actions and observations.

One implementation serves both places a learned driver acts: the gymnasium wrapper it is trained
in (:class:`hmpc_env.wrappers.HumanLikeness`) and the driver that replays it in an env
(:class:`hmpc_env.humans.learned.LearnedHuman`). Keys: the scenario's ``human_likeness:``
section (:class:`hmpc_env.config.HumanLikenessConfig`).
"""
from __future__ import annotations

from collections import deque

import numpy as np


class Imperfections:
    """Delay, noise and lapses of one driver; ``reset(rng)`` once per episode.

    - **delay**: :meth:`act` returns the action given ``delay_steps`` calls before (no input,
      zeros, until then);
    - **noise**: Gaussian, std ``action_noise`` times each axis' half range, added before the
      delay, clipped to ``[low, high]``;
    - **lapses**: each step starts one with probability 1 - exp(-lapse_rate dt), lasting
      U(lapse_min_s, lapse_max_s); while it lasts :meth:`observe` returns the last observation
      seen before it.
    """

    def __init__(self, config, dt: float, low, high):
        self.config, self.dt = config, dt
        self.low, self.high = np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)
        self.rng = np.random.default_rng(0)
        self.reset(self.rng)

    @property
    def active(self) -> bool:
        c = self.config
        return bool(c.delay_steps or c.action_noise or c.lapse_rate)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.queue: deque = deque(np.zeros_like(self.low) for _ in range(self.config.delay_steps))
        self.seen: np.ndarray | None = None
        self.lapse_left = 0

    def observe(self, obs: np.ndarray) -> np.ndarray:
        c = self.config
        if self.lapse_left > 0:
            self.lapse_left -= 1
            return self.seen if self.seen is not None else obs
        if self.seen is not None and c.lapse_rate > 0 and self.rng.random() < 1.0 - np.exp(-c.lapse_rate * self.dt):
            self.lapse_left = max(int(round(self.rng.uniform(c.lapse_min_s, c.lapse_max_s) / self.dt)) - 1, 0)
            return self.seen
        self.seen = np.array(obs, copy=True)
        return obs

    def act(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float32)
        if self.config.action_noise > 0:
            half = 0.5 * (self.high - self.low)
            a = np.clip(a + self.rng.normal(0.0, self.config.action_noise, a.shape) * half, self.low, self.high)
        if not self.queue:
            return a.astype(np.float32)
        self.queue.append(a)
        return np.asarray(self.queue.popleft(), dtype=np.float32)
