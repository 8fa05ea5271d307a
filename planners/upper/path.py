"""The chosen path as dense samples: a straight run behind the ego, the A* spirals, then the
last lane's centre line (and a straight run if the lane view ends), Sec. 3.1.3.

Nodes carry (s, x, y, heading, kappa); positions between nodes are cubic Hermite
interpolants with the exact tangents (cos, sin heading), so resampling a spiral path costs no
integration and is accurate to well below a millimetre for node spacings of a few metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry import LaneGeometry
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


def compose_path(spirals: SpiralBatch, stations: np.ndarray, last_lane: LaneGeometry,
                 last_station: float, lanes: tuple[int, ...], back_length: float,
                 s_end: float, nodes_per_spiral: int = 17,
                 start_pose: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> DensePath:
    """Join the chosen spirals (in path order; ``stations`` (S + 1,) at their endpoints) into
    one path from s = -back_length to at least s_end.

    With no spirals the path starts on ``last_lane`` at ``last_station`` instead of at
    ``start_pose``. The back run is straight, along the start heading.
    """
    parts_s, parts_x, parts_y, parts_h, parts_k, parts_st = [], [], [], [], [], []
    if len(spirals.sf):
        ss, xs, ys, hs, ks = sample_spirals(spirals, nodes_per_spiral)
        offs = np.concatenate(([0.0], np.cumsum(spirals.sf)[:-1]))
        ss = ss + offs[:, None]
        t = np.linspace(0.0, 1.0, nodes_per_spiral)
        st = stations[:-1, None] + np.diff(stations)[:, None] * t
        keep = np.s_[:, :-1]  # drop each spiral's last node: it is the next one's first
        for arr, dst in ((ss, parts_s), (xs, parts_x), (ys, parts_y), (hs, parts_h), (ks, parts_k), (st, parts_st)):
            dst.append(arr[keep].ravel())
        s_q = float(spirals.sf.sum())
        x0, y0, h0, k0 = xs[0, 0], ys[0, 0], hs[0, 0], ks[0, 0]
    else:
        s_q = 0.0
        a = float(last_lane.arc_at_station(last_station))
        x0, y0, h0 = (float(v) for v in last_lane.pose(a))
        k0 = float(np.interp(a, last_lane.arc, last_lane.view.kappa))
    # Last lane from the last endpoint on.
    g = last_lane
    a_q = float(g.arc_at_station(last_station))
    sel = g.arc > a_q + 1e-6
    ax = np.concatenate(([a_q], g.arc[sel]))
    lx, ly, lh = g.pose(ax)
    lk = np.interp(ax, g.arc, g.view.kappa)
    lst = g.station_at_arc(ax)
    if not len(spirals.sf):
        lh = lh.copy()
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
    # Straight run behind the start.
    b = max(back_length, 0.0) + 1.0
    back = (np.array([-b]), np.array([x0 - b * np.cos(h0)]), np.array([y0 - b * np.sin(h0)]),
            np.array([h0]), np.array([0.0]), np.array([parts_st[0][0] - b if parts_st else last_station - b]))
    s = np.concatenate([back[0], *parts_s, le_s])
    x = np.concatenate([back[1], *parts_x, lx])
    y = np.concatenate([back[2], *parts_y, ly])
    h = np.concatenate([back[3], *parts_h, lh])
    k = np.concatenate([back[4], *parts_k, lk])
    st = np.concatenate([back[5], *parts_st, lst])
    # The back run's end node sits at s = 0 with the start pose and zero curvature behind.
    s = np.insert(s, 1, 0.0 if parts_s else s_q)
    x = np.insert(x, 1, x0)
    y = np.insert(y, 1, y0)
    h = np.insert(h, 1, h0)
    k = np.insert(k, 1, k0)
    st = np.insert(st, 1, st[1] if parts_s else last_station)
    good = np.concatenate(([True], np.diff(s) > 1e-9))
    return DensePath(s[good], x[good], y[good], h[good], k[good], st[good], lanes)


def boundaries(path: DensePath, s: np.ndarray, x: np.ndarray, y: np.ndarray,
               geoms: tuple[LaneGeometry, ...], b_min: float) -> tuple[np.ndarray, np.ndarray]:
    """B_l(s) > 0 and B_r(s) < 0: distances from the path to the driving area's edges.

    At each sample the path's lane is the used lane whose centre is nearest in units of its
    half width; the edges are that lane's driving-area edges (outermost lanes reachable
    through permitted changes). Values are clamped to at least ``b_min`` in magnitude.
    """
    st = np.interp(s, path.s, path.station)
    best = np.full(len(s), np.inf)
    bl = np.full(len(s), b_min)
    br = np.full(len(s), -b_min)
    for li in path.lanes:
        g = geoms[li]
        arc, lat = g.project(x, y, g.arc_at_station(st))
        ac = np.clip(arc, g.arc[0], g.arc[-1])
        half = np.interp(ac, g.arc, g.view.width) / 2.0
        score = np.abs(lat) / half + np.where(arc != ac, 10.0 + np.abs(arc - ac), 0.0)
        left, right = g.edges_at(ac)
        better = score < best
        best = np.where(better, score, best)
        bl = np.where(better, left - lat, bl)
        br = np.where(better, right - lat, br)
    return np.maximum(bl, b_min), np.minimum(br, -b_min)
