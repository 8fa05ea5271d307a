"""One config layer: scenario, planner, adapter and reward keys, validated where they come in.

Every key is defined once, as a field of a frozen stdlib dataclass with its default and its
meaning: the scenario's keys here and in :mod:`hmpc_env.envs.configs` (``option(...)``
carries the meaning, range and choices), the planner's in ``planners`` (their comments carry
the meaning, ``typing.Literal`` the choices, ``planners.types.bounded`` a range; their
``__post_init__`` checks stay the enforcement for values built in code), :class:`hmpc_env.adapter_config.AdapterConfig`
and :class:`RewardConfig`. :func:`model_for` derives a pydantic model from each dataclass
(``extra="forbid"``, numbers coerced, so YAML 1.1's string ``1e6`` is a float); its JSON
schema drives ``hmpc list --keys`` and the README's key table.

A scenario file and then the overrides (``config={...}``, ``--set``) are applied in layers
on top of the dataclasses' defaults (:func:`apply`): each layer is validated by the model,
then the dataclasses are rebuilt with ``dataclasses.replace`` so their ``__post_init__`` checks
run. Any failure is a :class:`ConfigError` that names its source (the file's path, the
``--set`` item, "config override") and the key's dotted path.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import inspect
import io
import math
import re
import tokenize
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml
from pydantic import AfterValidator, BeforeValidator, ConfigDict, Field, ValidationError, create_model
from pydantic_core import PydanticCustomError

from hmpc_env.adapter_config import AdapterConfig
from hmpc_env.errors import ConfigError  # defined apart so that hmpc_env.envs need not import config
from planners.hierarchical import PlannerConfig
from planners.lower.mpcc import MPCCWeights
from planners.types import DERIVED, VEHICLE_PRESETS, BoundsError, VehicleParams, vehicle_preset
from scenarios import scenario_names, scenario_path


def option(default, doc: str, *, min=None, max=None, choices=None):
    """A config field with its documentation and its valid range."""
    meta = {"doc": doc, "min": min, "max": max, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def section(cls, doc: str):
    """A nested config (a dataclass) as a key of the scenario."""
    return field(default_factory=cls, metadata={"doc": doc})


def fields_of(cls, doc: str, set_by: dict[str, str] | None = None):
    """Some fields of a dataclass ``cls`` as a section of optional keys, each with ``cls``'s type,
    range and meaning; its value is the mapping of the keys given (a later layer's keys on top of
    an earlier one's, null drops a key). ``set_by``: fields that are not keys here, each with what
    sets it instead (the error when one is given)."""
    return field(default_factory=dict, metadata={"doc": doc, "fields_of": cls, "set_by": set_by or {}})


@dataclass(frozen=True)
class RewardConfig:
    """The env's reward per step (the README's formula, ``HMPCEnv._rewards``): progress along the
    route up to the distance at the speed limit, minus speeding, comfort (longitudinal jerk,
    lateral acceleration), lane-keeping and time-to-collision terms, minus collision / off-road
    penalties, plus an arrival bonus."""

    progress: float = option(1.0, "weight of min(route progress, distance at the speed limit) per step over the "
                             "distance at the speed limit (about 1 per step at or above the limit)", min=0.0, max=1e3)
    speeding: float = option(1.0, "penalty per step on max(v - v_limit, 0) / v_limit", min=0.0, max=1e3)
    jerk: float = option(0.01, "penalty per step on (longitudinal jerk / 10 m/s^3)^2", min=0.0, max=1e3)
    lat_acc: float = option(0.05, "penalty per step on (lateral acceleration / 2 m/s^2)^2", min=0.0, max=1e3)
    lane: float = option(0.02, "penalty per step on (offset from the lane centre / half the lane width)^2",
                         min=0.0, max=1e3)
    ttc: float = option(1.0, "penalty per step on max(1 - time to collision / ttc_horizon, 0)^2 (bodies as discs, "
                        "velocities held; info['ttc_s'])", min=0.0, max=1e3)
    ttc_horizon: float = option(3.0, "a time to collision below this is penalised [s]", min=0.1, max=20.0)
    collision: float = option(50.0, "penalty on a collision", min=0.0, max=1e6)
    offroad: float = option(50.0, "penalty on leaving the driving area", min=0.0, max=1e6)
    arrival: float = option(10.0, "bonus on arriving at the route's end", min=0.0, max=1e6)


@dataclass(frozen=True)
class HumanLikenessConfig:
    """What makes a learned driver an imperfect human (hmpc_env.humans.likeness): its actions
    applied late and noisy, and attention lapses that freeze what it sees."""

    delay_steps: int = option(0, "reaction delay: an action is applied this many policy steps late", min=0, max=50)
    action_noise: float = option(0.0, "std of Gaussian noise on each action, as a share of the half range "
                                 "of each axis (acceleration, steering angle)", min=0.0, max=1.0)
    lapse_rate: float = option(0.0, "attention lapses per second (Poisson): the observation stays frozen",
                               min=0.0, max=10.0)
    lapse_min_s: float = option(0.3, "shortest lapse [s]", min=0.0, max=10.0)
    lapse_max_s: float = option(1.0, "longest lapse [s]", min=0.0, max=10.0)

    def __post_init__(self):
        if self.lapse_max_s < self.lapse_min_s:
            raise ConfigError(f"key 'lapse_max_s' ({self.lapse_max_s}) must be at least 'lapse_min_s' "
                              f"({self.lapse_min_s})")


@dataclass(frozen=True)
class ControlsConfig:
    """Keyboard and gamepad input of ``hmpc play``."""

    steer_rate_deg: float = option(30.0, "steering wheel speed while a steering key is held [deg/s]", min=1.0, max=360.0)
    return_rate_deg: float = option(8.0, "speed of the wheel's return to the centre when no steering key is held "
                                         "[deg/s]; 0 holds the angle", min=0.0, max=360.0)
    steer_max_deg: float = option(36.0, "the wheel's end stop [deg]", min=1.0, max=90.0)
    throttle: float = option(2.0, "acceleration while the throttle key is held [m/s^2]", min=0.0, max=10.0)
    brake: float = option(4.0, "deceleration while the brake key is held [m/s^2]", min=0.0, max=10.0)
    coast: float = option(-0.3, "acceleration with neither key held (rolling resistance) [m/s^2]", min=-5.0, max=0.0)
    deadzone: float = option(0.08, "gamepad: axis values below this read as 0", min=0.0, max=0.9)
    steer_axis: int = option(0, "gamepad: the steering axis (left stick x)", min=0, max=15)
    throttle_axis: int = option(5, "gamepad: the throttle axis (right trigger, -1 at rest)", min=0, max=15)
    brake_axis: int = option(4, "gamepad: the brake axis (left trigger, -1 at rest)", min=0, max=15)


@dataclass(frozen=True)
class ScenarioConfig:
    """Keys every scenario has."""

    env: str = option("", "registered env id this scenario runs in")
    description: str = option("", "one line shown by `hmpc list`")
    human: str = option("lane-keep", "human driver proposing u^h (hmpc_env.humans): a scripted one by name, or a "
                        "learned one, model:PATH (an SB3 zip; model:PATH?sample samples its actions)")
    human_speed: float = option(0.0, "target speed of the scripted human [m/s]; 0 = the ego's start speed", min=0.0, max=30.0)
    traffic: int = option(0, "number of extra IDM vehicles", min=0, max=50)
    policy_frequency: int = option(10, "planner / action rate [Hz]", min=1, max=100)
    simulation_frequency: int = option(20, "integration rate [Hz], a multiple of policy_frequency", min=1, max=1000)
    duration: float = option(20.0, "episode length before truncation [s]", min=0.1, max=3600.0)
    ego_speed: float = option(5.0, "ego speed at reset [m/s]", min=0.0, max=16.67)
    randomize: bool = option(True, "randomise the scenario per seed within the documented ranges")
    vehicle: str = option("paper", "the ego vehicle, the one the env simulates and the planner plans for at both "
                          "levels: a preset of planners.types.VEHICLE_PRESETS (paper: Sec. 4.1.3's)",
                          choices=tuple(VEHICLE_PRESETS))
    vehicle_overrides: dict[str, float] = fields_of(VehicleParams, "fields of the ego vehicle on top of its preset "
                                                    "(planners.types.VehicleParams)")
    arrive_margin: float = option(5.0, "distance before the route's end that counts as arrival [m]", min=0.0, max=100.0)
    observed_vehicles: int = option(5, "nearby vehicles in the observation", min=0, max=50)
    action: str = option("physical", "the action space: physical (acceleration [m/s^2], steering angle [rad]) or "
                         "normalized ([-1, 1]^2, 0 = no acceleration and straight wheels)",
                         choices=("physical", "normalized"))
    observation: str = option("vector", "the observation: vector (ego and nearby vehicles, flat), preview (vector "
                              "and the route ahead) or kinematics (highway-env style rows of the nearest vehicles)",
                              choices=("vector", "preview", "kinematics"))
    normalize_observation: bool = option(False, "scale every feature to [-1, 1] (the space's bounds); false: "
                                         "physical units")
    measure_clearance: bool = option(True, "compute info['clearance_m'] (body to body) every step; false saves "
                                     "about a fifth of a step where training needs no such metric (NaN then)")
    human_likeness: HumanLikenessConfig = section(HumanLikenessConfig, "reaction delay, action noise and attention "
                                                  "lapses of a learned driver (hmpc_env.humans.likeness)")
    planner: PlannerConfig = section(PlannerConfig, "the planner (planners.hierarchical.PlannerConfig)")
    adapter: AdapterConfig = section(AdapterConfig, "what the planner sees of the env, the junction rule "
                                     "(hmpc_env.adapter_config.AdapterConfig)")
    reward: RewardConfig = section(RewardConfig, "the env's reward terms")
    controls: ControlsConfig = section(ControlsConfig, "keyboard and gamepad input of `hmpc play` (hmpc_env.play.controls)")

    def __post_init__(self):
        if self.simulation_frequency % self.policy_frequency:
            raise ConfigError(
                f"simulation_frequency ({self.simulation_frequency}) must be a multiple of "
                f"policy_frequency ({self.policy_frequency})")
        from hmpc_env.humans import check_human  # drivers register at run time

        check_human(self.human)
        self._check_ego(self.load_ego)

    def ego_vehicle(self) -> VehicleParams | None:
        """The ego vehicle, the one the env simulates (``HMPCEnv.params``) and the planner plans
        for at both levels (:func:`hmpc_env.policy.planner_config_for`): the ``vehicle`` preset
        with ``vehicle_overrides`` on top; None where the env fixes it only once built
        (CommonRoad's speed bound comes from the scenario file)."""
        return vehicle_preset(self.vehicle, **self.vehicle_overrides)

    def planner_for(self, ego: VehicleParams) -> PlannerConfig:
        """The planner section for ``ego`` (:meth:`ego_vehicle`): as given, where the ego needs no
        change of it."""
        return self.planner

    def load_ego(self) -> VehicleParams:
        """The ego vehicle the checks at load use: :meth:`ego_vehicle`, or where that is known only
        once the env is built, the closest known before."""
        ego = self.ego_vehicle()
        assert ego is not None, f"{type(self).__name__} must define load_ego"
        return ego

    def _check_ego(self, ego) -> None:
        """Build ``ego()``'s vehicle and let the planner's lower level check it (a wheelbase within
        the length, a stop from full speed within the horizon, ...): at load, not when the env is built."""
        try:
            vehicle = ego()
            if vehicle is not None:
                dataclasses.replace(self.planner.lower, vehicle=vehicle)
        except ValueError as err:
            raise ConfigError(f"the ego vehicle (keys 'vehicle', 'vehicle_overrides'): {err}") from None


# ---- the pydantic models derived from the dataclasses ---------------------------------------------
# keys of a section that are shortcuts for a nested one: planner.beta42 -> planner.lower.weights.beta42
SHORTCUTS: dict[type, tuple[tuple[str, ...], type]] = {PlannerConfig: (("lower", "weights"), MPCCWeights)}


def _not_bool(value):
    if isinstance(value, bool):
        raise PydanticCustomError("number_type", "must be a number, not true/false")
    return value


def _not_nan(value):
    if isinstance(value, float) and value != value:
        raise PydanticCustomError("nan", "must be a number, not NaN")
    return value


def _annotation(hint, meta: dict):
    """The pydantic type of a dataclass field: nested configs become their models, numbers
    reject booleans and NaN and carry the field's range, choices become a Literal."""
    origin = get_origin(hint)
    if meta.get("fields_of") is not None:
        return _partial_model(meta["fields_of"], tuple(sorted(meta["set_by"].items())))
    if dataclasses.is_dataclass(hint):
        return model_for(hint)
    if origin is Literal or hint is type(None):
        return hint
    if origin in (Union, types.UnionType):
        return Union[tuple(_annotation(a, meta) for a in get_args(hint))]  # noqa: UP007
    if origin is tuple:
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple[_annotation(args[0], meta), ...]
        return tuple[tuple(_annotation(a, meta) for a in args)]
    if hint is list or origin is list:
        item = get_args(hint)[0] if get_args(hint) else Any
        return list[_annotation(item, meta) if item is not Any else Any]
    if meta.get("choices") is not None:
        return Literal[tuple(meta["choices"])]
    if hint in (int, float):
        bounds = {k: meta[m] for k, m in (("ge", "min"), ("le", "max"), ("gt", "gt"), ("lt", "lt"))
                  if meta.get(m) is not None}
        return Annotated[hint, BeforeValidator(_not_bool), AfterValidator(_not_nan), Field(**bounds)]
    return hint


_COMMENT = re.compile(r"^\s*#\s?(.*)$")


@functools.cache
def field_docs(cls) -> dict[str, str]:
    """A field's meaning: its ``metadata["doc"]``, else the comments of its line in the source
    (the trailing comment and the comment lines under it, or those above a field without one)."""
    docs = {f.name: f.metadata["doc"] for f in dataclasses.fields(cls) if f.metadata.get("doc")}
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return docs
    names = {f.name for f in dataclasses.fields(cls)}
    comments: dict[str, list[str]] = {}
    pending: list[str] = []
    last = None
    start = next((k for k, line in enumerate(lines) if line.lstrip().startswith("class ")), 0)
    for line in lines[start + 1:]:
        m = _COMMENT.match(line)
        if m:
            pending.append(m.group(1).strip())
            continue
        head = re.match(r"^\s+(\w+)\s*:", line)
        if not head or head.group(1) not in names:
            if line.strip().startswith(("def ", "@")):
                break
            continue
        trailing = ""
        try:
            toks = list(tokenize.generate_tokens(io.StringIO(line.strip() + "\n").readline))
            trailing = next((t.string[1:].strip() for t in toks if t.type == tokenize.COMMENT), "")
        except (tokenize.TokenError, IndentationError, SyntaxError):
            pass
        previous = comments[last][-1] if last is not None and comments.get(last) else ""
        if pending and trailing and previous and not previous.endswith((")", ".", "]")):
            comments[last] += pending  # lines under a field whose comment breaks off mid-sentence continue it
        elif pending:
            trailing = " ".join(pending + ([trailing] if trailing else []))
        pending = []
        last = head.group(1)
        comments[last] = [trailing] if trailing else []
    for name, parts in comments.items():
        if name not in docs and parts:
            docs[name] = " ".join(p for p in parts if p)
    return docs


def config_keys(value):
    """A config dataclass as plain data of its keys: what a scenario file or ``--set`` can say,
    so that loading it back gives the same config (derived fields, which something else sets, are
    left out: a recording's config replayed as overrides would be rejected for them)."""
    if dataclasses.is_dataclass(value):
        return {f.name: config_keys(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.init and DERIVED not in f.metadata}
    if isinstance(value, (list, tuple)):
        return [config_keys(v) for v in value]
    return value


@functools.cache
def model_for(cls):
    """The pydantic model of a config dataclass: the same keys, types, defaults and meanings."""
    hints = get_type_hints(cls)
    docs = field_docs(cls)
    default = cls()
    fields = {}
    for f in dataclasses.fields(cls):
        if not f.init or DERIVED in f.metadata:  # a derived field is no key (_describe_error says what is)
            continue
        fields[f.name] = (_annotation(hints[f.name], dict(f.metadata)),
                          Field(default=config_keys(getattr(default, f.name)), description=docs.get(f.name, "")))
    if cls in SHORTCUTS:
        path, target = SHORTCUTS[cls]
        fields.update(_optional_fields(target, lambda name: f"shortcut for {'.'.join(path)}.{name}"))
    model = create_model(f"{cls.__name__}Keys", __config__=_model_config(cls.__name__), **fields)
    _CLASS_OF[model] = cls
    return model


def _model_config(title: str) -> ConfigDict:
    return ConfigDict(extra="forbid", ser_json_inf_nan="strings", title=title)


def _optional_fields(cls, describe) -> dict:
    """``cls``'s fields as optional keys (default None) with their types and ranges; ``describe(name)``
    is each one's meaning."""
    hints = get_type_hints(cls)
    return {f.name: (_annotation(hints[f.name], dict(f.metadata)) | None, Field(default=None, description=describe(f.name)))
            for f in dataclasses.fields(cls) if f.init and DERIVED not in f.metadata}


@functools.cache
def _partial_model(cls, set_by: tuple[tuple[str, str], ...] = ()):
    """The model of a :func:`fields_of` section: any of ``cls``'s fields but ``set_by``'s, none required."""
    docs = field_docs(cls)
    fields = _optional_fields(cls, lambda name: f"{docs.get(name, '')}; unset: the preset's".lstrip("; "))
    for name, _ in set_by:
        fields.pop(name)
    name = f"{cls.__name__}Fields" + "".join(f"_no_{n}" for n, _ in set_by)
    model = create_model(name, __config__=_model_config(cls.__name__), **fields)
    _CLASS_OF[model] = cls  # a value out of range gets cls's own reason where it has one (_own_check)
    _SET_BY[model] = dict(set_by)
    return model


_CLASS_OF: dict[type, type] = {}  # model_for's model -> its dataclass
_SET_BY: dict[type, dict[str, str]] = {}  # a fields_of model -> the fields it leaves to other keys


# ---- errors ---------------------------------------------------------------------------------------
def _blame(path: tuple, source: str, labels: dict | None, message: str = "") -> str:
    """The source of a key: the override item that set it (or one under it, preferring one whose
    key the ``message`` of a section's own check names), else ``source``."""
    found = [(key, label) for key, label in (labels or {}).items()
             if key[:min(len(key), len(path))] == path[:min(len(key), len(path))]]
    named = [label for key, label in found if len(key) > len(path) and re.search(rf"\b{key[len(path)]}\b", message)]
    return named[0] if named else found[0][1] if found else source


def _keys_of(model) -> list[str]:
    return [k for k in model.model_fields if k not in _shortcut_names(model)]


def _shortcut_names(model) -> set[str]:
    return {k for k, f in model.model_fields.items() if (f.description or "").startswith("shortcut for")}


def _derived(model, name: str) -> str | None:
    """What a derived field (planners.types.derived) of ``model``'s dataclass, or a field a
    :func:`fields_of` section leaves to another key, says to set instead."""
    if name in _SET_BY.get(model, {}):
        return _SET_BY[model][name]
    cls = _CLASS_OF.get(model)
    found = [f for f in dataclasses.fields(cls) if f.name == name] if cls is not None else []
    return found[0].metadata.get(DERIVED) if found else None


def _model_at(model, loc: tuple):
    for part in loc:
        f = model.model_fields.get(part) if isinstance(part, str) else None
        ann = f.annotation if f is not None else None
        if not (isinstance(ann, type) and hasattr(ann, "model_fields")):
            return None
        model = ann
    return model


def _describe_error(err: dict, model, prefix: tuple, source: str, labels: dict | None) -> str:
    loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
    keys = tuple(p for p in loc if isinstance(p, str))
    path = prefix + keys
    where = _blame(path, source, labels)
    dotted = ".".join(path)
    kind, value = err["type"], err.get("input")
    if kind == "extra_forbidden":
        parent = _model_at(model, keys[:-1])
        why = _derived(parent, str(keys[-1]))
        if why:
            return f"{where}: key '{dotted}' cannot be set: {why}"
        known = _keys_of(parent) if parent is not None else []
        close = difflib.get_close_matches(str(keys[-1]), list(parent.model_fields) if parent is not None else [], n=3)
        inside = f" in {'.'.join(path[:-1])}" if len(path) > 1 else ""
        hint = ("; did you mean " + " or ".join(f"'{c}'" for c in close) + "?") if close else (
            f"; known keys: {', '.join(known)}")
        return f"{where}: unknown key '{keys[-1]}'{inside}{hint}"
    index = [p for p in loc if isinstance(p, int)]
    entry = f" entry {index[-1]}" if index else ""
    ctx = err.get("ctx") or {}
    if kind == "greater_than_equal":
        text = f"= {value!r} is below its minimum {_fmt(ctx.get('ge'))}"
    elif kind == "greater_than":
        text = f"= {value!r} must be above {_fmt(ctx.get('gt'))}"
    elif kind == "less_than_equal":
        text = f"= {value!r} is above its maximum {_fmt(ctx.get('le'))}"
    elif kind == "less_than":
        lt = ctx.get("lt")
        text = f"= {value!r} must be finite" if lt == math.inf else f"= {value!r} must be below {_fmt(lt)}"
    elif kind in ("model_type", "dict_type", "model_attributes_type"):
        sub = _model_at(model, keys)
        names = f" ({', '.join(_keys_of(sub))})" if sub is not None else ""
        text = f"must be a mapping of its keys{names}, got {value!r}"
    elif kind in ("tuple_type", "list_type"):
        text = f"must be a list, got {value!r}"
    else:
        msg = err["msg"]
        msg = "must be " + msg[len("Input should be "):] if msg.startswith("Input should be ") else msg
        text = f"{msg}, got {value!r}"
    return f"{where}: key '{dotted}'{entry} {text}"


RANGE_ERRORS = ("greater_than_equal", "greater_than", "less_than_equal", "less_than")


def _own_check(err: dict, model, prefix: tuple, source: str, labels: dict | None) -> str | None:
    """For a value out of its key's range: the message of its dataclass's own check
    (``__post_init__``), which says why (a safety key's guard), when that check rejects the
    value too; else None."""
    keys = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
    value = err["input"]
    if (err["type"] not in RANGE_ERRORS or not all(isinstance(p, str) for p in keys)
            or not isinstance(value, (int, float))):  # a string "1e6" is checked in its number's form only
        return None
    cls = _CLASS_OF.get(_model_at(model, keys[:-1]))
    if cls in SHORTCUTS and keys[-1] not in {f.name for f in dataclasses.fields(cls)}:
        cls = SHORTCUTS[cls][1]  # planner.beta41: MPCCWeights checks it, named as the shortcut
    if cls is None or keys[-1] not in {f.name for f in dataclasses.fields(cls)}:
        return None
    try:
        dataclasses.replace(cls(), **{keys[-1]: value})
    except BoundsError:
        return None  # the range alone, which the layer's own message states
    except (ValueError, TypeError, ArithmeticError) as own:
        path = prefix + keys[:-1]
        msg = _post_init_message(own, cls, path)
        return f"{_blame(path + keys[-1:], source, labels, str(own))}: {msg}"
    return None


def _post_init_message(err: Exception, cls, path: tuple) -> str:
    """A dataclass's own check, its class name replaced by the key path (MPCCConfig.x -> planner.lower.x)."""
    msg = str(err)
    dotted = ".".join(path)
    if dotted:
        names = {f.name for f in dataclasses.fields(cls)}
        msg = re.sub(rf"\b{cls.__name__}: ([a-z_]\w*)", lambda m: f"{dotted}.{m.group(1)}" if m.group(1) in names
                     else m.group(0), msg)  # PlannerConfig: upper.horizon ... -> planner.upper.horizon ...
        msg = re.sub(rf"\b{cls.__name__}(\.|:)", lambda m: dotted + m.group(1), msg)
        if dotted not in msg:
            msg = f"{dotted}: {msg}"
    return msg


# ---- validating and building --------------------------------------------------------------------
def _move_shortcuts(cls, values: dict) -> dict:
    if cls not in SHORTCUTS or not isinstance(values, dict):
        return values
    path, target = SHORTCUTS[cls]
    names = {f.name for f in dataclasses.fields(target)}
    moved = {k: values[k] for k in values if k in names}
    if not moved:
        return values
    out = {k: v for k, v in values.items() if k not in names}
    node = out
    for part in path:
        node[part] = dict(node.get(part) or {})
        node = node[part]
    node.update(moved)
    return out


def _build(base, values: dict, path: tuple, source: str, labels: dict | None):
    cls = type(base)
    values = _move_shortcuts(cls, values)
    partial = {f.name for f in dataclasses.fields(cls) if f.metadata.get("fields_of") is not None}
    changes: dict[str, Any] = {}
    # a scenario's planner section is built with the scenario's ego, after the keys that give it: its
    # checks depend on the ego (a slower car stops within a shorter horizon)
    ego_first = hasattr(cls, "load_ego")
    for key, value in sorted(values.items(), key=lambda kv: ego_first and kv[0] == "planner"):
        current = getattr(base, key)
        if ego_first and key == "planner":
            value = _with_vehicle(value, _ego_of(base, changes, path, source, labels))
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            value = _build(current, value, path + (key,), source, labels)
        elif key in partial and isinstance(value, dict):  # fields_of: the keys given on top, null drops one
            value = {k: v for k, v in {**current, **value}.items() if v is not None}
        changes[key] = value
    if ego_first and "planner" not in values and changes:  # the ego may have changed: the planner takes it
        ego = _ego_of(base, changes, path, source, labels)
        try:
            changes["planner"] = dataclasses.replace(base.planner, upper=dataclasses.replace(base.planner.upper, vehicle=ego),
                                                     lower=dataclasses.replace(base.planner.lower, vehicle=ego))
        except ValueError as err:  # the ego's stop no longer fits the planner's horizon
            raise _ego_error(_post_init_message(err, type(base.planner.lower), path + ("planner", "lower")), path,
                             source, labels) from None
    try:
        return dataclasses.replace(base, **changes)
    except (ValueError, TypeError, ArithmeticError) as err:
        msg = _post_init_message(err, cls, path)
        raise ConfigError(f"{_blame(path, source, labels, str(err))}: {msg}") from None


def _ego_of(base, changes: dict, path: tuple, source: str, labels: dict | None) -> VehicleParams:
    """The ego of scenario config ``base`` with ``changes`` on top, before they are checked (an
    unchecked copy: its planner section may still be the one the ego invalidates)."""
    probe = copy.copy(base)
    for key, value in changes.items():
        object.__setattr__(probe, key, value)
    try:
        return probe.load_ego()
    except ValueError as err:
        raise _ego_error(str(err), path, source, labels) from None


def _ego_error(why: str, path: tuple, source: str, labels: dict | None) -> ConfigError:
    msg = f"the ego vehicle (keys 'vehicle', 'vehicle_overrides'): {why}"
    return ConfigError(f"{_blame(path, source, labels, msg)}: {msg}")


def _with_vehicle(planner_values: dict, vehicle: VehicleParams) -> dict:
    """Planner section values with the ego as both levels' (derived) vehicle."""
    out = dict(planner_values)
    for level in ("upper", "lower"):
        out[level] = {**(out.get(level) or {}), "vehicle": vehicle}
    return out


def apply(base, values: dict | None, source: str, labels: dict | None = None, path: tuple = ()):
    """``base`` (a config dataclass instance) with ``values`` (a possibly nested, partial
    mapping) on top, validated. ``source`` names where the values come from; ``labels`` maps
    key paths (tuples) to a finer source (the ``--set`` item that gave them)."""
    if values is None:
        return base
    if not isinstance(values, dict):
        where = f" key '{'.'.join(path)}'" if path else ""
        raise ConfigError(f"{source}:{where} expected a mapping of keys to values, got {values!r}")
    model = model_for(type(base))
    try:
        checked = model.model_validate(values).model_dump(exclude_unset=True)
    except ValidationError as err:
        errors = err.errors()
        msg = _own_check(errors[0], model, path, source, labels) or _describe_error(errors[0], model, path, source,
                                                                                     labels)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ConfigError(msg + more) from None
    return _build(base, checked, path, source, labels)


def merge(base: dict, extra: dict) -> dict:
    """Two override mappings as one, ``extra`` winning, nested sections merged (not validated:
    :func:`apply` does that)."""
    out = dict(base)
    for key, value in extra.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def build(cls, values: dict | None = None, source: str = "config"):
    """``cls``'s defaults with ``values`` on top: ``build(PlannerConfig, {"beta42": 3})``."""
    return apply(cls(), values or {}, source)


def read_yaml(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        names = ", ".join(scenario_names())
        raise ConfigError(f"{path}: no such scenario file (scenarios: {names})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    if data is None:
        raise ConfigError(f"scenario file {path} is empty")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a scenario file must be a mapping of keys to values, got {type(data).__name__}")
    return data


def scenario_class(data: dict, path) -> type:
    """The config class of the env a scenario file names in its ``env`` key."""
    from hmpc_env.envs import ENVS, config_class

    env = data.get("env")
    if not env:
        raise ConfigError(f"{path}: key 'env' is missing: the registered env id it runs in ({', '.join(ENVS)})")
    if not isinstance(env, str) or env not in ENVS:
        close = difflib.get_close_matches(str(env), ENVS, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; known: {', '.join(ENVS)}"
        raise ConfigError(f"{path}: key 'env' = {env!r} is not a registered env{hint}")
    return config_class(env)


def load_scenario(name: str, cls=None, overrides: dict | None = None, labels: dict | None = None,
                  source: str = "config override"):
    """Load ``scenarios/<name>.yaml`` (or a YAML path) into ``cls`` with ``overrides`` on top.
    Errors in the file name its path; errors in the overrides name ``labels``' item or ``source``."""
    path = scenario_path(name)
    data = read_yaml(path)
    if cls is None:
        cls = scenario_class(data, path)
    config = apply(cls(), data, str(path))
    if overrides:
        config = apply(config, overrides, source, labels)
    return config


# ---- the keys, from the JSON schema ---------------------------------------------------------------
def _schema_type(prop: dict, defs: dict) -> str:
    if "$ref" in prop:
        return "mapping"
    if "anyOf" in prop:
        kinds = [_schema_type(p, defs) for p in prop["anyOf"]]
        return " | ".join(k for k in kinds)
    if "enum" in prop or "const" in prop:
        return "str" if prop.get("type", "string") == "string" else prop.get("type", "")
    kind = prop.get("type", "any")
    if kind == "array":
        if "prefixItems" in prop:
            return f"list[{len(prop['prefixItems'])} x {_schema_type(prop['prefixItems'][0], defs)}]"
        return f"list[{_schema_type(prop.get('items', {}), defs)}]"
    return {"number": "float", "integer": "int", "boolean": "bool", "string": "str", "null": "null"}.get(kind, kind)


def _schema_range(prop: dict) -> str:
    for p in [prop, *prop.get("anyOf", []), prop.get("items", {}), *prop.get("prefixItems", [])[:1]]:
        if "enum" in p:
            return " | ".join(str(v) for v in p["enum"])
        if "const" in p:
            return str(p["const"])
        # pydantic names the bounds of a validated number ge / gt / le / lt (not minimum, ...)
        lo = next((p[k] for k in ("minimum", "ge", "exclusiveMinimum", "gt") if k in p), None)
        hi = next((p[k] for k in ("maximum", "le", "exclusiveMaximum", "lt") if k in p), None)
        if lo is not None or hi is not None:
            left = "(" if lo is None or {"exclusiveMinimum", "gt"} & set(p) else "["
            right = ")" if hi is None or {"exclusiveMaximum", "lt"} & set(p) else "]"
            return f"{left}{'-inf' if lo is None else _fmt(lo)}, {'inf' if hi is None else _fmt(hi)}{right}"
    return ""


def _fmt(value) -> str:
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:g}"
    if isinstance(value, str) and value in ("Infinity", "-Infinity"):
        return value.replace("Infinity", "inf")
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if value is None:
        return "null"
    if value == "":
        return '""'
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def key_rows(cls, instance=None) -> list[dict]:
    """Every key of ``cls`` (nested ones dotted) with its type, default, range or choices and
    meaning, from the JSON schema of :func:`model_for`; ``value`` is ``instance``'s."""
    schema = model_for(cls).model_json_schema()
    defs = schema.get("$defs", {})
    rows: list[dict] = []

    def walk(node: dict, prefix: str, obj):
        for name, prop in node.get("properties", {}).items():
            if (prop.get("description") or "").startswith("shortcut for"):
                continue
            key = prefix + name
            value = obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)
            ref = prop.get("$ref")
            if ref:
                walk(defs[ref.split("/")[-1]], key + ".", value)
                continue
            rows.append({"key": key, "type": _schema_type(prop, defs), "default": _fmt(prop.get("default")),
                         "range": _schema_range(prop), "meaning": prop.get("description", ""),
                         "value": _fmt(config_keys(value)) if obj is not None else _fmt(prop.get("default"))})

    walk(schema, "", instance)
    return rows


def markdown_table(rows: list[dict]) -> str:
    def cell(text: str) -> str:
        return str(text).replace("|", "\\|")

    out = ["| key | type | default | range / choices | meaning |", "|---|---|---|---|---|"]
    out += [f"| `{r['key']}` | {cell(r['type'])} | `{cell(r['default'])}` | {cell(r['range'])} | {cell(r['meaning'])} |"
            for r in rows]
    return "\n".join(out)


def describe(cls) -> list[tuple[str, Any, str]]:
    """(key, default, meaning) of every top-level key of a config class."""
    docs = field_docs(cls)
    default = cls()
    return [(f.name, getattr(default, f.name), docs.get(f.name, "")) for f in dataclasses.fields(cls)]


README_BEGIN, README_END = "<!-- keys: generated by `hmpc list --keys --markdown` -->\n", "<!-- end of keys -->"


def readme_table() -> str:
    """The README's key table: the keys every scenario has."""
    rows = key_rows(ScenarioConfig, ScenarioConfig())
    return markdown_table([{**r, "default": r["value"]} for r in rows])


if __name__ == "__main__":  # python -m hmpc_env.config README.md: rewrite the README's key table
    import sys

    target = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    head, rest = target.read_text().split(README_BEGIN, 1)
    target.write_text(head + README_BEGIN + readme_table() + "\n" + README_END + rest.split(README_END, 1)[1])
    print(f"wrote the key table of {target}")
