"""The state lattice of Sec. 3.1.1: rows of endpoints and Algorithm 1's connections.

Row q (q = 1..Q) holds one endpoint at the centre of every lane present at station q * ds_c
along the route's reference line; row 0 is the ego pose with the curvature of eq. (5).
Connections follow Algorithm 1 exactly as printed, between the same or adjacent lanes only,
and a lane change only where the lane metadata permits it over the whole stretch it spans.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planners.geometry import RoadGeometry

DIRECT, INDIRECT, FULL, EXTENSION = "direct", "indirect", "full", "extension"


def choose_rows(v0: float, *, q_min: int = 6, q_max: int = 10, q_speed_step: float = 3.0,
                horizon: float = 5.0, min_length: float = 30.0, length_margin: float = 5.0,
                ds_min: float = 5.0, ds_max: float = 15.0) -> tuple[int, float]:
    """Q and ds_c from the current speed v0 (Sec. 3.1.1, Remark 3.2).

    Q = clip(q_min + floor(v0 / q_speed_step), q_min, q_max): one more row per 3 m/s, so
    6 rows at standstill and 10 from 12 m/s. ds_c = clip(D / Q, ds_min, ds_max) with
    D = max(v0 * horizon + length_margin, min_length), so Q * ds_c covers what the ego drives
    in the lower level's 5 s horizon at its current speed (unless ds_max caps it).
    """
    v0 = max(float(v0), 0.0)
    q = int(min(max(q_min + math.floor(v0 / q_speed_step), q_min), q_max))
    reach = max(v0 * horizon + length_margin, min_length)
    ds = float(min(max(reach / q, ds_min), ds_max))
    return q, ds


def algorithm1(rho: tuple[int, ...] | list[int]) -> list[tuple[int, int, str]]:
    """Algorithm 1 as printed: (row from, row to, mode) for q = 1..Q, rho = (rho_0, ..., rho_Q).

    rho_{-1} = rho_{-2} = 0 (rows that do not exist); a connection with such a row is listed
    by the algorithm but joins nothing, so it is left out here.
    """
    rho = list(rho)
    out: list[tuple[int, int, str]] = []
    r1, r2, r3 = rho[0], 0, 0  # rho_{q-1}, rho_{q-2}, rho_{q-3}
    for q in range(1, len(rho)):
        rq = rho[q]
        out.append((q - 1, q, DIRECT if rq == r1 else FULL))
        if q - 2 >= 0:
            out.append((q - 2, q, INDIRECT if rq == r2 else FULL))
        if q - 3 >= 0 and rq == r3:
            out.append((q - 3, q, INDIRECT))
        r3, r2, r1 = r2, r1, rq
    return out


@lru_cache(maxsize=64)
def _candidates(rho: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """Algorithm 1's row pairs expanded to all endpoint pairs: (qa, ia, qb, ib, mode code).

    Depends on rho only, which repeats from cycle to cycle, hence the cache.
    """
    parts = []
    for qa, qb, mode in algorithm1(rho):
        ia, ib = np.meshgrid(np.arange(rho[qa]), np.arange(rho[qb]), indexing="ij")
        m = _MODE_CODE[mode]
        parts.append(np.stack([np.full(ia.size, qa), ia.ravel(), np.full(ia.size, qb), ib.ravel(),
                               np.full(ia.size, m)], axis=1))
    out = np.concatenate(parts) if parts else np.zeros((0, 5), dtype=int)
    return tuple(np.ascontiguousarray(c) for c in out.T)


_MODE_CODE = {DIRECT: 0, INDIRECT: 1, FULL: 2}
_MODE_NAME = (DIRECT, INDIRECT, FULL)


def connect(row_lanes: list[list[int]], seg_left: np.ndarray, seg_right: np.ndarray
            ) -> list[tuple[int, int, int, int, str]]:
    """Algorithm 1 expanded to endpoints: (row a, index in row a, row b, index in row b, mode).

    ``row_lanes[q]`` lists the lanes of row q's endpoints; ``seg_left[lane, q]`` is the left
    neighbour into which ``lane`` may change over the stretch from row q to row q + 1 (-1: none
    or forbidden), likewise ``seg_right``. Direct connections join the same lane, indirect ones
    different lanes, full ones both; a pair of different lanes is joined only if the second is
    the first's permitted neighbour over every stretch between the two rows.
    """
    qa, ia, qb, ib, mode = _candidates(tuple(len(r) for r in row_lanes))
    keep = connect_mask(row_lanes, np.asarray(seg_left), np.asarray(seg_right), qa, ia, qb, ib, mode)
    names = [_MODE_NAME[m] for m in mode[keep].tolist()]
    return list(zip(qa[keep].tolist(), ia[keep].tolist(), qb[keep].tolist(), ib[keep].tolist(), names))


def connect_mask(row_lanes: list[list[int]], seg_left: np.ndarray, seg_right: np.ndarray,
                 qa: np.ndarray, ia: np.ndarray, qb: np.ndarray, ib: np.ndarray, mode: np.ndarray
                 ) -> np.ndarray:
    """Which candidate pairs of :func:`_candidates` survive the lane rules (vectorised)."""
    width = max(len(r) for r in row_lanes)
    table = np.array([r + [-1] * (width - len(r)) for r in row_lanes])
    la, lb = table[qa, ia], table[qb, ib]
    same = la == lb
    ok_l = np.ones(len(la), dtype=bool)
    ok_r = np.ones(len(la), dtype=bool)
    n_seg = seg_left.shape[1] if seg_left.ndim == 2 else 0
    for k in range(int((qb - qa).max()) if len(qa) else 0):
        q = np.minimum(qa + k, max(n_seg - 1, 0))
        inside = qa + k < qb
        if n_seg:
            ok_l &= ~inside | (seg_left[la, q] == lb)
            ok_r &= ~inside | (seg_right[la, q] == lb)
        else:
            ok_l &= ~inside
            ok_r &= ~inside
    change = ~same & (mode != 0) & (ok_l | ok_r)
    allowed: np.ndarray = (same & (mode != 1)) | change
    return allowed


@dataclass(frozen=True)
class Lattice:
    """Endpoints (nodes) and connections (edges) of one planning cycle.

    Node k: row ``row[k]``, lane index ``lane[k]`` into RoadView.lanes, pose (x, y, heading,
    kappa), ``station``, ``lane_id`` and ``speed_limit``. Node 0 is the ego. ``edges`` is
    (E, 2) of node indices (from, to), to in a later row; ``modes`` says which Algorithm 1
    mode produced each edge. Rows after ``rows`` are extension rows (see build_lattice); their
    edges come last, from ``n_search`` on.
    """

    ds: float
    rows: int  # Q actually built (fewer than asked if the road view ends)
    rho: tuple[int, ...]
    row: np.ndarray
    lane: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray
    station: np.ndarray
    lane_id: np.ndarray
    speed_limit: np.ndarray
    edges: np.ndarray
    modes: tuple[str, ...]
    n_alg: int  # edges [0, n_alg) are Algorithm 1's, the rest extension edges
    ext_next: np.ndarray  # per node: the extension edge leaving it, or -1

    @property
    def n_search(self) -> int:
        """Number of edges of the search graph (Algorithm 1's); extension edges follow."""
        return self.n_alg

    def extension_chain(self, node: int) -> list[int]:
        """Extension edge indices that continue the path from a node of row Q along its lane."""
        out = []
        k = int(self.ext_next[node])
        while k >= 0:
            out.append(k)
            k = int(self.ext_next[self.edges[k, 1]])
        return out

    def pose(self, idx: np.ndarray) -> np.ndarray:
        return np.stack([self.x[idx], self.y[idx], self.heading[idx], self.kappa[idx]], axis=1)


def build_lattice(geo: RoadGeometry, ego_kappa: float, rows: int, ds: float,
                  extend_to: float = 0.0, ext_factor: float = 1.0) -> Lattice:
    """Rows of endpoints every ds along the reference line and Algorithm 1's connections.

    A lane has an endpoint in row q if its samples cover station q * ds; the lattice stops at
    the first row without any lane (the road view ends). Nodes are ordered by row, then lane
    index, and edges in Algorithm 1's order: the order fixes A*'s tie-breaking.

    ``extend_to`` > Q * ds adds extension rows (every ext_factor * ds, up to one past it) with only
    same-lane connections (mode EXTENSION, after all Algorithm 1 edges). They are not part of
    the search graph: the reference path follows them after row Q, so it continues on smooth
    spirals rather than on the lane centre line's curvature jumps.
    """
    if rows < 1:
        raise ValueError(f"build_lattice: rows must be >= 1, got {rows}")
    if not ds > 0:
        raise ValueError(f"build_lattice: ds must be > 0, got {ds}")
    ego = geo.road.ego_lane
    st_rows = np.arange(1, rows + 1) * ds
    present = (geo.st_lo[:, None] <= st_rows + 1e-9) & (st_rows <= geo.st_hi[:, None] + 1e-9)  # (L, Q)
    empty = np.flatnonzero(~present.any(axis=0))
    q_built = int(empty[0]) if empty.size else rows
    present = present[:, :q_built]
    n_ext = 0
    if q_built == rows and extend_to > q_built * ds:
        ext_ds = ext_factor * ds
        n_ext = int(np.ceil((extend_to - q_built * ds) / ext_ds)) + 1
        st_ext = q_built * ds + (1 + np.arange(n_ext)) * ext_ds
        cover = (geo.st_lo[:, None] <= st_ext + 1e-9) & (st_ext <= geo.st_hi[:, None] + 1e-9)
        cover &= np.cumprod(cover, axis=1).astype(bool)  # a lane's extension stops at its first gap
        cover &= present[:, -1:]  # and only lanes of row Q continue
        all_st = np.concatenate([st_rows[:q_built], st_ext])
        all_p = np.concatenate([present, cover], axis=1)
    else:
        all_st, all_p = st_rows[:q_built], present
    qq, ll = np.nonzero(all_p.T)  # row-major: by row, then lane
    lane = np.concatenate(([ego], ll))
    row = np.concatenate(([0], qq + 1))
    station = np.concatenate(([0.0], all_st[qq]))
    arc = geo.arc_at_station(lane, station)
    x, y, heading = geo.at(geo.x, arc), geo.at(geo.y, arc), geo.at(geo.heading, arc)
    kappa, vlim = geo.at(geo.kappa, arc), geo.at(geo.speed_limit, arc)
    x[0], y[0], heading[0], kappa[0] = 0.0, 0.0, 0.0, ego_kappa
    lane_id = np.array([ln.lane_id for ln in geo.road.lanes], dtype=int)[lane]

    seg_l, seg_r = geo.segment_neighbours(np.arange(q_built + 1) * ds)
    rho = (1,) + tuple(present.sum(axis=0).tolist())
    bounds = np.concatenate(([0], np.cumsum(rho)))
    n_main = int(bounds[-1])
    lane_l = lane[:n_main].tolist()
    row_lanes = [lane_l[bounds[q]:bounds[q + 1]] for q in range(len(rho))]
    qa, ia, qb, ib, mode = _candidates(rho)
    keep = connect_mask(row_lanes, seg_l, seg_r, qa, ia, qb, ib, mode)
    alg = np.stack([bounds[qa[keep]] + ia[keep], bounds[qb[keep]] + ib[keep]], axis=1)
    modes = [_MODE_NAME[m] for m in mode[keep].tolist()]
    n_alg = len(alg)
    ext_next = np.full(len(lane), -1, dtype=int)
    if n_ext and len(lane) > n_main:
        # extension edges: each extension node from the same lane's node one row earlier
        table = np.full((row[-1] + 1, geo.n_lanes), -1, dtype=int)
        table[row, lane] = np.arange(len(lane))
        dst = np.arange(n_main, len(lane))
        src = table[row[dst] - 1, lane[dst]]
        ext = np.stack([src, dst], axis=1)
        edges_arr = np.concatenate([alg, ext])
        modes += [EXTENSION] * len(ext)
        ext_next[src] = np.arange(n_alg, len(edges_arr))
    else:
        edges_arr = alg.reshape(-1, 2)
    return Lattice(ds=float(ds), rows=q_built, rho=rho, row=row, lane=lane, x=x, y=y,
                   heading=heading, kappa=kappa, station=station, lane_id=lane_id, speed_limit=vlim,
                   edges=edges_arr, modes=tuple(modes), n_alg=n_alg, ext_next=ext_next)
