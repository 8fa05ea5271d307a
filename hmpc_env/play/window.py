"""The ``hmpc play`` window: pygame events to held keys and commands, the road and the HUD
drawn each step, the loop paced at the scenario's policy rate."""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from hmpc_env.play.controls import Keys

HELP = ["arrows / WASD: steer, throttle, brake", "P or space: pause   R: restart   Q / Esc: quit"]


class KeyTracker:
    """The held driving keys from pygame's KEYDOWN / KEYUP events (events, not
    ``pygame.key.get_pressed``, so that a test's posted events count), and the commands pressed
    since the last :meth:`take` (pause, restart, quit)."""

    def __init__(self):
        import pygame

        self.pg = pygame
        k = pygame
        self.map = {k.K_LEFT: "left", k.K_a: "left", k.K_RIGHT: "right", k.K_d: "right",
                    k.K_UP: "throttle", k.K_w: "throttle", k.K_DOWN: "brake", k.K_s: "brake"}
        self.commands = {k.K_p: "pause", k.K_SPACE: "pause", k.K_r: "restart", k.K_q: "quit", k.K_ESCAPE: "quit"}
        self.held: set[str] = set()
        self.pending: list[str] = []

    def pump(self) -> None:
        for event in self.pg.event.get():
            if event.type == self.pg.QUIT:
                self.pending.append("quit")
            elif event.type == self.pg.KEYDOWN:
                if event.key in self.map:
                    self.held.add(self.map[event.key])
                elif event.key in self.commands:
                    self.pending.append(self.commands[event.key])
            elif event.type == self.pg.KEYUP and event.key in self.map:
                self.held.discard(self.map[event.key])

    def keys(self) -> Keys:
        self.pump()
        return Keys(**{name: name in self.held for name in ("left", "right", "throttle", "brake")})

    def take(self) -> list[str]:
        self.pump()
        out, self.pending = self.pending, []
        return out


def gamepad_axes(tracker: KeyTracker):
    """A callable reading the first gamepad's axes; ConfigError-worthy None when none is connected."""
    import pygame

    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        return None
    pad = pygame.joystick.Joystick(0)
    pad.init()

    def axes() -> tuple[float, ...]:
        tracker.pump()
        return tuple(pad.get_axis(i) for i in range(pad.get_numaxes()))

    return axes


class Window:
    """Shows each step (road and HUD) and paces the loop; ``on_step`` is the runner's hook."""

    def __init__(self, env, tracker: KeyTracker, title: str, realtime: bool = True, wait_at_end: bool = True):
        import pygame

        self.pg = pygame
        self.env = env
        self.tracker = tracker
        self.title = title
        self.realtime = realtime
        self.wait_at_end = wait_at_end
        self.period = 1.0 / env.unwrapped.scenario.policy_frequency
        self.screen: Any = None
        self.outcome = "done"  # why the last episode ended: done, restart, quit
        self.busy: list[float] = []  # wall time per step without the pacing sleep [s]
        self.stamps: list[float] = []  # when each step's loop went on [s]
        self._resume: float | None = None
        self._deadline: float | None = None
        self._rate: float | None = None

    def _show(self, step: dict, banner: str = "") -> None:
        from hmpc_env.play.hud import hud_state, hud_surface

        state = hud_state(self.env, step, self.title)
        state.loop_hz, state.banner, state.help = self._rate, banner, HELP
        image = hud_surface(self.env, state)
        if self.screen is None:
            self.pg.display.set_caption(f"hmpc play: {self.title}")
            self.screen = self.pg.display.set_mode(image.get_size())
        self.screen.blit(image, (0, 0))
        self.pg.display.flip()

    def on_step(self, episode) -> bool:
        for command in self.tracker.take():
            if command in ("quit", "restart"):
                self.outcome = command
                return False
            if command == "pause" and not self._pause(episode):
                return False
        self._show(episode.steps[-1])
        done = time.perf_counter()
        if self._resume is not None:  # the step, the planner and the drawing since the loop went on
            self.busy.append(done - self._resume)
        self._deadline = done if self._deadline is None else self._deadline + self.period
        if self.realtime:
            wait = self._deadline - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -self.period:  # late by a whole step: no catching up
                self._deadline = time.perf_counter()
        if self._resume is not None:
            dt = time.perf_counter() - self._resume
            self._rate = 1.0 / dt if self._rate is None else 0.8 * self._rate + 0.2 / dt
        self._resume = time.perf_counter()
        self.stamps.append(self._resume)
        return True

    def _pause(self, episode) -> bool:
        """Wait for pause again (True) or quit / restart (False)."""
        while True:
            self._show(episode.steps[-1], banner="PAUSED")
            for command in self.tracker.take():
                if command == "pause":
                    self._resume = self._deadline = None  # the pause is no loop time
                    return True
                if command in ("quit", "restart"):
                    self.outcome = command
                    return False
            time.sleep(0.03)

    def start(self) -> None:
        self.outcome, self._resume, self._deadline, self.stamps = "done", None, None, []

    def end(self, episode) -> str:
        """After an episode: restart or quit (waits for the key when interactive)."""
        if self.outcome != "done" or not self.wait_at_end or not episode.steps:
            return self.outcome
        m = episode.metrics
        why = "collision" if m.get("collided") else "off the road" if m.get("offroad") else \
            "arrived" if m.get("arrived") else "time is up"
        while True:
            self._show(episode.steps[-1], banner=f"{why}: R restart, Q quit")
            for command in self.tracker.take():
                if command in ("quit", "restart"):
                    return command
            time.sleep(0.03)

    def loop_stats(self) -> dict:
        busy = np.array(self.busy[1:]) * 1e3  # the first step warms up (highway-env's viewer, fonts)
        if not len(busy):
            return {}
        out = {"steps": int(len(busy)), "busy_ms_p50": float(np.percentile(busy, 50)),
               "busy_ms_p99": float(np.percentile(busy, 99)), "rate_allowed_hz": float(1e3 / np.percentile(busy, 50))}
        if len(self.stamps) > 2:  # the last drive's loop rate, from its second step on
            out["rate_kept_hz"] = float((len(self.stamps) - 2) / (self.stamps[-1] - self.stamps[1]))
        return out
