"""The road as a video or the play window shows it: asphalt lanes on grass, the driving area
(Sec. 2.1.4) tinted, the lane marks, the vehicles and the env's overlay (the planner's paths),
at a scale where the car and both road edges are readable, from a camera that follows the ego
and looks ahead of it.

It draws on highway-env's ``WorldSurface`` (so an overlay written for highway-env's viewer
draws here unchanged) but not through its viewer, which redraws every lane mark of the network
point by point each frame (about 35 ms here); the outlines are computed once per road, in
pieces so that a long lane off the view costs nothing.
"""
from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType

from hmpc_env.frames import map_to_sim
from planners.geometry import body_corners

SIZE = (800, 608)  # the road view [px]; with the HUD 1104 x 608, multiples of 16 as video codecs want
SCALING = 9.0  # [px/m]: a 4.7 m car is 42 px long, an 800 px view 89 m wide
LOOK_AHEAD = 0.22  # the ego sits this share of the view behind its centre, along its heading
GRASS = (118, 140, 104)
ASPHALT = (92, 92, 96)
AREA = (112, 112, 122)
MARK = (235, 235, 235)
EGO = (250, 205, 30)
OTHER = (100, 200, 255)
CRASHED = (255, 90, 90)
DASH, GAP = 3.0, 6.0  # striped lane marks [m]
PIECE = 20  # lane outlines are filled in pieces of this many metres


class _Road:
    """Sim-frame outlines (asphalt, driving area) and lane-mark polylines of one road."""

    def __init__(self, base):
        net = base.road.network
        self.fills = []
        for lanes, colour in ((net.lane_indices, ASPHALT), (sorted(base.area.lanes), AREA)):
            for idx in lanes:  # in pieces of PIECE m: pygame fills a long lane's outline slowly
                lane = net.lane(idx)
                s = np.linspace(0.0, lane.length, max(int(lane.length / 1.0), 2))
                half = 0.5 * lane.widths(s)
                left, right = _sim(lane.map_points(s, half)), _sim(lane.map_points(s, -half))
                for k in range(0, len(s) - 1, PIECE):
                    j = min(k + PIECE, len(s) - 1) + 1
                    self.fills.append((np.vstack([left[k:j], right[k:j][::-1]]), colour))
        self.marks = []
        for idx in net.lane_indices:
            lane = net.lane(idx)
            s = np.linspace(0.0, lane.length, max(int(lane.length / 1.0), 2))
            half = 0.5 * lane.widths(s)
            for side, kind in enumerate(lane.line_types[:2]):
                if kind == LineType.NONE:
                    continue
                line = _sim(lane.map_points(s, half if side == 0 else -half))
                if kind == LineType.STRIPED:
                    on = np.mod(s, DASH + GAP) < DASH
                    cuts = np.flatnonzero(np.diff(on.astype(int))) + 1
                    self.marks += [p for p, o in zip(np.split(line, cuts), np.split(on, cuts)) if o[0] and len(p) > 1]
                else:
                    self.marks += [line[k:k + PIECE + 1] for k in range(0, len(line) - 1, PIECE)]
        self.boxes = _boxes([p for p, _ in self.fills])
        self.mark_boxes = _boxes(self.marks)


def _boxes(outlines: list[np.ndarray]) -> np.ndarray:
    """(n, 4) bounding boxes (x_min, y_min, x_max, y_max)."""
    return np.array([np.r_[p.min(axis=0), p.max(axis=0)] for p in outlines]).reshape(-1, 4)


def _visible(boxes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.all(boxes[:, 2:] >= lo, axis=1) & np.all(boxes[:, :2] <= hi, axis=1))


def _sim(points: np.ndarray) -> np.ndarray:
    sx, sy = map_to_sim(points[:, 0], points[:, 1])
    return np.column_stack([sx, sy])


def _road(base) -> _Road:
    key = (id(base.road.network), frozenset(base.area.lanes))
    cached = getattr(base, "_view_road", None)
    if cached is None or cached[0] != key:
        cached = (key, _Road(base))
        base._view_road = cached
    return cached[1]


def _surface(base):
    import pygame
    from highway_env.road.graphics import WorldSurface

    surface = getattr(base, "_view_surface", None)
    if surface is None:
        surface = WorldSurface(SIZE, 0, pygame.Surface(SIZE))
        surface.scaling = SCALING
        base._view_surface = surface
    return surface


def draw_road(env):
    """The road view of the env now, as a pygame ``WorldSurface`` (reused between calls)."""
    import pygame

    base = env.unwrapped
    surface = _surface(base)
    road = _road(base)
    ego = base.vehicle
    h = ego.heading  # sim frame, y down: the screen direction of travel is (cos h, sin h)
    surface.centering_position = [0.5 - LOOK_AHEAD * np.cos(h), 0.5 - LOOK_AHEAD * np.sin(h)]
    surface.move_display_window_to(ego.position)
    lo = surface.origin
    hi = lo + np.array(SIZE) / surface.scaling
    surface.fill(GRASS)

    for k in _visible(road.boxes, lo, hi):
        outline, colour = road.fills[k]
        pygame.draw.polygon(surface, colour, np.rint((outline - lo) * surface.scaling).tolist())
    for k in _visible(road.mark_boxes, lo, hi):
        pygame.draw.lines(surface, MARK, False, np.rint((road.marks[k] - lo) * surface.scaling).tolist(), 2)
    for v in base.road.vehicles + base.road.objects:
        corners = body_corners(np.asarray(v.position, dtype=float), float(v.heading), v.LENGTH, v.WIDTH)
        colour = CRASHED if getattr(v, "crashed", False) else EGO if v is ego else OTHER
        pix = np.rint((corners - lo) * surface.scaling).tolist()
        pygame.draw.polygon(surface, colour, pix)
        pygame.draw.polygon(surface, (20, 20, 20), pix, 1)
    overlay = getattr(base, "overlay", None)
    if overlay is not None:
        overlay(surface)
    return surface


def to_array(surface) -> np.ndarray:
    """A pygame Surface as an (h, w, 3) uint8 array."""
    import pygame

    w, h = surface.get_size()
    return np.frombuffer(pygame.image.tobytes(surface, "RGB"), dtype=np.uint8).reshape(h, w, 3).copy()
