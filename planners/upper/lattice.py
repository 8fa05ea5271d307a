"""The state lattice of Sec. 3.1.1: rows of endpoints and Algorithm 1's connections.

Row q (q = 1..Q) holds one endpoint at the centre of every lane present at station q * ds_c
along the route's reference line; row 0 is the ego pose with the curvature of eq. (5).
Connections follow Algorithm 1 exactly as printed, between the same or adjacent lanes only,
and a lane change only where the lane metadata permits it over the whole stretch it spans.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.geometry import LaneGeometry

DIRECT, INDIRECT, FULL = "direct", "indirect", "full"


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


@dataclass(frozen=True)
class Lattice:
    """Endpoints (nodes) and connections (edges) of one planning cycle.

    Node k: row ``row[k]``, lane index ``lane[k]`` into RoadView.lanes, pose (x, y, heading,
    kappa), ``station``, ``lane_id`` and ``speed_limit``. Node 0 is the ego. ``edges`` is
    (E, 2) of node indices (from, to), to in a later row; ``modes`` says which Algorithm 1
    mode produced each edge.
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

    def pose(self, idx: np.ndarray) -> np.ndarray:
        return np.stack([self.x[idx], self.y[idx], self.heading[idx], self.kappa[idx]], axis=1)


def _segment_neighbours(g: LaneGeometry, stations: np.ndarray, side: str) -> np.ndarray:
    """For each stretch [stations[q], stations[q+1]]: the neighbour on ``side`` into which a
    change is permitted over the whole stretch, or -1 (no neighbour, it changes, or forbidden)."""
    v = g.view
    nb = v.left if side == "left" else v.right
    ok = (v.change_left if side == "left" else v.change_right).astype(bool) & (nb >= 0)
    st = v.station
    n = len(st)
    a, b = stations[:-1], stations[1:]
    i0 = np.clip(np.searchsorted(st, a, side="right") - 1, 0, n - 1)
    i1 = np.clip(np.searchsorted(st, b, side="left"), 0, n - 1)
    bad = np.concatenate(([0], np.cumsum(~ok)))
    changes = np.concatenate(([0], np.cumsum(nb[1:] != nb[:-1])))
    good = (bad[i1 + 1] - bad[i0] == 0) & (changes[i1] == changes[i0]) & (b <= st[-1]) & (a >= st[0] - 1e-9)
    return np.where(good, nb[i0], -1)


def build_lattice(geoms: tuple[LaneGeometry, ...], ego_lane: int, ego_kappa: float,
                  rows: int, ds: float) -> Lattice:
    """Rows of endpoints every ds along the reference line and Algorithm 1's connections."""
    if rows < 1:
        raise ValueError(f"build_lattice: rows must be >= 1, got {rows}")
    if not ds > 0:
        raise ValueError(f"build_lattice: ds must be > 0, got {ds}")
    if not 0 <= ego_lane < len(geoms):
        raise ValueError(f"build_lattice: ego_lane {ego_lane} out of range ({len(geoms)} lanes)")
    ego_view = geoms[ego_lane].view
    cols = {k: [] for k in ("row", "lane", "x", "y", "heading", "kappa", "station", "lane_id", "speed_limit")}

    def add(row, lane, x, y, h, k, st, lid, vlim):
        for key, val in zip(cols, (row, lane, x, y, h, k, st, lid, vlim)):
            cols[key].append(val)

    add(0, ego_lane, 0.0, 0.0, 0.0, ego_kappa, 0.0, ego_view.lane_id,
        float(np.interp(0.0, ego_view.station, ego_view.speed_limit)))
    row_lanes: list[list[int]] = [[ego_lane]]
    row_nodes: list[list[int]] = [[0]]
    for q in range(1, rows + 1):
        st = q * ds
        lanes_q = [i for i, g in enumerate(geoms) if g.view.station[0] <= st <= g.view.station[-1]]
        if not lanes_q:
            break
        nodes_q = []
        for i in lanes_q:
            v = geoms[i].view
            nodes_q.append(len(cols["row"]))
            add(q, i, float(np.interp(st, v.station, v.x)), float(np.interp(st, v.station, v.y)),
                float(np.interp(st, v.station, v.heading)), float(np.interp(st, v.station, v.kappa)),
                st, v.lane_id, float(np.interp(st, v.station, v.speed_limit)))
        row_lanes.append(lanes_q)
        row_nodes.append(nodes_q)
    q_built = len(row_lanes) - 1
    stations = np.arange(q_built + 1) * ds
    seg = {(i, side): _segment_neighbours(g, stations, side).tolist()
           for i, g in enumerate(geoms) for side in ("left", "right")}

    def may_change(la: int, lb: int, qa: int, qb: int) -> bool:
        """lb is adjacent to la and a change into it is permitted over rows qa..qb."""
        return (all(seg[(la, "left")][q] == lb for q in range(qa, qb))
                or all(seg[(la, "right")][q] == lb for q in range(qa, qb)))

    rho = tuple(len(r) for r in row_lanes)
    edges: list[tuple[int, int]] = []
    modes: list[str] = []
    for qa, qb, mode in algorithm1(rho):
        for na, la in zip(row_nodes[qa], row_lanes[qa]):
            for nb, lb in zip(row_nodes[qb], row_lanes[qb]):
                same = la == lb
                if mode == DIRECT and not same:
                    continue
                if mode == INDIRECT and same:
                    continue
                if not same and not may_change(la, lb, qa, qb):
                    continue
                edges.append((na, nb))
                modes.append(mode)
    arr = {k: np.asarray(v) for k, v in cols.items()}
    return Lattice(ds=float(ds), rows=q_built, rho=rho, row=arr["row"].astype(int),
                   lane=arr["lane"].astype(int), x=arr["x"].astype(float), y=arr["y"].astype(float),
                   heading=arr["heading"].astype(float), kappa=arr["kappa"].astype(float),
                   station=arr["station"].astype(float), lane_id=arr["lane_id"].astype(int),
                   speed_limit=arr["speed_limit"].astype(float),
                   edges=np.asarray(edges, dtype=int).reshape(-1, 2), modes=tuple(modes))
