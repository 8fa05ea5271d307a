"""Lane geometry in numpy: poses along lanes, projection of points, driving-area edges, and
the corners of a vehicle's body.

The planner's lanes come as :class:`planners.types.LaneView` samples. :class:`RoadGeometry`
turns a :class:`RoadView` into one set of concatenated arrays once per planning cycle, so every
query over points of several lanes is a handful of ``np.interp`` calls with no loop over
lanes or samples: lane i's samples live at the global coordinate ``arc + i * LANE_OFFSET``
(its own centre-line arc length, shifted), and station queries use ``station + i * LANE_OFFSET``.

Per sample it also holds the lateral offsets of the driving area's left and right edges from
the lane centre (Sec. 2.1.4: marks that forbid a lane change bound the driving area, so the
edges run along the outermost lanes reachable through permitted changes).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike

from planners.types import RoadView

LANE_OFFSET = 1.0e6  # [m] between lanes in the concatenated coordinates; far beyond any view


def _edges(skey: np.ndarray, lane: np.ndarray, width: np.ndarray, code: np.ndarray,
           st_lo: np.ndarray, st_hi: np.ndarray, room: np.ndarray | None = None) -> np.ndarray:
    """Centre -> driving-area edge on one side for every sample (concatenated arrays), >= 0.

    Sample of lane i: w_i / 2, plus, where ``code`` (the neighbour on that side into which a
    change is permitted, else -1) is j, w_j / 2 + lane j's own edge at the same station, else
    ``room`` (LaneView.room_left / room_right, 0 where None). A fixed-point iteration: after k
    rounds chains of k permitted changes are complete.
    """
    has = code >= 0
    half: np.ndarray = width / 2.0
    if room is not None:
        half = half + np.where(has, 0.0, room)
    if not has.any():
        return half
    j = code[has]
    station = skey[has] - lane[has] * LANE_OFFSET
    key = np.clip(station, st_lo[j], st_hi[j]) + j * LANE_OFFSET
    wj = np.interp(key, skey, width)
    edge: np.ndarray = half.copy()
    for _ in range(len(st_lo)):
        new = half.copy()
        new[has] = half[has] + wj / 2.0 + np.interp(key, skey, edge)
        if np.array_equal(new, edge):
            break
        edge = new
    else:
        raise ValueError("RoadView: lane neighbours form a cycle of permitted changes")
    return edge


@dataclass(frozen=True)
class RoadGeometry:
    """All lanes of a RoadView as concatenated arrays (see the module docstring).

    ``arc`` is the global coordinate (own arc length + lane * LANE_OFFSET); ``skey`` the global
    station coordinate; ``lo`` / ``hi`` (L,) the global arc range of each lane; ``start`` (L + 1,)
    the index of each lane's first sample.
    """

    road: RoadView
    arc: np.ndarray
    skey: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    kappa: np.ndarray
    width: np.ndarray
    speed_limit: np.ndarray
    left_edge: np.ndarray
    right_edge: np.ndarray
    code_left: np.ndarray  # per sample: left neighbour into which changing is permitted, else -1
    code_right: np.ndarray
    lane: np.ndarray  # lane index of each sample
    lo: np.ndarray
    hi: np.ndarray
    st_lo: np.ndarray  # (L,) first and last station of each lane
    st_hi: np.ndarray
    start: np.ndarray
    index: np.ndarray  # 0, 1, .., n - 1 as floats: np.interp onto it locates samples

    @classmethod
    def from_view(cls, road: RoadView) -> RoadGeometry:
        lanes = road.lanes
        if not lanes:
            raise ValueError("RoadView: no lanes")
        if not 0 <= road.ego_lane < len(lanes):
            raise ValueError(f"RoadView.ego_lane {road.ego_lane} out of range ({len(lanes)} lanes)")
        for ln in lanes:
            m = len(ln.station)
            for name in ("x", "y", "heading", "kappa", "width", "speed_limit", "change_left",
                         "change_right", "left", "right"):
                if len(getattr(ln, name)) != m:
                    raise ValueError(f"LaneView {ln.key!r}: field {name} has length "
                                     f"{len(getattr(ln, name))}, station has {m}")
            if m < 2 or not (ln.station[-1] - ln.station[0]) < LANE_OFFSET / 4:
                raise ValueError(f"LaneView {ln.key!r}: needs >= 2 samples over < {LANE_OFFSET / 4} m")
        n_l = len(lanes)
        counts = [len(ln.station) for ln in lanes]
        cat = np.concatenate
        lane = np.repeat(np.arange(n_l), counts)
        start = np.concatenate(([0], np.cumsum(counts)))
        x = cat([ln.x for ln in lanes]).astype(float)
        y = cat([ln.y for ln in lanes]).astype(float)
        seg = np.hypot(np.diff(x), np.diff(y))
        seg[start[1:-1] - 1] = 0.0  # no length between one lane's last sample and the next's first
        own = np.concatenate(([0.0], np.cumsum(seg)))
        own -= np.repeat(own[start[:-1]], counts)
        arc = own + lane * LANE_OFFSET
        skey = cat([ln.station for ln in lanes]).astype(float) + lane * LANE_OFFSET
        width = cat([ln.width for ln in lanes]).astype(float)
        dkey = np.diff(skey)
        if not np.all(dkey > 0) or not np.all(width > 0):
            bad = lanes[int(lane[np.flatnonzero(~(np.append(dkey, 1.0) > 0) | ~(width > 0))[0]])].key
            raise ValueError(f"LaneView {bad!r}: station must increase and width must be > 0")
        st_lo = np.array([float(ln.station[0]) for ln in lanes])
        st_hi = np.array([float(ln.station[-1]) for ln in lanes])
        rooms: list[np.ndarray | None] = []
        for side in ("left", "right"):
            given = [getattr(ln, f"room_{side}") for ln in lanes]
            if all(r is None for r in given):
                rooms.append(None)
                continue
            for ln, r in zip(lanes, given, strict=True):
                if r is not None and len(r) != len(ln.station):
                    raise ValueError(f"LaneView {ln.key!r}: field room_{side} has length {len(r)}, "
                                     f"station has {len(ln.station)}")
            room = cat([np.zeros(len(ln.station)) if r is None else np.asarray(r, float) for ln, r in zip(lanes, given, strict=True)])
            if not np.all(room >= 0.0):
                raise ValueError(f"RoadView: room_{side} must be >= 0")
            rooms.append(room)
        codes = []
        for side in ("left", "right"):
            nb = cat([ln.left if side == "left" else ln.right for ln in lanes]).astype(int)
            ok = cat([ln.change_left if side == "left" else ln.change_right for ln in lanes]).astype(bool)
            if np.any(nb >= n_l):
                raise ValueError(f"RoadView: a {side} neighbour index is >= the number of lanes ({n_l})")
            codes.append(np.where(ok & (nb >= 0), nb, -1))
        heading = cat([ln.heading for ln in lanes]).astype(float)
        return cls(
            road=road, arc=arc, skey=skey, x=x, y=y, heading=heading, cos=np.cos(heading),
            sin=np.sin(heading), kappa=cat([ln.kappa for ln in lanes]).astype(float), width=width,
            speed_limit=cat([ln.speed_limit for ln in lanes]).astype(float),
            left_edge=_edges(skey, lane, width, codes[0], st_lo, st_hi, rooms[0]),
            right_edge=-_edges(skey, lane, width, codes[1], st_lo, st_hi, rooms[1]),
            code_left=codes[0], code_right=codes[1], lane=lane, lo=arc[start[:-1]],
            hi=arc[start[1:] - 1], st_lo=st_lo, st_hi=st_hi, start=start,
            index=np.arange(len(arc), dtype=float))

    @property
    def n_lanes(self) -> int:
        return len(self.lo)

    @overload
    def arc_at_station(self, lane: int, station: float) -> np.float64: ...
    @overload
    def arc_at_station(self, lane: np.ndarray, station: np.ndarray) -> np.ndarray: ...

    def arc_at_station(self, lane: ArrayLike, station: ArrayLike) -> np.ndarray | np.float64:
        """Global arc of the centre point of ``lane`` at reference-line ``station`` (clamped to
        the lane's stations); a numpy scalar for a scalar lane and station."""
        lane = np.asarray(lane)
        st = np.minimum(np.maximum(station, self.st_lo[lane]), self.st_hi[lane])
        arc: np.ndarray | np.float64 = np.interp(st + lane * LANE_OFFSET, self.skey, self.arc)
        return arc

    def at(self, values: np.ndarray, arc: np.ndarray) -> np.ndarray:
        """Interpolate a per-sample array (e.g. ``self.width``) at global arcs."""
        out: np.ndarray = np.interp(arc, self.arc, values)
        return out

    def project(self, lane: np.ndarray, px: np.ndarray, py: np.ndarray, arc_guess: np.ndarray,
                iters: int = 2) -> tuple[np.ndarray, np.ndarray]:
        """Foot points of (px, py) on the centre lines of ``lane`` (per point).

        Returns (global arc, signed lateral offset, left > 0). Updates a += (p - c(a)) . t(a)
        from ``arc_guess`` (a few metres off is fine); the returned arc is not clamped, so points
        beyond a lane's ends get an arc outside [lo, hi] of that lane.
        """
        lo, hi = self.lo[lane], self.hi[lane]
        a = np.minimum(np.maximum(arc_guess, lo), hi)
        last = len(self.arc) - 2
        for k in range(iters + 1):
            # one search (np.interp onto the sample index: it reuses the previous bracket, and
            # the points come in runs along each spiral), then four gathers
            f = np.interp(a, self.arc, self.index)
            i = np.minimum(f.astype(np.intp), last)
            u = f - i
            dx = px - (self.x[i] + u * (self.x[i + 1] - self.x[i]))
            dy = py - (self.y[i] + u * (self.y[i + 1] - self.y[i]))
            c = self.cos[i] + u * (self.cos[i + 1] - self.cos[i])
            s = self.sin[i] + u * (self.sin[i + 1] - self.sin[i])
            along = dx * c + dy * s
            if k == iters:
                break
            a = np.minimum(np.maximum(a + along, lo), hi)
        norm = np.sqrt(c * c + s * s)
        lat = (dy * c - dx * s) / norm
        return a + along / norm, lat

    def inside(self, lane: np.ndarray, arc: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Whether projected points lie in the driving area as seen from ``lane``."""
        lo, hi = self.lo[lane], self.hi[lane]
        ac = np.minimum(np.maximum(arc, lo), hi)
        ok: np.ndarray = (arc >= lo) & (arc <= hi) & (lat <= self.at(self.left_edge, ac)) & (
            lat >= self.at(self.right_edge, ac))
        return ok

    def segment_neighbours(self, stations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Left and right (L, len(stations) - 1) arrays: for every lane and stretch
        [stations[q], stations[q+1]], the neighbour into which changing is permitted over the
        whole stretch, else -1 (no neighbour, it changes, the change is forbidden somewhere, or
        the lane does not cover the stretch)."""
        lanes = np.arange(self.n_lanes)[:, None]
        a, b = stations[None, :-1], stations[None, 1:]
        first, last = self.start[:-1, None], self.start[1:, None] - 1
        i0 = np.clip(np.searchsorted(self.skey, a + lanes * LANE_OFFSET, side="right") - 1, first, last)
        i1 = np.clip(np.searchsorted(self.skey, b + lanes * LANE_OFFSET, side="left"), first, last)
        covered = (a >= self.st_lo[:, None] - 1e-9) & (b <= self.st_hi[:, None] + 1e-9)
        out = []
        for code in (self.code_left, self.code_right):
            changes = np.concatenate(([0], np.cumsum(code[1:] != code[:-1])))
            good = covered & (changes[i1] == changes[i0]) & (code[i0] >= 0)
            out.append(np.where(good, code[i0], -1))
        return out[0], out[1]


@overload
def wrap_angle(a: float) -> np.float64: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a: ArrayLike) -> np.ndarray | np.float64:
    """Angle(s) into [-pi, pi) (a numpy scalar for a scalar)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def corner_point(x: Any, y: Any, phi: Any, lon: Any, lat: Any, lib: Any = np) -> tuple[Any, Any]:
    """The point (lon forward, lat left) of a body at (x, y, phi) in a right-handed frame;
    ``lib`` is numpy or casadi (the MPCC's corner terms use the same function)."""
    c, s = lib.cos(phi), lib.sin(phi)
    return x + lon * c - lat * s, y + lon * s + lat * c


def pure_pursuit_steer(x: Any, y: Any, phi: Any, tx: Any, ty: Any, ld: Any, wheelbase: float,
                       lib: Any = np) -> Any:
    """Pure pursuit: the steering angle atan(2 l sin(alpha) / ld) of a bicycle of wheelbase ``l``
    at (x, y, phi) towards the target (tx, ty) at look-ahead distance ``ld`` > 0, alpha the
    target's bearing from the heading (positive left in a right-handed frame). ``lib`` is math,
    numpy or casadi: the scripted humans steer with it, and so does the braking fallback."""
    alpha = lib.atan2(ty - y, tx - x) - phi
    return lib.atan2(2.0 * wheelbase * lib.sin(alpha), ld)


def body_corners(position: ArrayLike, heading: float, length: float, width: float) -> np.ndarray:
    """The four corners (front left, front right, rear right, rear left) of a rectangle centred at
    ``position``, shape (4, 2). In highway-env's mirrored frame the same formula holds (the
    mirror maps a rectangle onto a rectangle), with "left" and "right" swapped."""
    x, y = np.asarray(position, dtype=float)
    hl, hw = 0.5 * length, 0.5 * width
    return np.array([corner_point(x, y, heading, lon, lat) for lon, lat in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))])
