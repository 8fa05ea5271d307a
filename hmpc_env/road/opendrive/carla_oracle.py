"""Compare a loaded map with CARLA's reading of the same file (``pip install carla==0.9.16``).

``carla.Map(name, xodr_text)`` builds CARLA's road model with no server. CARLA's frame is
left-handed (its y is OpenDRIVE's -y). Used by the tests and the load benchmark.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmpc_env.frames import mirror
from hmpc_env.road.opendrive.lanes import mark_at, mark_owner
from hmpc_env.road.opendrive.map import OpenDriveMap, load_xodr

_FLAGS = {"NONE": (False, False), "Left": (True, False), "Right": (False, True), "Both": (True, True)}


@dataclass(frozen=True)
class CarlaComparison:
    waypoints: int
    centre_p99_m: float
    centre_max_m: float
    width_max_m: float
    change_mismatches_standard: int  # with lane_change_rule="standard" (CARLA's reading)
    change_mismatches_attributed: int  # default reading, where the marks carry laneChange
    change_compared_attributed: int
    topology: set  # CARLA's driving-lane successor pairs, ((road, section, lane), (...))


def _attributed(m: OpenDriveMap, road: str, lane: int, s: float) -> bool:
    """Do both border marks of the lane at s carry a laneChange attribute (or not exist)?"""
    r = m.road(road)
    k = int(r.lanes.section_index(s))
    sec = r.lanes.sections[k]
    for upward in (True, False):
        mark = mark_at(sec.lanes.get(mark_owner(lane, upward)), s - sec.s0)
        if mark is not None and mark.lane_change is None:
            return False
    return True


def compare_with_carla(path: str | Path, spacing: float = 1.0) -> CarlaComparison:
    import carla

    text = Path(path).read_text()
    cmap = carla.Map(Path(path).stem, text)
    wps = cmap.generate_waypoints(spacing)
    standard = load_xodr(path, lane_change_rule="standard")
    default = load_xodr(path)
    rows = [(str(w.road_id), w.lane_id, w.s, w.transform.location.x, mirror(w.transform.location.y), w.lane_width,
             _FLAGS[str(w.lane_change)]) for w in wps]
    err = np.empty(len(rows))
    werr = np.empty(len(rows))
    groups: dict = {}
    for i, row in enumerate(rows):
        groups.setdefault(row[:2], []).append(i)
    for (road, lane), idx in groups.items():
        idx = np.array(idx)
        s = np.array([rows[i][2] for i in idx])
        x, y = standard.lane_position(road, lane, s)
        err[idx] = np.hypot(x - [rows[i][3] for i in idx], y - [rows[i][4] for i in idx])
        werr[idx] = np.abs(standard.lane_width(road, lane, s) - [rows[i][5] for i in idx])
    bad_std = sum(standard.lane_change(r, ln, s) != f for r, ln, s, *_, f in rows)
    attributed = [row for row in rows if _attributed(default, row[0], row[1], row[2])]
    bad_attr = sum(default.lane_change(r, ln, s) != f for r, ln, s, *_, f in attributed)
    topo = {((str(a.road_id), a.section_id, a.lane_id), (str(b.road_id), b.section_id, b.lane_id))
            for a, b in cmap.get_topology()}
    topo = {(a, b) for a, b in topo if a != b}  # CARLA lists a dead end as a lane to itself
    return CarlaComparison(len(rows), float(np.percentile(err, 99)) if len(rows) else 0.0,
                           float(err.max(initial=0.0)), float(werr.max(initial=0.0)), bad_std, bad_attr,
                           len(attributed), topo)


def driving_successor_pairs(m: OpenDriveMap) -> set:
    """Our driving-lane successor pairs in the form of :attr:`CarlaComparison.topology`."""
    def driving(ref):
        return m.road(ref.road).lanes.sections[ref.section].lanes[ref.lane].type == "driving"

    return {((a.road, a.section, a.lane), (b.road, b.section, b.lane))
            for a, succ in m.graph.successors.items() if driving(a) for b in succ if driving(b)}
