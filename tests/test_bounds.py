"""The ranges declared with planners.types.bounded hold for configs built in code too: each
class's ``__post_init__`` runs check_bounds, naming ``Class.field`` (the config layer shows the
same ranges in `hmpc list --keys`)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from planners.hierarchical import PlannerConfig
from planners.lower.envelope import EnvelopeConfig
from planners.types import VehicleParams
from planners.upper.planner import UpperConfig
from planners.upper.spiral import SpiralOptions

CLASSES = (VehicleParams, SpiralOptions, UpperConfig, EnvelopeConfig, PlannerConfig)


def _outside(meta: dict) -> list[float]:
    """Values just outside each bound of a field's range."""
    return ([meta["min"] - 1] if "min" in meta else []) + ([meta["gt"]] if "gt" in meta else []) + (
        [meta["max"] + 1] if "max" in meta else []) + ([meta["lt"]] if "lt" in meta else [])


CASES = [(cls, f.name, bad) for cls in CLASSES for f in dataclasses.fields(cls) for bad in _outside(dict(f.metadata))]


@pytest.mark.parametrize("cls, name, bad", CASES, ids=[f"{c.__name__}.{n}={b}" for c, n, b in CASES])
def test_every_bounded_range_is_checked_in_code(cls, name, bad):
    default = getattr(cls(), name)
    value = (bad,) + default[1:] if isinstance(default, tuple) else bad
    with pytest.raises(ValueError, match=rf"\b{cls.__name__}\.{name}\b"):
        cls(**{name: value})


def test_the_finite_ranges_are_declared():
    """What the hand-written checks used to say (a finite number) is in the metadata now."""
    for cls, names in ((VehicleParams, ("l_f", "length", "speed_max", "xy_max")),
                       (UpperConfig, ("horizon", "ds_min", "ds_max", "b_min")),
                       (EnvelopeConfig, ("decel", "v_floor", "tol"))):
        meta = {f.name: f.metadata for f in dataclasses.fields(cls)}
        assert all(meta[n].get("lt") == math.inf for n in names), cls
    # infinity stays a valid value where it means something
    assert UpperConfig(stop_decel=math.inf, stop_distance=math.inf).stop_decel == math.inf


@pytest.mark.parametrize("cls, values, message", [
    (VehicleParams, {"accel_min": 1.0}, r"VehicleParams\.accel_min .*the ego must be able to brake"),
    (VehicleParams, {"l_f": 3.0, "l_r": 3.0}, r"VehicleParams: the wheelbase"),
    (SpiralOptions, {"refine": 0.5}, r"SpiralOptions\.refine must be 0 or 1"),
    (UpperConfig, {"q_min": 6.5}, r"UpperConfig\.q_min must be an integer"),
    (UpperConfig, {"q_min": 11}, r"UpperConfig\.q_min \(11\) must be <= q_max"),
    (UpperConfig, {"ds_min": 20.0}, r"UpperConfig\.ds_min \(20\.0\) must be <= ds_max"),
    (UpperConfig, {"alpha": (1.0, 2.0)}, r"UpperConfig\.alpha must be five weights"),
    (UpperConfig, {"nodes_per_spiral": 2}, r"UpperConfig\.nodes_per_spiral must be 0 or >= 3"),
    (UpperConfig, {"w": 5}, r"UpperConfig\.w must be >= 6 to reuse"),
    (UpperConfig, {"fit_per_piece": 2}, r"UpperConfig\.fit_per_piece: 2 samples per piece are too few"),
    (EnvelopeConfig, {"relax_decel": 8.0}, r"EnvelopeConfig\.relax_decel must be <= 7 m/s\^2 \(the ego's braking\)"),
    (PlannerConfig, {"mode": "telepathy"}, r"PlannerConfig\.mode must be one of"),
    (PlannerConfig, {"replan_period": 1.5}, r"PlannerConfig\.replan_period must be an integer"),
])
def test_the_checks_a_range_cannot_say_stay(cls, values, message):
    with pytest.raises(ValueError, match=message):
        cls(**values)
