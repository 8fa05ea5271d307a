"""The one place where frames are converted (docs/design.md, "Frames and units").

Three frames appear in hmpc:

- **map**: right-handed world frame, x east, y north, angles counter-clockwise (OpenDRIVE's,
  and the one road builders are written in);
- **sim**: highway-env's world frame, the mirror image of the map frame (y points down on
  screen): ``(x, y, heading)_sim = (x, -y, -heading)_map``, so a left turn on screen is a
  clockwise (negative) heading change in highway-env's numbers;
- **ego**: the paper's ego vehicle axis system (ISO 8855, Sec. 2.1.1) attached to the ego's
  centroid at t_0: x forward, y left, yaw counter-clockwise.

Curvatures and steering angles are positive to the left in the map and ego frames.
"""
from __future__ import annotations

import numbers

import numpy as np

from planners.geometry import wrap_angle  # noqa: F401  (one definition, re-exported)


def map_to_sim(x, y, heading=None):
    """Map frame to highway-env's frame (and back: the mirror is its own inverse)."""
    if heading is None:
        return np.asarray(x, dtype=float), -np.asarray(y, dtype=float)
    return np.asarray(x, dtype=float), -np.asarray(y, dtype=float), -np.asarray(heading, dtype=float)


sim_to_map = map_to_sim


def mirror(value):
    """A signed angular or lateral quantity (heading, curvature, yaw rate, offset to the left)
    between the map frame and highway-env's mirrored frame (its own inverse).

    A lane's lateral coordinate in highway-env is positive to the driver's right, so it is the
    mirror of the offset to the driver's left (``RoutePosition.lateral_left``). CARLA's world
    frame is mirrored the same way (its y is the map's -y). A number stays a number (a float);
    anything else becomes a float array."""
    if isinstance(value, numbers.Real):
        return -float(value)
    return -np.asarray(value, dtype=float)


def map_to_ego(x, y, heading, pose):
    """Express map-frame points (and headings) in the ego frame of ``pose = (x0, y0, phi0)``."""
    x0, y0, phi0 = pose
    c, s = np.cos(phi0), np.sin(phi0)
    dx, dy = np.asarray(x, dtype=float) - x0, np.asarray(y, dtype=float) - y0
    return c * dx + s * dy, -s * dx + c * dy, np.asarray(heading, dtype=float) - phi0


def ego_to_map(x, y, heading, pose):
    """Inverse of :func:`map_to_ego`."""
    x0, y0, phi0 = pose
    c, s = np.cos(phi0), np.sin(phi0)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return x0 + c * x - s * y, y0 + s * x + c * y, np.asarray(heading, dtype=float) + phi0


def sim_to_ego(x, y, heading, sim_pose):
    """highway-env coordinates to the ego frame of the ego at ``sim_pose = (x, y, heading)_sim``."""
    mx, my, mh = sim_to_map(x, y, heading)
    pose = sim_to_map(*sim_pose)
    return map_to_ego(mx, my, mh, pose)


def ego_to_sim(x, y, heading, sim_pose):
    """Inverse of :func:`sim_to_ego`."""
    pose = sim_to_map(*sim_pose)
    return map_to_sim(*ego_to_map(x, y, heading, pose))


