"""Recorded obstacles as highway-env vehicles: each replays its trajectory, whatever the ego does.

A :class:`ReplayVehicle` sits in ``road.vehicles`` (so the ego's collision check, the metrics,
the junction rule and the rendering see it) and is moved to its recorded state at every
simulation step. Before its first and after its last recorded step it is absent: parked far
away, without a lane, not passed to the planner. Its prediction (:meth:`predict_map`) is its
own recording, interpolated onto the planner's horizon.
"""
from __future__ import annotations

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from hmpc_env.commonroad.scenario import Recorded
from hmpc_env.frames import map_to_sim
from hmpc_env.vehicles import QuickCollisionCheck

PARKED = 1e6  # where an absent obstacle waits [m]


class ReplayVehicle(QuickCollisionCheck, Vehicle):
    """One CommonRoad obstacle; the scenario's time step is ``start_step + time / dt``."""

    check_collisions = False  # with each other they overlap in recorded data; the ego checks against them

    def __init__(self, road, record: Recorded, dt: float, start_step: int):
        self.record, self.dt, self.start_step = record, dt, start_step
        self.LENGTH, self.WIDTH = record.length, record.width
        super().__init__(road, np.array([PARKED, PARKED]), 0.0, 0.0)
        self.time = 0.0
        self.present = False
        self._place()

    @property
    def static(self) -> bool:
        """A static obstacle of the file (parked, a construction site): it never moves."""
        return bool(self.record.static)

    @property
    def step_now(self) -> float:
        return self.start_step + self.time / self.dt

    def _last_step(self) -> float:
        return self.record.first + len(self.record.states) - 1

    def _place(self) -> None:
        k = self.step_now
        if self.record.static:
            self.present = True
        else:
            self.present = self.record.first - 1e-9 <= k <= self._last_step() + 1e-9
        if not self.present:
            self.position = np.array([PARKED + 10.0 * (self.record.ident % 1000), PARKED])
            self.speed, self.lane_index, self.lane = 0.0, None, None
            return
        x, y, h, v = self.record.at(np.array([k]))[0]
        sx, sy, sh = map_to_sim(x, y, h)
        self.position = np.array([float(sx), float(sy)])
        self.heading, self.speed = float(sh), float(v)
        if self.road is not None:
            self.lane_index = self.road.network.get_closest_lane_index(self.position, self.heading)
            self.lane = self.road.network.get_lane(self.lane_index)

    def act(self, action=None) -> None:
        pass

    def step(self, dt: float) -> None:
        self.time += dt
        self._place()

    def predict_map(self, times: np.ndarray) -> np.ndarray:
        """Map-frame (x, y, heading, v) at ``times`` from now: the recording; NaN where the
        vehicle is absent, before its recording and past its end, as in the simulation. Not
        extrapolated: a straight line at its last velocity drove recorded turners through the
        ego's way after the scenario had ended, and the plans that kept clear were infeasible."""
        out = self.record.at(self.step_now + np.asarray(times, float) / self.dt)
        ok = np.isfinite(out[:, 2])
        out[ok, 2] = np.unwrap(out[ok, 2])
        return out
