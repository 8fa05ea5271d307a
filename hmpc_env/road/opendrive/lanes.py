"""Lanes of an OpenDRIVE road: offsets, sections, widths, types, marks and speeds.

Lane ids follow OpenDRIVE: positive ids lie left of the reference line, negative ids right,
0 is the centre lane (marks only). Section-level records (widths, marks, lane speeds) are
indexed by ``ds``, the distance from the section start; road-level ones by road s.
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

MPS_PER_UNIT = {"m/s": 1.0, "km/h": 1.0 / 3.6, "kmh": 1.0 / 3.6, "mph": 0.44704}

# mark types no lane change may cross when read from the paint
_UNCROSSABLE = {"solid", "curb", "grass", "edge", "barrier"}


@dataclass(frozen=True, eq=False)
class Cubic:
    """Piecewise cubic a + b ds + c ds^2 + d ds^3, each piece from its start to the next."""

    starts: np.ndarray  # (n,) sorted
    coef: np.ndarray  # (n, 4): a, b, c, d

    @classmethod
    def zero(cls) -> Cubic:
        return cls(np.zeros(1), np.zeros((1, 4)))

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.starts) - 1)
        ds = s - self.starts[i]
        a, b, c, d = np.moveaxis(self.coef[i], -1, 0)
        return a + ds * (b + ds * (c + ds * d))

    def at(self, s: float) -> float:
        """Scalar evaluation in plain Python (cheaper than numpy for one point)."""
        i = max(bisect_right(self.starts.tolist(), s) - 1, 0)
        ds = s - float(self.starts[i])
        a, b, c, d = self.coef[i].tolist()
        return a + ds * (b + ds * (c + ds * d))


@dataclass(frozen=True)
class RoadMark:
    """A ``<roadMark>``: its ``s`` is the sOffset from the section start."""

    s: float
    type: str  # normalised: lower case, words separated by one space ("solid broken")
    lane_change: str | None  # "increase" | "decrease" | "both" | "none", None when absent


@dataclass(frozen=True, eq=False)
class Lane:
    id: int
    type: str
    width: Cubic  # over ds
    marks: tuple[RoadMark, ...] = ()
    speeds: tuple[tuple[float, float], ...] = ()  # (sOffset, m/s)
    predecessor: int | None = None  # lane-link ids along the reference line's s
    successor: int | None = None
    line: int | None = None


@dataclass(frozen=True, eq=False)
class LaneSection:
    s0: float
    s1: float
    lanes: dict[int, Lane]  # includes the centre lane 0
    line: int | None = None

    @property
    def ids(self) -> list[int]:
        """Lane ids other than the centre, ascending."""
        return sorted(i for i in self.lanes if i != 0)


@dataclass(frozen=True, eq=False)
class LaneModel:
    """Lateral layout of one road: lane offset and sections."""

    offset: Cubic  # laneOffset over road s
    sections: tuple[LaneSection, ...]
    _starts: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_starts", np.array([sec.s0 for sec in self.sections]))

    def section_index(self, s) -> np.ndarray:
        """Index of the section holding road s (the later one at a boundary)."""
        return np.clip(np.searchsorted(self._starts, np.asarray(s, dtype=float), side="right") - 1,
                       0, len(self.sections) - 1)

    def centre_t(self, section: int, lane_id: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lateral offset of the lane centre from the reference line, lane width) at road s."""
        sec = self.sections[section]
        ds = s - sec.s0
        side = 1 if lane_id > 0 else -1
        inner = np.zeros_like(ds)
        for k in range(1, abs(lane_id)):
            lane = sec.lanes.get(side * k)
            if lane is not None:
                inner = inner + lane.width(ds)
        width = sec.lanes[lane_id].width(ds)
        return self.offset(s) + side * (inner + 0.5 * width), width


    def layout(self, section: int, s: float) -> dict[int, tuple[float, float]]:
        """Every lane's (centre offset, width) at one road s of a section, in one pass."""
        sec = self.sections[section]
        ds = s - sec.s0
        base = self.offset.at(s)
        out = {}
        for side in (1, -1):
            edge = 0.0
            for k in range(1, max((abs(i) for i in sec.lanes if i * side > 0), default=0) + 1):
                lane = sec.lanes.get(side * k)
                if lane is None:
                    continue
                w = lane.width.at(ds)
                out[side * k] = (base + side * (edge + 0.5 * w), w)
                edge += w
        return out


def mark_at(lane: Lane | None, ds: float) -> RoadMark | None:
    """The lane's road mark in force at ds (the last one starting at or before ds)."""
    if lane is None or not lane.marks:
        return None
    current = None
    for mark in lane.marks:
        if mark.s <= ds + 1e-9:
            current = mark
    return current


LANE_CHANGE_RULES = ("attribute", "type", "standard")


def may_cross(mark: RoadMark | None, owner: int, upward: bool, rule: str = "attribute") -> bool:
    """May a vehicle cross ``mark`` (on the outer border of lane ``owner``; 0 = centre line)?

    ``upward``: the crossing goes to the higher lane id. ``rule`` says what decides:

    - "attribute": the laneChange attribute ("increase" permits moving to the higher id),
      else the mark type;
    - "type": the mark type alone (for maps whose attributes contradict their paint);
    - "standard": the attribute, else the standard's default "both" (CARLA's reading).

    By type, the line on the crossing vehicle's side decides: broken allows, solid forbids.
    Double types list their lines from the inside out, and the centre line's from left to
    right, so for a mark on a right lane or the centre the first line borders the higher-id
    lane, and for a left lane the lower-id lane. No mark at all allows the change.
    """
    if mark is None:
        return True
    if mark.lane_change is not None and rule != "type":
        return mark.lane_change == "both" or mark.lane_change == ("increase" if upward else "decrease")
    if rule == "standard":
        return True
    words = mark.type.split()
    if len(words) == 2 and all(w in ("solid", "broken") for w in words):
        first_borders_higher = owner <= 0
        from_higher = not upward  # the vehicle starts in the higher-id lane
        near = words[0] if first_borders_higher == from_higher else words[1]
        return near == "broken"
    return mark.type not in _UNCROSSABLE  # broken, none, botts dots and custom types allow it


def mark_owner(lane_id: int, upward: bool) -> int:
    """Which lane's record holds the mark on the ``upward`` (higher id) border of ``lane_id``."""
    if lane_id < 0:
        return lane_id + 1 if upward else lane_id
    return lane_id if upward else lane_id - 1
