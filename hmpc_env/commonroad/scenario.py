"""A CommonRoad scenario file read once: the scenario, its planning problem, the lanelet
network as a :class:`LaneNetwork`, the route and goal, and the recorded obstacles.

Reads with ``XMLFileReader`` directly: ``commonroad.common.file_reader`` also imports the
protobuf reader, which fails with the protobuf 6 that Ray needs.
"""
from __future__ import annotations

import atexit
import functools
import warnings
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from hmpc_env.commonroad.errors import CommonRoadError
from hmpc_env.commonroad.network import to_network

PAPER_SPEED = 16.67  # the paper's speed bound, Sec. 4.1.3 [m/s]
KS_BODY = (4.508, 1.61)  # the solutions' vehicle, CommonRoad's BMW 320i: length, width [m]
# the tag a scenario is reported under, the first of its CommonRoad tags that names one
TAGS = (("highway", "highway"), ("interstate", "highway"), ("intersection", "intersection"),
        ("urban", "urban"), ("critical", "critical"))


@dataclass
class Recorded:
    """One obstacle of the scenario: its shape and its states from ``first`` on, one per time
    step (x, y, orientation, velocity of the shape's centre, map frame); static ones hold one."""

    ident: int
    length: float
    width: float
    first: int
    states: np.ndarray  # (n, 4)
    static: bool = False

    def at(self, steps: np.ndarray) -> np.ndarray:
        """States at (fractional) time steps, interpolated; NaN before ``first`` and after the
        last recorded step (the obstacle is absent then, in the simulation and in predictions)."""
        steps = np.asarray(steps, dtype=float)
        k = steps - self.first
        last = len(self.states) - 1
        if self.static or last == 0:
            out = np.repeat(self.states[:1], len(k), axis=0)
        else:
            grid = np.arange(len(self.states), dtype=float)
            heading = np.unwrap(self.states[:, 2])
            out = np.column_stack([np.interp(k, grid, self.states[:, 0]), np.interp(k, grid, self.states[:, 1]),
                                   np.interp(k, grid, heading), np.interp(k, grid, self.states[:, 3])])
        if not self.static:
            out[(k < -1e-9) | (k > last + 1e-9)] = np.nan
        return out



def _shape_box(shape) -> tuple[float, float, float, np.ndarray]:
    """(length, width, orientation offset, centre offset) of a CommonRoad shape's bounding box."""
    from commonroad.geometry.shape import Circle, Polygon, Rectangle

    if isinstance(shape, Rectangle):
        return float(shape.length), float(shape.width), float(shape.orientation), np.asarray(shape.center, float)
    if isinstance(shape, Circle):
        return 2.0 * float(shape.radius), 2.0 * float(shape.radius), 0.0, np.asarray(shape.center, float)
    if isinstance(shape, Polygon):
        v = np.asarray(shape.vertices, float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        return float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.0, 0.5 * (lo + hi)
    raise TypeError(type(shape).__name__)


def _state_row(state, offset: float, centre: np.ndarray) -> list[float]:
    h = float(getattr(state, "orientation", 0.0) or 0.0)
    c, s = np.cos(h), np.sin(h)
    x = float(state.position[0]) + c * centre[0] - s * centre[1]
    y = float(state.position[1]) + s * centre[0] + c * centre[1]
    return [x, y, h + offset, float(getattr(state, "velocity", 0.0) or 0.0)]


def recorded_obstacles(scenario, file: str | None = None) -> list[Recorded]:
    """The scenario's static and dynamic obstacles with trajectories (others are left out)."""
    out = []
    for obs in list(scenario.static_obstacles) + list(scenario.dynamic_obstacles):
        try:
            length, width, offset, centre = _shape_box(obs.obstacle_shape)
        except TypeError as err:
            raise CommonRoadError(f"shape {err} is not read", file=file, element=f"obstacle {obs.obstacle_id}") from None
        states = [obs.initial_state]
        prediction = getattr(obs, "prediction", None)
        trajectory = getattr(prediction, "trajectory", None)
        static = trajectory is None
        if trajectory is not None:
            states += [s for s in trajectory.state_list if s.time_step > obs.initial_state.time_step]
        rows = np.array([_state_row(s, offset, centre) for s in states])
        out.append(Recorded(int(obs.obstacle_id), length, width, int(obs.initial_state.time_step), rows, static))
    return out


@dataclass
class Problem:
    """What a closed loop needs of one scenario file and one of its planning problems."""

    path: Path
    scenario: Any  # commonroad's Scenario
    problems: Any  # PlanningProblemSet
    problem: Any  # the PlanningProblem driven, None when the file has none
    unusable: str | None  # why the file has no planning problem with a start on the road
    tag: str

    @property
    def name(self) -> str:
        return str(self.scenario.scenario_id)

    @property
    def dt(self) -> float:
        return float(self.scenario.dt)

    def goal_steps(self) -> tuple[int, int]:
        """The time-step interval of the goal (the union over its states)."""
        lo, hi = [], []
        for st in self.problem.goal.state_list:
            ts = getattr(st, "time_step", None)
            if ts is not None:
                lo.append(int(ts.start))
                hi.append(int(ts.end))
        return (min(lo), max(hi)) if lo else (0, 0)

    def auto_speed_bound(self) -> float:
        """The paper's 16.67 m/s (Sec. 4.1.3), raised to 1.2 times the start speed and 1.1 times the
        goal's least speed where those are above it (highway starts are at 17-28 m/s), at most 45."""
        v0 = float(self.problem.initial_state.velocity)
        goal = self.goal_speed()
        return float(min(max(PAPER_SPEED, 1.2 * v0, 1.1 * goal[0] if goal else 0.0), 45.0))

    def goal_speed(self) -> tuple[float, float] | None:
        for st in self.problem.goal.state_list:
            v = getattr(st, "velocity", None)
            if v is not None:
                return float(v.start), float(v.end)
        return None

    def in_goal_position(self, points: np.ndarray) -> np.ndarray:
        """Which map points (n, 2) lie in the goal's position region (all False without one)."""
        shapes = [st.position for st in self.problem.goal.state_list if getattr(st, "position", None) is not None]
        return np.array([any(sh.contains_point(np.asarray(p, float)) for sh in shapes) for p in points], dtype=bool)

    def has_goal_position(self) -> bool:
        return any(getattr(st, "position", None) is not None for st in self.problem.goal.state_list)

    def network(self, default_speed: float, extend: float = 0.0):
        return _network(str(self.path), default_speed, extend)

    def route(self) -> list[int]:
        """The lanelet ids of a route from the start to the goal (``RoutePlanner``; a survival
        route along successors when the goal has no position), the fewest lane changes first."""
        from commonroad_route_planner.route_planner import RoutePlanner

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                planner = RoutePlanner(self.scenario.lanelet_network, self.problem, scenario=self.scenario)
                routes = planner.plan_routes()
        except ValueError as err:
            raise CommonRoadError(f"no route: {err}", file=self.path.name,
                                  element=f"planningProblem {self.problem.planning_problem_id}") from None
        ln = self.scenario.lanelet_network

        def changes(ids):
            return sum(1 for a, b in pairwise(ids) if b not in ln.find_lanelet_by_id(a).successor)

        def length(ids):
            return sum(float(ln.find_lanelet_by_id(i).distance[-1]) for i in ids)

        best = min((r.lanelet_ids for r in routes), key=lambda ids: (changes(ids), -length(ids) if
                                                                       not self.has_goal_position() else length(ids)))
        return list(best)

    def route_ahead(self, ids: list[int]) -> float:
        """A lower bound of the distance from the start to the end of route ``ids`` along it:
        the lanelets left along a successor, from the start's station on, and the last one (a
        lanelet left by a lane change counts nothing)."""
        ln = self.scenario.lanelet_network
        p = np.asarray(self.problem.initial_state.position, float)
        total = 0.0
        for k, lid in enumerate(ids):
            lan = ln.find_lanelet_by_id(lid)
            if k + 1 < len(ids) and ids[k + 1] not in lan.successor:
                continue
            start = 0.0
            if k == 0:
                v = np.asarray(lan.center_vertices, float)
                start = float(lan.distance[int(np.argmin(np.hypot(*(v - p).T)))])
            total += float(lan.distance[-1]) - start
        return total

    def successors_beyond(self, lanelet_id: int, length: float) -> list[int]:
        """Lanelets after ``lanelet_id`` along successors for ``length`` metres, at each split the
        one that turns least (the way on past a goal)."""
        ln = self.scenario.lanelet_network
        out, cur, run = [], ln.find_lanelet_by_id(lanelet_id), 0.0
        def turn(here, lid: int) -> float:  # heading change from ``here``'s end into lanelet lid
            v = np.asarray(ln.find_lanelet_by_id(lid).center_vertices, float)
            a, b = np.diff(here.center_vertices[-2:], axis=0)[0], v[min(2, len(v) - 1)] - v[0]
            return abs(float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))

        while run < length and cur.successor:
            nxt = min(cur.successor, key=functools.partial(turn, cur))
            if nxt in out or nxt == lanelet_id:
                break
            out.append(nxt)
            cur = ln.find_lanelet_by_id(nxt)
            run += float(cur.distance[-1])
        return out

    def obstacles(self) -> list[Recorded]:
        return _obstacles(str(self.path))

    def off_road(self, x: float, y: float, heading: float, length: float, width: float) -> bool:
        """Whether a body (centre, heading, size) touches the road boundary as the drivability
        checker builds it (``valid_solution``'s boundary check: the lanelet network's outline
        triangulated); any lanelet is road there, whatever its direction or marks."""
        from commonroad_dc import pycrcc

        boundary = _boundary(str(self.path))
        if boundary is None:  # the checker cannot build it either (its check then fails as a reason)
            return False
        return bool(boundary.collide(pycrcc.RectOBB(0.5 * length, 0.5 * width, heading, x, y)))


def _tag(scenario) -> str:
    tags = {str(getattr(t, "value", t)) for t in (scenario.tags or ())}
    return next((name for key, name in TAGS if key in tags), "other")


def _read(path: str):
    """The (scenario, planning problem set) of a file, parsed once per file: the cache is keyed by
    the resolved path, not by how the path is spelled (``load`` and the :class:`Problem` it returns
    read a relative path under one key)."""
    p = Path(path)
    return _parse(str(p.resolve()) if p.exists() else path)


@functools.lru_cache(maxsize=8)
def _parse(path: str):
    from commonroad.common.reader.file_reader_xml import XMLFileReader

    p = Path(path)
    if not p.is_file():
        raise CommonRoadError("no such file", file=path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return XMLFileReader(str(p)).open()
    except Exception as err:  # noqa: BLE001 - lxml, KeyError, AttributeError ...: the reader's failures all mean "not CommonRoad"
        raise CommonRoadError(f"not a CommonRoad scenario file ({type(err).__name__}: {err})", file=p.name,
                              element="commonRoad") from None


@functools.lru_cache(maxsize=8)
def _network(path: str, default_speed: float, extend: float = 0.0):
    scenario, _ = _read(path)
    return to_network(scenario.lanelet_network, default_speed=default_speed,
                      country=scenario.scenario_id.country_id, file=Path(path).name, extend=extend)


@functools.lru_cache(maxsize=8)
def _boundary(path: str):
    atexit.register(_boundary.cache_clear)  # free the checker's objects before the interpreter goes
    from commonroad_dc.boundary import construction

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return construction.construct(_read(path)[0], ["section_triangles", "triangulation"])["triangulation"]
    except TypeError:  # Triangle finds nothing to triangulate: the road fills its convex hull
        return None


@functools.lru_cache(maxsize=8)
def _obstacles(path: str) -> list[Recorded]:
    return recorded_obstacles(_read(path)[0], Path(path).name)


def load(path: str | Path, planning_problem: int = 0) -> Problem:
    """Read a scenario file; ``planning_problem`` is an id (0: the first). A file without a
    usable planning problem loads with ``unusable`` saying why (a run reports it, not counts it);
    a file that is not CommonRoad, names a lanelet that does not exist or holds a planning
    problem without an initial state raises :class:`CommonRoadError`."""
    path = Path(path)
    scenario, problems = _read(str(path))
    from hmpc_env.commonroad.network import check_references

    check_references(scenario.lanelet_network, path.name)
    pps = problems.planning_problem_dict
    tag = _tag(scenario)
    if not pps:
        return Problem(path, scenario, problems, None, "no planning problem", tag)
    if planning_problem and planning_problem not in pps:
        raise CommonRoadError(f"no planning problem {planning_problem}; the file has {sorted(pps)}", file=path.name,
                              element="planningProblem")
    pp = pps[planning_problem] if planning_problem else pps[min(pps)]
    element = f"planningProblem {pp.planning_problem_id}"
    init = pp.initial_state
    if init is None or getattr(init, "position", None) is None:
        raise CommonRoadError("the planning problem has no initial state", file=path.name, element=element)
    if not pp.goal.state_list:
        return Problem(path, scenario, problems, pp, "the planning problem has no goal", tag)
    if not scenario.lanelet_network.find_lanelet_by_position([np.asarray(init.position, float)])[0]:
        return Problem(path, scenario, problems, pp, "the start is on no lanelet", tag)
    out = Problem(path, scenario, problems, pp, None, tag)
    x, y = (float(v) for v in init.position)
    if out.off_road(x, y, float(init.orientation), *KS_BODY):
        out.unusable = "the start touches the road boundary (no solution can pass the checker)"
    return out
