"""Anticipation: per-node bounds on the speed v and the travelled distance s of the MPCC.

The paper bounds the lateral acceleration at every node, (17e), but only inside the 5 s
horizon and only as the ego turns: a human who holds the throttle can carry a speed into a
turn that (17e) then cannot absorb. These bounds extend (17c) (the box on v and s) with what
the road ahead implies, so the human's throttle is overridden before the turn, not in it:

* a **speed envelope** v <= V(s): V is sqrt(lat_max / |kappa(s)|) of the curvature ahead
  (kappa = dPhi/ds averaged over a window, of the route lane's heading when the caller passes it,
  else of the reference path's) and sqrt(2 a d) to a stop station d ahead, each reached from
  behind at the comfortable deceleration a (a backward pass, V(s) = min(V_c(s),
  sqrt(V(s + ds)^2 + 2 a ds)));
  and, behind a **lead vehicle** on the path (:func:`lead_on_path`), sqrt(v_l^2 + 2 a (d - s)):
  the ego reaches the lead's speed v_l before the distance d where its front would enter the
  lead's ellipse of eq. (15) (extends (15)-(16), whose ellipse a speed-seeking plan otherwise
  runs into and is rejected for its slack; a human's throttle is overridden before the gap closes);
  and in a **goal region** (``Goal``, a CommonRoad goal) its v_max;
* a **stop** s_k <= stop (a stop line the ego yields at, Sec. 3.1.4), and s_k <= the goal
  region's end while its time window is not yet open (the ego waits in it);
* a **clearance** s_k >= S_k (a committed conflict area): the ego keeps moving until its
  centroid has left the area, whatever the human does, but never into a vehicle standing in
  its way (``Limits.blocker``).

The bounds are box bounds of the nodes' states (free in the QP), taken at the warm start's
distances and checked again on the solution (:func:`envelope_violation`). Each bound is
relaxed where the ego cannot meet it from z_0 at full braking, so the problem stays feasible.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planners.types import Conflict, Goal, ObstacleTrack, ReferencePath, VehicleParams, bounded, check_bounds


@dataclass(frozen=True)
class EnvelopeConfig:
    """How the bounds are built; every field documented with what it extends."""

    enabled: bool = True  # speed envelope on v (extends (17c) with (17e) ahead)
    decel: float = bounded(2.0, gt=0.0, lt=np.inf)  # comfortable deceleration towards a slower part of the envelope [m/s^2]
    lat_fraction: float = bounded(1.0, gt=0.0, max=1.0)  # share of lat_max of (17e) the envelope plans with
    v_floor: float = bounded(1.0, min=0.0, lt=np.inf)  # the envelope never goes below this (a kink in a path must not stop the car) [m/s]
    relax_decel: float = bounded(6.0, gt=0.0, max=7.0)  # bounds the ego cannot meet from z_0 move back to braking at this rate [m/s^2]
    lookahead_margin: float = bounded(2.0, min=0.0, lt=np.inf)  # the envelope at node k is its minimum over [s_k, s_k + margin] [m]
    ds: float = bounded(0.5, gt=0.0, lt=np.inf)  # grid of the backward pass [m]
    # kappa is the heading change over this window: the exact curvature on a sustained turn, a
    # lane change's S (which the MPCC flattens within its lane) counts far less than its peak [m]
    curvature_window: float = bounded(25.0, gt=0.0, lt=np.inf)
    road_window: float = bounded(8.0, gt=0.0, lt=np.inf)  # the same over the road's heading (Limits.road_heading) [m]
    clear_speed: float = bounded(1.5, gt=0.0, lt=np.inf)  # a committed ego keeps at least this speed in the conflict area [m/s]
    clear_accel: float = bounded(1.0, gt=0.0, lt=np.inf)  # ... reached at this acceleration [m/s^2]
    goal_margin: float = bounded(1.0, min=0.0, lt=np.inf)  # a goal region's end the waiting ego keeps off [m]
    blocker_gap: float = bounded(0.5, min=0.0, lt=np.inf)  # the clearance floor ends this far before a vehicle in the way [m]
    # a floor on s keeps a recorded follower's front follower_gap behind the ego's rear where the ego can
    follower_floor: bool = True
    follower_gap: float = bounded(1.0, min=0.0, lt=np.inf)  # [m]
    tol: float = bounded(0.3, gt=0.0, lt=np.inf)  # a solution above the envelope at its own s by more than this is solved again [m/s]

    def __post_init__(self) -> None:
        if isinstance(self.relax_decel, (int, float)) and self.relax_decel > 7.0:
            raise ValueError(f"EnvelopeConfig.relax_decel must be <= 7 m/s^2 (the ego's braking), got {self.relax_decel!r}")
        check_bounds(self)  # every other range, as bounded() declares it


@dataclass(frozen=True)
class Limits:
    """What the road asks of the plan beyond the path: a stop and a committed conflict area."""

    stop: float | None = None  # the centroid stays before this distance [m]
    conflict: Conflict | None = None  # a committed conflict area: keep moving through it
    # (station, heading) of the route's lane ahead: the envelope's curvature comes from the road
    # when given (a lane change in the reference path is not a turn), else from the path
    road_heading: tuple[np.ndarray, np.ndarray] | None = None
    goal: Goal | None = None  # a goal region on the route: wait in it for its window, keep its speed
    # (d, v_l) per predicted node of the nearest vehicle ahead on the path: the path distance
    # where the ego's front would meet its ellipse, and its speed along the path (lead_on_path)
    lead: tuple[np.ndarray, np.ndarray] | None = None
    # per node 1..m, the distance along the path at which the ego, its centroid on the path,
    # would first take eq. (16)'s ellipse of a vehicle in the way (fallback.blocked_distance; inf:
    # none): the clearance floor stops short of it. Set by the MPCC while a conflict area binds
    blocker: np.ndarray | None = None
    # per node 0..m, the distance along the path that keeps a recorded follower behind the ego
    # (follower_floor; -inf: none there). Set by the MPCC
    follower: np.ndarray | None = None

    def must_clear(self, v0: float, decel: float) -> float | None:
        """The distance the centroid must pass, once the ego's front is in the committed area or
        it can no longer stop before it at ``decel`` (before that, the human may still stop)."""
        c = self.conflict
        if c is None or not c.committed or c.exit <= 0.0:
            return None
        return c.exit if c.enter <= v0 * v0 / (2.0 * decel) + 0.5 else None


def speed_envelope(path: ReferencePath, vehicle: VehicleParams, cfg: EnvelopeConfig, stop: float | None,
                   reach: float, road_heading: tuple[np.ndarray, np.ndarray] | None = None,
                   lead: tuple[np.ndarray, np.ndarray] | None = None, goal: Goal | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(s, V(s)) on [0, reach] (see the module docstring)."""
    s = np.arange(0.0, max(reach, cfg.ds) + cfg.ds, cfg.ds)
    if road_heading is not None:
        station, heading = (np.asarray(a, dtype=float) for a in road_heading)
        lo_end = float(station[0])
        window = cfg.road_window

        def phi(q: np.ndarray) -> np.ndarray:
            heading_q: np.ndarray = np.interp(q, station, heading)
            return heading_q
    else:
        lo_end = float(path.breaks[0])
        window = cfg.curvature_window

        def phi(q: np.ndarray) -> np.ndarray:  # the path's heading, held beyond its end (no extrapolated turn)
            heading_q: np.ndarray = path.evaluate(np.minimum(q, path.breaks[-1]))[2]
            return heading_q
    half = 0.5 * window
    lo = np.maximum(s - half, lo_end)
    kappa = np.abs(phi(s + half) - phi(lo)) / (s + half - lo)
    v = np.sqrt(cfg.lat_fraction * vehicle.lat_max / np.maximum(kappa, 1e-6))
    v = np.clip(v, cfg.v_floor, vehicle.speed_max)
    if stop is not None:
        v = np.minimum(v, np.sqrt(2.0 * cfg.decel * np.maximum(stop - s, 0.0)))
    if goal is not None and np.isfinite(goal.v_max):  # the goal's speed from where its region begins
        v = np.where(s >= goal.start, np.minimum(v, goal.v_max), v)
    if lead is not None:  # each predicted node of the lead: at its speed from where its ellipse begins
        d, v_l = (np.asarray(a, dtype=float) for a in lead)
        cap = np.sqrt(v_l[None, :] ** 2 + 2.0 * cfg.decel * np.maximum(d[None, :] - s[:, None], 0.0)).min(axis=1)
        v = np.minimum(v, np.maximum(cap, 0.0))
    # backward pass: V(s_i) = min over j >= i of sqrt(v_j^2 + 2 a (s_j - s_i))
    a2 = 2.0 * cfg.decel
    v2 = np.minimum.accumulate((v**2 + a2 * s)[::-1])[::-1] - a2 * s
    return s, np.sqrt(np.maximum(v2, 0.0))


def lead_on_path(path: ReferencePath, obstacles: Sequence[ObstacleTrack], vehicle: VehicleParams,
                 semi_axis: Callable[[ObstacleTrack], np.ndarray], ds: float = 1.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The nearest vehicle ahead on the path (its centre within half the two widths of the path
    and heading within 45 deg of it, now), as (d, v_l) per predicted node: d the path distance
    at which the ego's front reaches the rear of the lead's ellipse (``semi_axis``: eq. (15)'s a
    per node), v_l its speed along the path; None when there is none. A follower is never one."""
    s = np.arange(0.0, path.length + ds, ds)
    px, py, phi = path.evaluate(s)[:3]
    best = None
    for ob in obstacles:
        if ob.follower:
            continue
        st = np.asarray(ob.states, dtype=float)
        near = 0.5 * (vehicle.width + ob.width)
        k0 = int(np.argmin(np.hypot(st[0, 0] - px, st[0, 1] - py)))  # now first: most vehicles are no lead
        if not (math.hypot(st[0, 0] - px[k0], st[0, 1] - py[k0]) < near and math.cos(st[0, 2] - phi[k0]) > 0.7
                and 0 < k0 < len(s) - 1):
            continue
        dist = np.hypot(st[:, 0, None] - px[None, :], st[:, 1, None] - py[None, :])  # (nodes, path samples)
        k = np.argmin(dist, axis=1)
        on = dist[np.arange(len(k)), k] < near
        align = np.cos(st[:, 2] - phi[k])
        d = s[k] - semi_axis(ob) - vehicle.front_overhang
        d = np.where(on, d, np.inf)  # a node off the path (the lead turned away) asks nothing
        if best is None or d[0] < best[0][0]:
            best = (d, np.maximum(st[:, 3] * align, 0.0))
    return best


def follower_floor(path: ReferencePath, followers: Sequence[ObstacleTrack], vehicle: VehicleParams, gap: float,
                   ds: float = 0.5) -> np.ndarray | None:
    """Per predicted node, the least distance along the path for the ego's centroid that keeps the
    front of each follower whose prediction is exact (a recording, which does not react)
    ``gap`` behind the ego's rear: the follower's centre projected on the path (behind the path's
    start, its distance to the start), its half length, the ego's rear overhang and ``gap``, for the
    followers on the path now (one beside it, which the path merges in front of, asks nothing: the
    ego may as well merge behind it). -inf at a node where none is within half the two widths of
    the path; None without one."""
    recorded = [ob for ob in followers if ob.follower and ob.exact]
    if not recorded:
        return None
    s = np.arange(float(path.breaks[0]), path.length + ds, ds)
    px, py, phi = path.evaluate(s)[:3]
    out = None
    for ob in recorded:
        st = np.asarray(ob.states, dtype=float)
        k = np.argmin((st[:, 0, None] - px[None, :]) ** 2 + (st[:, 1, None] - py[None, :]) ** 2, axis=1)
        dx, dy = st[:, 0] - px[k], st[:, 1] - py[k]
        along = dx * np.cos(phi[k]) + dy * np.sin(phi[k])
        across = -dx * np.sin(phi[k]) + dy * np.cos(phi[k])
        # behind the path's start (in a turn, off its first heading by d^2 kappa / 2) the distance to the
        # start: the adapter flagged the vehicle a follower on the ego's lane
        behind = (k == 0) & (along < 0.0)
        along = np.where(behind, -np.hypot(dx, dy), along)
        d = s[k] + along + 0.5 * ob.length + vehicle.rear_overhang + gap
        on = behind | (np.abs(across) < 0.5 * (vehicle.width + ob.width))
        d = np.where(on & np.isfinite(d), d, -np.inf)
        if not np.isfinite(d[0]):  # beside the path now: it will not drive into the ego from behind
            continue
        out = d if out is None else np.maximum(out, d)
    return out


def _window_min(grid: np.ndarray, values: np.ndarray, lo: np.ndarray, width: float) -> np.ndarray:
    """min of values over [lo, lo + width] on a uniform grid, per entry of lo."""
    ds = grid[1] - grid[0]
    i0 = np.clip(np.floor(lo / ds).astype(int), 0, len(grid) - 1)
    n = int(np.ceil(width / ds)) + 1
    idx = np.clip(i0[:, None] + np.arange(n)[None, :], 0, len(grid) - 1)
    out: np.ndarray = values[idx].min(axis=1)
    return out


def state_bounds(path: ReferencePath, vehicle: VehicleParams, cfg: EnvelopeConfig, limits: Limits,
                 times: np.ndarray, v0: float, s_guess: np.ndarray, safe_stop: bool = False
                 ) -> dict[str, np.ndarray]:
    """Per-node bounds (nodes 0..m) on v and s: ``v_hi``, ``s_lo``, ``s_hi``.

    ``safe_stop``: the bounds of the safe-stop level (no clearance bound: stopping is the aim).
    """
    m1 = len(times)
    v_hi = np.full(m1, vehicle.speed_max)
    s_lo = np.zeros(m1)
    s_hi = np.full(m1, np.inf)
    t = np.asarray(times, dtype=float)
    relax_v = np.maximum(v0 - cfg.relax_decel * t, 0.0)  # full braking from z_0
    # the distance covered braking at relax_decel: nothing can stop sooner than this
    t_stop = v0 / cfg.relax_decel
    tt = np.minimum(t, t_stop)
    relax_s = v0 * tt - 0.5 * cfg.relax_decel * tt**2
    if cfg.enabled:
        # far enough that whatever lies beyond can be met braking at decel from full speed
        reach = float(np.max(s_guess)) + cfg.lookahead_margin + vehicle.speed_max**2 / (2.0 * cfg.decel)
        grid, env = speed_envelope(path, vehicle, cfg, limits.stop, reach, limits.road_heading, limits.lead, limits.goal)
        v_hi = np.minimum(v_hi, np.maximum(_window_min(grid, env, np.maximum(s_guess, 0.0), cfg.lookahead_margin), relax_v))
    if limits.stop is not None:
        s_hi = np.maximum(np.full(m1, limits.stop), relax_s + 0.05)
    clear = limits.must_clear(v0, cfg.decel)
    if clear is not None and not safe_stop:
        # the progress of a profile that reaches clear_speed at clear_accel (or brakes to it from
        # above): a speed floor from the first node on, re-based on the measured speed each cycle
        v_min = min(cfg.clear_speed, float(v_hi[1:].min()) * 0.9)
        if v0 < v_min:
            ta = np.minimum(t, (v_min - v0) / cfg.clear_accel)
            prog = v0 * ta + 0.5 * cfg.clear_accel * ta**2 + v_min * (t - ta)
        else:
            tb = np.minimum(t, (v0 - v_min) / cfg.relax_decel)
            prog = v0 * tb - 0.5 * cfg.relax_decel * tb**2 + v_min * (t - tb)
        s_lo = np.clip(prog - 0.05 * t, 0.0, clear)
        if limits.blocker is not None:
            # never into what stands in the way: a car that turned in beside the ego's turn and
            # waits for it (grid, drift human, stress seed 53008: every solve needed slack to keep
            # the floor, and the shifted plan served, at rest, for 283 cycles)
            s_lo[1:] = np.minimum(s_lo[1:], np.maximum(limits.blocker - cfg.blocker_gap, 0.0))
    if limits.follower is not None:
        # keep ahead of a recorded follower, which does not react, as far as the ego can: up to the
        # progress of full acceleration within v_hi, and short of a stop and what stands in the way
        # (USA_US101-4: the ego paced its goal window at 2 m/s and its follower, recorded behind the
        # original driver at 3, drove into it). The safe stop too: stopping in front of a recording
        # is none (USA_US101-23, aggressive human: it braked between a recorded car that cut in and
        # the follower, which ran into it)
        s_lo[1:] = np.maximum(s_lo[1:], np.minimum(limits.follower[1:], _floor_room(vehicle, times, v0, v_hi, s_hi, limits)))
    goal = limits.goal
    if goal is not None and goal.opens > 0.0:  # in the goal region before its window opens: wait there
        # (but not in front of a recorded follower: the floors come first, and a wait that a floor
        # later passes would brake the ego there first; an ego an aggressive human had brought early
        # to USA_US101-23's goal braked to wait there and was rear-ended)
        early = t < goal.opens
        wait = np.maximum(goal.end - cfg.goal_margin, relax_s + 0.05)
        if np.all(s_lo[early] + 0.05 <= wait[early]):  # a floor past the region at any node: no wait at all
            s_hi = np.where(early, np.minimum(s_hi, wait), s_hi)
    s_lo[0] = 0.0
    v_hi[0] = np.inf
    s_hi[0] = np.inf
    return {"v_hi": v_hi, "s_lo": s_lo, "s_hi": s_hi}


def _floor_room(vehicle: VehicleParams, times: np.ndarray, v0: float, v_hi: np.ndarray, s_hi: np.ndarray,
                limits: Limits, margin: float = 0.05) -> np.ndarray:
    """Per node 1..m, how far a floor on s may reach: the progress at full acceleration from v0 within
    v_hi, less ``margin`` per second, and ``margin`` short of s_hi and of limits.blocker and of the lead's
    meeting distance."""
    t = np.asarray(times, dtype=float)
    v, prog = v0, [0.0]
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        nxt = min(v + vehicle.accel_max * dt, float(v_hi[k]), vehicle.speed_max)
        prog.append(prog[-1] + 0.5 * (v + nxt) * dt)
        v = nxt
    room = np.asarray(prog)[1:] - margin * (1.0 + t[1:])
    room = np.minimum(room, s_hi[1:] - margin)
    if limits.blocker is not None:
        room = np.minimum(room, limits.blocker - margin)
    if limits.lead is not None:
        room = np.minimum(room, np.asarray(limits.lead[0], dtype=float)[1:] - margin)
    return np.maximum(room, 0.0)


def envelope_violation(path: ReferencePath, vehicle: VehicleParams, cfg: EnvelopeConfig, limits: Limits,
                       z: np.ndarray, v0: float, times: np.ndarray) -> float:
    """How far the plan's speeds exceed the envelope at the plan's own distances [m/s]
    (0 when the envelope is off); the bounds were taken at the guess's distances."""
    if not cfg.enabled:
        return 0.0
    b = state_bounds(path, vehicle, cfg, limits, times, v0, z[:, 5])
    return float(np.max(z[1:, 2] - b["v_hi"][1:], initial=0.0))
