"""The chosen path as dense samples (Sec. 3.1.3): a straight run behind the ego, the A*
spirals, the extension spirals along the last lane (lattice.build_lattice), then, if still
short, that lane's centre line and a straight run where the lane view ends.

Nodes carry (s, x, y, heading, kappa); positions between nodes are cubic Hermite
interpolants with the exact tangents (cos, sin heading), so resampling a spiral path costs no
integration and is accurate to well below a millimetre for node spacings of a few metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry import LANE_OFFSET, RoadGeometry
from planners.upper.spiral import SpiralBatch, sample_spirals


@dataclass(frozen=True)
class DensePath:
    """Path nodes, s increasing, with the lanes each stretch belongs to.

    ``station`` is a guess of the reference-line station of each node (for projections);
    ``lanes`` lists the lane indices the path uses (for the boundaries B_l, B_r).
    """

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray
    station: np.ndarray
    lanes: tuple[int, ...]

    def resample(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) at arc lengths ``s`` by cubic Hermite interpolation."""
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        h = self.s[i + 1] - self.s[i]
        u = (s - self.s[i]) / h
        h00 = (1 + 2 * u) * (1 - u) ** 2
        h10 = u * (1 - u) ** 2
        h01 = u * u * (3 - 2 * u)
        h11 = u * u * (u - 1)

        def herm(f: np.ndarray, df: np.ndarray) -> np.ndarray:
            out: np.ndarray = h00 * f[i] + h10 * h * df[i] + h01 * f[i + 1] + h11 * h * df[i + 1]
            return out

        c, sn = np.cos(self.heading), np.sin(self.heading)
        return herm(self.x, c), herm(self.y, sn), herm(self.heading, self.kappa)


def compose_path(spirals: SpiralBatch, stations: np.ndarray, geo: RoadGeometry, last_lane: int,
                 last_station: float, lanes: tuple[int, ...], back_length: float, s_end: float,
                 nodes_per_spiral: int = 17, samples: tuple[np.ndarray, ...] | None = None) -> DensePath:
    """Join the chosen spirals (in path order; ``stations`` (S + 1,) at their endpoints) into
    one path from s = -back_length - 1 to at least s_end.

    After the spirals the path follows ``last_lane``'s centre from ``last_station`` on, then a
    straight line if the lane view ends. With no spirals it starts on that lane at that station
    instead of at the ego. The back run is straight, along the start heading. ``samples`` may
    pass in ``sample_spirals(spirals, n)`` (then nodes_per_spiral is n).
    """
    if len(spirals.sf):
        ss, xs, ys, hs, ks = sample_spirals(spirals, nodes_per_spiral) if samples is None else samples
        n = ss.shape[1]
        ss = ss + np.concatenate(([0.0], np.cumsum(spirals.sf)[:-1]))[:, None]
        st = stations[:-1, None] + np.diff(stations)[:, None] * (np.arange(n) / (n - 1))
        # each spiral's last node is the next one's first: drop it, except after the last spiral
        body = [np.append(a[:, :-1].ravel(), a[-1, -1]) for a in (ss, xs, ys, hs, ks, st)]
        s_q = float(ss[-1, -1])
    else:
        a0 = np.atleast_1d(geo.arc_at_station(last_lane, last_station))
        body = [np.zeros(1), geo.at(geo.x, a0), geo.at(geo.y, a0), geo.at(geo.heading, a0),
                geo.at(geo.kappa, a0), np.full(1, float(last_station))]
        s_q = 0.0
    parts = [body]
    if s_q < s_end:  # the last lane's centre line from the last node on, then straight on
        a_q = float(geo.arc_at_station(last_lane, last_station))
        i1 = geo.start[last_lane + 1]
        i0 = min(int(np.searchsorted(geo.arc, a_q + 1e-6)), i1)
        i1 = min(i1, int(np.searchsorted(geo.arc, a_q + (s_end - s_q))) + 2)
        sel = slice(i0, i1)
        lane_part = [s_q + geo.arc[sel] - a_q, geo.x[sel], geo.y[sel], geo.heading[sel], geo.kappa[sel],
                     geo.skey[sel] - last_lane * LANE_OFFSET]
        parts.append(lane_part)
        end = [c[-1] if len(c) else b[-1] for c, b in zip(lane_part, body)]
        if end[0] < s_end:  # lane view ends: straight on along its last heading
            extra = s_end - end[0] + 1.0
            parts.append([np.array([end[0] + extra]), np.array([end[1] + extra * np.cos(end[3])]),
                          np.array([end[2] + extra * np.sin(end[3])]), np.array([end[3]]), np.zeros(1),
                          np.array([end[5] + extra])])
    x0, y0, h0 = float(body[1][0]), float(body[2][0]), float(body[3][0])
    b = max(back_length, 0.0) + 1.0  # straight run behind the start
    back = [np.array([-b, 0.0]), np.array([x0 - b * np.cos(h0), x0]), np.array([y0 - b * np.sin(h0), y0]),
            np.array([h0, h0]), np.zeros(2), np.array([body[5][0] - b, body[5][0]])]
    cols = [np.concatenate([bk[:1], *c]) for bk, *c in zip(back, *parts)]
    s, x, y, h, k, st = cols
    h = np.unwrap(h)  # lanes may carry headings 2 pi apart; the path's Phi must be continuous
    good = np.concatenate(([True], np.diff(s) > 1e-9))
    if not good.all():
        s, x, y, h, k, st = (c[good] for c in (s, x, y, h, k, st))
    return DensePath(s, x, y, h, k, st, lanes)


def boundaries(path: DensePath, s: np.ndarray, x: np.ndarray, y: np.ndarray,
               geo: RoadGeometry, b_min: float) -> tuple[np.ndarray, np.ndarray]:
    """B_l(s) > 0 and B_r(s) < 0: distances from the path to the driving area's edges.

    At each sample the path's lane is the used lane whose centre is nearest in units of its
    half width; the edges are that lane's driving-area edges (outermost lanes reachable
    through permitted changes). Values are clamped to at least ``b_min`` in magnitude.
    """
    st = np.interp(s, path.s, path.station)
    lanes = np.repeat(np.asarray(path.lanes), len(s)).reshape(-1, len(s))  # (U, n)
    arc, lat = geo.project(lanes, x, y, geo.arc_at_station(lanes, st), iters=1)
    lo, hi = geo.lo[lanes], geo.hi[lanes]
    ac = np.minimum(np.maximum(arc, lo), hi)
    if len(lanes) > 1:
        half = geo.at(geo.width, ac) / 2.0
        score = np.abs(lat) / half + np.where(arc != ac, 10.0 + np.abs(arc - ac), 0.0)
        pick = (np.argmin(score, axis=0), np.arange(len(s)))
        ac, lat = ac[pick], lat[pick]
    else:
        ac, lat = ac[0], lat[0]
    bl = geo.at(geo.left_edge, ac) - lat
    br = geo.at(geo.right_edge, ac) - lat
    return np.maximum(bl, b_min), np.minimum(br, -b_min)
