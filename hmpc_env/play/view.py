"""The road as a video or the play window shows it: asphalt lanes on grass, the driving area
tinted, at a scale where the car and both road edges are readable, and a camera that follows
the ego and looks ahead of it (highway-env's viewer draws the lane marks and the vehicles)."""
from __future__ import annotations

import numpy as np

from hmpc_env.frames import map_to_sim
from hmpc_env.road.network import lane_polygons

SCALING = 9.0  # [px/m]: a 4.7 m car is 42 px long
LOOK_AHEAD = 0.22  # the ego sits this share of the view behind its centre, along its heading
GRASS = (118, 140, 104)
ASPHALT = (92, 92, 96)
AREA = (112, 112, 122)  # the driving area of Sec. 2.1.4


def _lane_pixels(base) -> list[tuple[np.ndarray, tuple]]:
    """Per lane its outline in the sim frame and its colour, cached per built road."""
    key = (id(base.road.network), frozenset(base.area.lanes))
    cached = getattr(base, "_view_polygons", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    net = base.road.network
    out = []
    for lanes, colour in ((net.lane_indices, ASPHALT), (sorted(base.area.lanes), AREA)):
        for poly in lane_polygons(net, lanes):
            sx, sy = map_to_sim(poly[:, 0], poly[:, 1])
            out.append((np.column_stack([sx, sy]), colour))
    base._view_polygons = (key, out)
    return out


def _road_surface_class():
    import pygame
    from highway_env.road.graphics import WorldSurface

    class RoadSurface(WorldSurface):
        """highway-env fills its surface once per frame before the lane marks: fill with grass and
        draw the lanes' asphalt there, under everything else."""

        env = None

        def fill(self, color, rect=None, special_flags=0):
            result = super().fill(GRASS, rect, special_flags)
            if self.env is not None:
                for outline, colour in _lane_pixels(self.env):
                    pix = np.rint((outline - self.origin) * self.scaling).astype(int)
                    w, h = self.get_size()
                    if pix[:, 0].max() < 0 or pix[:, 1].max() < 0 or pix[:, 0].min() > w or pix[:, 1].min() > h:
                        continue
                    pygame.draw.polygon(self, colour, pix.tolist())
            return result

    return RoadSurface


_CLASS: list = []


def render_road(env) -> np.ndarray:
    """The env's rgb frame (its overlay, e.g. the planner's paths, included) with this module's
    road, scale and camera. The env must render ``rgb_array``."""
    base = env.unwrapped
    if base.viewer is None:
        base.render()  # creates highway-env's viewer
    surface = base.viewer.sim_surface
    if not _CLASS:
        _CLASS.append(_road_surface_class())
    if type(surface) is not _CLASS[0]:
        surface.__class__ = _CLASS[0]
    surface.env = base
    surface.scaling = SCALING
    h = base.vehicle.heading  # sim frame, y down: the screen direction of travel is (cos h, sin h)
    surface.centering_position = [0.5 - LOOK_AHEAD * np.cos(h), 0.5 - LOOK_AHEAD * np.sin(h)]
    return base.render()
