"""The HUD beside the road, in the play window and in every video: the human's against the
applied steering angle and acceleration, the intervention as bars, the speed and the limit,
the fallback level (``planners.types.PlanLevel``) and the cycle time. The road view
(:mod:`hmpc_env.play.view`) carries the reference path, the plan and the predicted ellipses."""
from __future__ import annotations

from dataclasses import dataclass, field
from math import degrees

import numpy as np

from hmpc_env.play.view import draw_road, to_array

PANEL_WIDTH = 304
BACKGROUND = (24, 26, 30)
TEXT = (230, 230, 230)
DIM = (150, 150, 160)
HUMAN = (255, 170, 40)  # the human's command
APPLIED = (70, 150, 255)  # the applied command
INTERVENTION = (235, 50, 90)  # the intervention bars (tests look for this colour)
LIMIT = (240, 240, 240)
LEVEL_COLOURS = {"shared": (70, 150, 255), "auto": (60, 200, 220), "safe_stop": (255, 150, 40),
                 "shifted": (170, 100, 230), "brake": (235, 50, 50), "human": (160, 160, 160)}
STEER_RANGE = 36.0  # [deg] the gauges' half width
ACCEL_RANGE = (-7.0, 3.0)  # [m/s^2]


@dataclass
class HudState:
    """What one HUD frame shows; angles in radians, as everywhere inside."""

    time_s: float = 0.0
    human: tuple[float, float] = (0.0, 0.0)  # (acceleration, steering angle) the controller answered
    applied: tuple[float, float] = (0.0, 0.0)  # what the actuators were commanded
    intervention: tuple[float, float] = (0.0, 0.0)  # applied minus the human's, clipped (hmpc_env.envs.base)
    speed: float = 0.0
    limit: float = float("nan")
    level: str | None = None
    cycle_ms: float | None = None
    title: str = ""
    loop_hz: float | None = None
    banner: str = ""  # PAUSED, the episode's end
    help: list[str] = field(default_factory=list)


def hud_state(env, step: dict, title: str = "") -> HudState:
    """The HUD of a runner step (:func:`hmpc_env.runner.run_episode`'s per-step dict)."""
    base = env.unwrapped
    limit = base.road.network.lane(base.route_position.index).speed_limit
    level = step.get("plan_level")
    return HudState(time_s=float(step.get("time_s", base.time)),
                    human=(float(step.get("human_accel_in", 0.0)), float(step.get("human_steer_in", 0.0))),
                    applied=(float(step.get("applied_accel", 0.0)), float(step.get("applied_steer", 0.0))),
                    intervention=(float(step.get("intervention_accel", 0.0)), float(step.get("intervention_steer", 0.0))),
                    speed=float(step.get("speed_mps", base.vehicle.speed)), limit=float(limit),
                    level=None if level is None else str(level), cycle_ms=step.get("cycle_ms"), title=title)


_FONTS: dict = {}
_PANELS: dict = {}
_TEXT: dict = {}


class _Font:
    """pygame's default font with its rendered strings cached (labels repeat every frame)."""

    def __init__(self, size: int):
        self.size = size
        self._open()

    def _open(self) -> None:
        import pygame

        if not pygame.font.get_init():
            pygame.font.init()
        self.font = pygame.font.Font(None, self.size)

    def render(self, text: str, antialias: bool, colour):
        import pygame

        key = (self.size, text, colour)
        out = _TEXT.get(key)
        if out is None:
            if len(_TEXT) > 2000:
                _TEXT.clear()
            try:
                out = self.font.render(text, antialias, colour)
            except pygame.error:  # pygame.quit() since the font was made (a window closed, another drive)
                self._open()
                out = self.font.render(text, antialias, colour)
            _TEXT[key] = out
        return out


def _fonts():
    if not _FONTS:
        _FONTS["small"], _FONTS["big"] = _Font(22), _Font(30)
    return _FONTS["small"], _FONTS["big"]


def _gauge(surface, font, y: int, label: str, lo: float, hi: float, human: float, applied: float, unit: str) -> int:
    """A horizontal scale from lo to hi with the human's (orange) and the applied (blue) marker."""
    import pygame

    x0, x1 = 16, PANEL_WIDTH - 16
    surface.blit(font.render(f"{label}  human {human:+.1f}  applied {applied:+.1f} {unit}", True, TEXT), (x0, y))
    y += 20
    pygame.draw.rect(surface, (60, 62, 70), (x0, y, x1 - x0, 14))

    def px(v: float) -> int:
        return int(x0 + (min(max(v, lo), hi) - lo) / (hi - lo) * (x1 - x0))

    pygame.draw.line(surface, DIM, (px(0.0), y - 2), (px(0.0), y + 16), 1)
    pygame.draw.polygon(surface, HUMAN, [(px(human) - 6, y - 1), (px(human) + 6, y - 1), (px(human), y + 8)])
    pygame.draw.rect(surface, APPLIED, (px(applied) - 2, y + 2, 5, 12))
    return y + 24


def _bar(surface, font, y: int, label: str, value: float, full: float, unit: str) -> int:
    """The intervention as a bar from the centre, signed, ``full`` at either end."""
    import pygame

    x0, x1 = 16, PANEL_WIDTH - 16
    mid = (x0 + x1) // 2
    surface.blit(font.render(f"{label} {value:+.2f} {unit}", True, TEXT), (x0, y))
    y += 20
    pygame.draw.rect(surface, (60, 62, 70), (x0, y, x1 - x0, 12))
    length = int(min(abs(value) / full, 1.0) * (x1 - mid))
    if length:
        pygame.draw.rect(surface, INTERVENTION, (mid if value > 0 else mid - length, y, length, 12))
    pygame.draw.line(surface, DIM, (mid, y - 2), (mid, y + 14), 1)
    return y + 22


def draw_panel(state: HudState, height: int):
    """The HUD panel as a pygame Surface ``PANEL_WIDTH`` x ``height``."""
    import pygame

    small, big = _fonts()
    surface = _PANELS.get(height)
    if surface is None:
        surface = _PANELS[height] = pygame.Surface((PANEL_WIDTH, height))
    surface.fill(BACKGROUND)
    y = 10
    if state.title:
        surface.blit(small.render(state.title, True, DIM), (16, y))
        y += 22
    surface.blit(big.render(f"t {state.time_s:5.1f} s", True, TEXT), (16, y))
    y += 34
    # speed against the limit
    surface.blit(big.render(f"{state.speed:4.1f} m/s", True, TEXT), (16, y))
    if np.isfinite(state.limit):
        surface.blit(small.render(f"limit {state.limit:.1f} m/s", True, DIM), (170, y + 6))
    y += 30
    top = max(state.limit * 1.3 if np.isfinite(state.limit) else 0.0, state.speed, 1.0)
    x0, x1 = 16, PANEL_WIDTH - 16
    pygame.draw.rect(surface, (60, 62, 70), (x0, y, x1 - x0, 10))
    pygame.draw.rect(surface, APPLIED, (x0, y, int((x1 - x0) * min(state.speed / top, 1.0)), 10))
    if np.isfinite(state.limit):
        lx = int(x0 + (x1 - x0) * state.limit / top)
        pygame.draw.line(surface, LIMIT, (lx, y - 4), (lx, y + 14), 2)
    y += 26
    y = _gauge(surface, small, y, "steer [deg]", -STEER_RANGE, STEER_RANGE,
               degrees(state.human[1]), degrees(state.applied[1]), "")
    y = _gauge(surface, small, y, "accel [m/s2]", *ACCEL_RANGE, state.human[0], state.applied[0], "")
    y += 6
    surface.blit(small.render("intervention (applied - human)", True, DIM), (16, y))
    y += 20
    y = _bar(surface, small, y, "steer", degrees(state.intervention[1]), STEER_RANGE, "deg")
    y = _bar(surface, small, y, "accel", state.intervention[0], 5.0, "m/s2")
    y += 8
    level = state.level or "-"
    surface.blit(small.render("plan level", True, DIM), (16, y))
    surface.blit(big.render(level, True, LEVEL_COLOURS.get(level, TEXT)), (110, y - 4))
    y += 28
    cycle = "-" if state.cycle_ms is None or not np.isfinite(state.cycle_ms) else f"{state.cycle_ms:5.1f} ms"
    rate = f"   loop {state.loop_hz:4.1f} Hz" if state.loop_hz else ""
    surface.blit(small.render(f"cycle {cycle}{rate}", True, TEXT), (16, y))
    y += 26
    for text, colour in (("reference path", (255, 140, 0)), ("plan", (30, 90, 255)), ("predicted obstacles", (220, 40, 40))):
        pygame.draw.line(surface, colour, (16, y + 7), (40, y + 7), 3)
        surface.blit(small.render(text, True, DIM), (48, y))
        y += 18
    if state.banner:
        surface.blit(big.render(state.banner, True, (255, 220, 80)), (16, height - 40 - 18 * len(state.help)))
    for k, text in enumerate(state.help):
        surface.blit(small.render(text, True, DIM), (16, height - 22 - 18 * (len(state.help) - 1 - k)))
    return surface


def hud_surface(env, state: HudState):
    """The road view with the HUD panel on its right, as one pygame Surface."""
    import pygame

    road = draw_road(env)
    w, h = road.get_size()
    out = getattr(env.unwrapped, "_hud_surface", None)
    if out is None or out.get_size() != (w + PANEL_WIDTH, h):
        out = env.unwrapped._hud_surface = pygame.Surface((w + PANEL_WIDTH, h))
    out.blit(road, (0, 0))
    out.blit(draw_panel(state, h), (w, 0))
    return out


def frame(env, step: dict, title: str = "", **extra) -> np.ndarray:
    """The road and the HUD of a runner ``step`` as an rgb array; ``extra`` sets further
    :class:`HudState` fields (``loop_hz``, ``banner``, ``help``)."""
    state = hud_state(env, step, title)
    for key, value in extra.items():
        setattr(state, key, value)
    return to_array(hud_surface(env, state))
