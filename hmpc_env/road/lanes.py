"""Lanes with OpenDRIVE-like metadata (paper Sec. 2.1.4) that highway-env can drive on.

A :class:`SampledLane` is a highway-env lane given by its centre line sampled in the map frame
(right-handed, see :mod:`hmpc_env.frames`) and its width at each sample. One class serves
every geometry: the scenario builders' straights, arcs and clothoids, and OpenDRIVE roads.
It stores highway-env's mirrored frame internally, so highway-env's vehicles, IDM, MOBIL and
rendering use it unchanged, while the metadata queries answer in the map frame.

Lateral coordinates follow highway-env: positive to the driver's right (its y axis points
down). Metadata use the driver's left/right.
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from math import cos, pi, sin

import numpy as np
from highway_env.road.lane import AbstractLane, LineType

from hmpc_env.frames import map_to_sim, mirror, sim_to_map

DRIVING = "driving"
# OpenDRIVE lane types a car may drive in (and change into)
DRIVABLE = frozenset({"driving", "entry", "exit", "onRamp", "offRamp", "connectingRamp", "bidirectional"})


@dataclass(frozen=True)
class Steps:
    """Piecewise-constant function of s: ``values[i]`` holds on ``[starts[i], starts[i + 1])``."""

    starts: tuple[float, ...]
    values: tuple

    def __post_init__(self):
        if len(self.starts) != len(self.values) or not self.starts:
            raise ValueError(f"Steps needs as many starts as values, got {self.starts!r}, {self.values!r}")
        if any(b < a for a, b in zip(self.starts, self.starts[1:])):
            raise ValueError(f"Steps starts must increase, got {self.starts!r}")

    @classmethod
    def constant(cls, value) -> Steps:
        return cls((0.0,), (value,))

    def __call__(self, s: float):
        return self.values[max(bisect_right(self.starts, s) - 1, 0)]

    def sample(self, s: np.ndarray) -> np.ndarray:
        idx = np.clip(np.searchsorted(np.asarray(self.starts), s, side="right") - 1, 0, None)
        return np.asarray(self.values)[idx]


@dataclass(frozen=True)
class LaneMeta:
    """What the planner reads of a lane (Sec. 2.1.4: width, speed limit, lane id, marks)."""

    road_id: str
    section: int
    lane_id: int  # signed OpenDRIVE-style id: negative right of the reference line
    speed_limit: float  # [m/s]
    change_left: Steps  # bool over the lane's own s: may change into the left neighbour
    change_right: Steps
    direction: int = 1  # +1 drives along the road's reference line, -1 against it
    lane_type: str = DRIVING
    junction: str | None = None  # junction id when the lane is a junction connector
    turn: str | None = None  # "left" | "straight" | "right" for junction connectors
    oncoming: bool = False  # the other direction's lane, driven the lane's way only to overtake (CommonRoad)

    @property
    def drivable(self) -> bool:
        return self.lane_type in DRIVABLE


class SampledLane(AbstractLane):
    """A lane given by centre samples in the map frame, driven in the order of the samples."""

    def __init__(self, centre: np.ndarray, width: np.ndarray | float, meta: LaneMeta, line_types=None):
        centre = np.asarray(centre, dtype=float)
        if centre.ndim != 2 or centre.shape[1] != 2 or len(centre) < 2:
            raise ValueError(f"lane {meta.road_id}/{meta.lane_id}: centre must be (n>=2, 2), got {centre.shape}")
        keep = np.concatenate(([True], np.hypot(*np.diff(centre, axis=0).T) > 1e-6))
        centre = centre[keep]
        width = np.broadcast_to(np.asarray(width, dtype=float), keep.shape)[keep]
        if len(centre) < 2 or not np.all(np.isfinite(centre)) or not np.all(width > 0):
            raise ValueError(f"lane {meta.road_id}/{meta.lane_id}: degenerate centre line or width <= 0")
        self.meta = meta
        self.index = None  # set by LaneNetwork.finalize
        # sim frame (highway-env): mirror of the map frame
        sx, sy = map_to_sim(centre[:, 0], centre[:, 1])
        self._xy = np.column_stack([sx, sy])
        d = np.diff(self._xy, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        self._s = np.concatenate(([0.0], np.cumsum(seg)))
        self._seg_dir = d / seg[:, None]
        self._heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))  # per segment, sim frame
        self._width = width
        self.length = float(self._s[-1])
        # scalar-path copies (pure Python is faster than numpy for one point)
        self._s_list = self._s.tolist()
        self._x_list, self._y_list = self._xy[:, 0].tolist(), self._xy[:, 1].tolist()
        self._h_list = self._heading.tolist()
        self._w_list = width.tolist()
        self._s_inner = self._s_list[1:-1]
        self._width_const = float(width[0]) if np.ptp(width) == 0.0 else None
        # heading at each sample (mean of the adjacent chords; the end chords extrapolated half a
        # step so arcs keep their true end headings) and curvature in the map frame (positive left)
        h = self._heading
        if len(h) > 1:
            hs = np.concatenate(([1.5 * h[0] - 0.5 * h[1]], 0.5 * (h[1:] + h[:-1]), [1.5 * h[-1] - 0.5 * h[-2]]))
        else:
            hs = np.array([h[0], h[0]])
        self._hs = hs
        self._hs_list = hs.tolist()
        self._kappa = mirror(np.gradient(hs, self._s))
        self.line_types = line_types or [LineType.STRIPED, LineType.STRIPED]
        self.speed_limit = meta.speed_limit
        self.forbidden = False
        self.priority = 0
        self.width = float(np.max(width))
        self._straight = bool(np.ptp(self._heading) < 1e-9)

    # ---- highway-env lane interface (sim frame) -------------------------------------------
    def _locate(self, s: float) -> int:
        """Index of the segment holding s (the end segments extend to infinity)."""
        return bisect_right(self._s_inner, s)

    def position(self, longitudinal: float, lateral: float) -> np.ndarray:
        i = self._locate(longitudinal)
        u = longitudinal - self._s_list[i]
        h = self._h_list[i]
        x, y = self._x_list[i] + u * cos(h), self._y_list[i] + u * sin(h)
        if lateral:
            hn = self.heading_at(longitudinal)
            x, y = x - lateral * sin(hn), y + lateral * cos(hn)
        return np.array([x, y])

    def heading_at(self, longitudinal: float) -> float:
        i = self._locate(longitudinal)
        s0, s1 = self._s_list[i], self._s_list[i + 1]
        t = min(max((longitudinal - s0) / (s1 - s0), 0.0), 1.0)
        return self._hs_list[i] + t * (self._hs_list[i + 1] - self._hs_list[i])

    def width_at(self, longitudinal: float) -> float:
        if self._width_const is not None:
            return self._width_const
        i = self._locate(longitudinal)
        s0, s1 = self._s_list[i], self._s_list[i + 1]
        t = min(max((longitudinal - s0) / (s1 - s0), 0.0), 1.0)
        return self._w_list[i] + t * (self._w_list[i + 1] - self._w_list[i])

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        px, py = float(position[0]), float(position[1])
        if self._straight:
            i = 0
        else:
            d2 = (self._xy[:, 0] - px) ** 2 + (self._xy[:, 1] - py) ** 2
            k = int(np.argmin(d2))
            i = min(k, len(self._s_list) - 2)
            if 0 < k < len(self._s_list) - 1:
                # the nearest sample k joins segments k-1 and k: take the one the point projects onto
                h = self._h_list[k - 1]
                if (px - self._x_list[k]) * cos(h) + (py - self._y_list[k]) * sin(h) < 0:
                    i = k - 1
        h = self._h_list[i]
        c, s = cos(h), sin(h)
        dx, dy = px - self._x_list[i], py - self._y_list[i]
        return self._s_list[i] + dx * c + dy * s, -dx * s + dy * c

    def on_lane(self, position, longitudinal=None, lateral=None, margin: float = 0) -> bool:
        if longitudinal is None or lateral is None:
            longitudinal, lateral = self.local_coordinates(position)
        return (abs(lateral) <= self.width_at(longitudinal) / 2 + margin
                and -self.VEHICLE_LENGTH <= longitudinal < self.length + self.VEHICLE_LENGTH)

    def distance_with_heading(self, position, heading: float | None, heading_weight: float = 1.0) -> float:
        s, r = self.local_coordinates(position)
        d = abs(r) + max(s - self.length, 0.0) + max(-s, 0.0)
        if heading is None:
            return d
        a = (heading - self.heading_at(s) + pi) % (2 * pi) - pi
        return d + heading_weight * abs(a)

    @classmethod
    def from_config(cls, config: dict):
        raise NotImplementedError("SampledLane is built by hmpc_env.road builders")

    def to_config(self) -> dict:
        return {"class_path": "hmpc_env.road.lanes.SampledLane", "config": {"length": self.length}}

    # ---- metadata queries (map frame) -----------------------------------------------------
    @property
    def s_samples(self) -> np.ndarray:
        return self._s

    def map_points(self, s: np.ndarray, lateral_left: np.ndarray | float = 0.0) -> np.ndarray:
        """Map-frame points at lane coordinate s, ``lateral_left`` metres to the driver's left."""
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._s) - 2)
        u = s - self._s[i]
        d = self._seg_dir[i]
        hn = np.interp(s, self._s, self._hs)
        lat = mirror(lateral_left)  # sim lateral is to the right
        x = self._xy[i, 0] + u * d[..., 0] - lat * np.sin(hn)
        y = self._xy[i, 1] + u * d[..., 1] + lat * np.cos(hn)
        mx, my = sim_to_map(x, y)
        return np.stack([mx, my], axis=-1)

    def map_heading(self, s: np.ndarray) -> np.ndarray:
        """Heading in the map frame (counter-clockwise), continuous along the lane."""
        return sim_to_map(0.0, 0.0, np.interp(s, self._s, self._hs))[2]

    def widths(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self._s, self._width)

    def curvature_at(self, s: np.ndarray | float) -> np.ndarray:
        """Centre-line curvature in the map frame [1/m], positive when the lane bends left."""
        return np.interp(s, self._s, self._kappa)

    def end_pose_map(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in sim_to_map(self._x_list[-1], self._y_list[-1], self._hs_list[-1]))

    def __repr__(self) -> str:
        m = self.meta
        return f"SampledLane({m.road_id}/{m.section}/{m.lane_id}, {self.length:.1f} m)"

