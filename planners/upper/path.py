"""The chosen path as dense samples: a straight run behind the ego, the A* spirals, then the
last lane's centre line (and a straight run if the lane view ends), Sec. 3.1.3.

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
            return h00 * f[i] + h10 * h * df[i] + h01 * f[i + 1] + h11 * h * df[i + 1]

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
    # Last lane from the last endpoint on.
    a_q = float(geo.arc_at_station(last_lane, last_station))
    i0, i1 = geo.start[last_lane], geo.start[last_lane + 1]
    arcs = geo.arc[i0:i1]
    sel = slice(i0 + int(np.searchsorted(arcs, a_q + 1e-6)), i1)
    ax = np.concatenate(([a_q], geo.arc[sel]))
    lx = np.concatenate(([geo.at(geo.x, a_q)], geo.x[sel]))
    ly = np.concatenate(([geo.at(geo.y, a_q)], geo.y[sel]))
    lh = np.concatenate(([geo.at(geo.heading, a_q)], geo.heading[sel]))
    lk = np.concatenate(([geo.at(geo.kappa, a_q)], geo.kappa[sel]))
    lst = np.concatenate(([last_station], geo.skey[sel] - last_lane * LANE_OFFSET))
    if len(spirals.sf):
        ss, xs, ys, hs, ks = sample_spirals(spirals, nodes_per_spiral) if samples is None else samples
        ss = ss + np.concatenate(([0.0], np.cumsum(spirals.sf)[:-1]))[:, None]
        t = np.linspace(0.0, 1.0, ss.shape[1])
        st = stations[:-1, None] + np.diff(stations)[:, None] * t
        # each spiral's last node is the next one's first: keep it only for the last spiral
        body = [a[:, :-1].ravel() for a in (ss, xs, ys, hs, ks, st)]
        s_q = float(spirals.sf.sum())
        x0, y0, h0 = float(xs[0, 0]), float(ys[0, 0]), float(hs[0, 0])
    else:
        body = [np.zeros(0)] * 6
        s_q = 0.0
        x0, y0, h0 = float(lx[0]), float(ly[0]), float(lh[0])
    le_s = s_q + ax - a_q
    if le_s[-1] < s_end:  # lane view ends: straight on along its last heading
        extra = s_end - le_s[-1] + 1.0
        le_s = np.append(le_s, le_s[-1] + extra)
        lx = np.append(lx, lx[-1] + extra * np.cos(lh[-1]))
        ly = np.append(ly, ly[-1] + extra * np.sin(lh[-1]))
        lh = np.append(lh, lh[-1])
        lk = np.append(lk, 0.0)
        lst = np.append(lst, lst[-1] + extra)
    else:  # keep just past s_end
        m = int(np.searchsorted(le_s, s_end)) + 2
        le_s, lx, ly, lh, lk, lst = le_s[:m], lx[:m], ly[:m], lh[:m], lk[:m], lst[:m]
    b = max(back_length, 0.0) + 1.0
    st0 = float(body[5][0]) if len(body[5]) else last_station
    back = (np.array([-b]), np.array([x0 - b * np.cos(h0)]), np.array([y0 - b * np.sin(h0)]),
            np.array([h0]), np.array([0.0]), np.array([st0 - b]))
    cols = [np.concatenate([bk, bd, le]) for bk, bd, le in zip(back, body, (le_s, lx, ly, lh, lk, lst))]
    s, x, y, h, k, st = cols
    good = np.concatenate(([True], np.diff(s) > 1e-9))
    return DensePath(s[good], x[good], y[good], h[good], k[good], st[good], lanes)


def boundaries(path: DensePath, s: np.ndarray, x: np.ndarray, y: np.ndarray,
               geo: RoadGeometry, b_min: float) -> tuple[np.ndarray, np.ndarray]:
    """B_l(s) > 0 and B_r(s) < 0: distances from the path to the driving area's edges.

    At each sample the path's lane is the used lane whose centre is nearest in units of its
    half width; the edges are that lane's driving-area edges (outermost lanes reachable
    through permitted changes). Values are clamped to at least ``b_min`` in magnitude.
    """
    st = np.interp(s, path.s, path.station)
    lanes = np.asarray(path.lanes)[:, None] * np.ones((1, len(s)), dtype=int)  # (U, n)
    arc, lat = geo.project(lanes, x, y, geo.arc_at_station(lanes, st), iters=1)
    lo, hi = geo.lo[lanes], geo.hi[lanes]
    ac = np.minimum(np.maximum(arc, lo), hi)
    half = geo.at(geo.width, ac) / 2.0
    score = np.abs(lat) / half + np.where(arc != ac, 10.0 + np.abs(arc - ac), 0.0)
    best = np.argmin(score, axis=0)
    pick = (best, np.arange(len(s)))
    bl = geo.at(geo.left_edge, ac[pick]) - lat[pick]
    br = geo.at(geo.right_edge, ac[pick]) - lat[pick]
    return np.maximum(bl, b_min), np.minimum(br, -b_min)
