"""One config layer (issue 10): scenario, planner, adapter and reward keys validated where they
come in, errors that name their source and the key, a schema that drives `hmpc list --keys`."""
import dataclasses
import random
import re
from pathlib import Path

import gymnasium as gym
import pytest

import hmpc_env  # noqa: F401
from hmpc_env.cli import main, parse_sets_labelled
from hmpc_env.config import (
    README_BEGIN,
    README_END,
    ConfigError,
    RewardConfig,
    apply,
    key_rows,
    load_scenario,
    readme_table,
)
from hmpc_env.policy import policy_for
from planners.hierarchical import PlannerConfig
from planners.lower.mpcc import MPCCConfig
from planners.types import vehicle_preset
from planners.upper.planner import UpperConfig
from scenarios import scenario_names

README = Path(__file__).resolve().parents[1] / "README.md"


def _set(scenario, *items):
    overrides, labels = parse_sets_labelled(list(items))
    return load_scenario(scenario, overrides=overrides, labels=labels, source="--set")


def test_yaml_1_1_numbers_and_nested_sections_are_coerced():
    cfg = _set("left-turn", "planner.beta41=1e6", "planner.lower.slack_tol=1e-12", "adapter.yield_margin=2",
               "reward.collision=20", "planner.lower.solver.backend=sqp", "planner.upper.alpha=[1,2,3,4,5]")
    assert cfg.planner.lower.weights.beta41 == 1e6 and cfg.planner.lower.slack_tol == 1e-12
    assert cfg.adapter.yield_margin == 2.0 and isinstance(cfg.adapter.yield_margin, float)
    assert cfg.reward == RewardConfig(collision=20.0)
    assert cfg.planner.upper.alpha == (1.0, 2.0, 3.0, 4.0, 5.0)
    # a partial section keeps the rest of the default (PlannerConfig's lower runs "rti")
    assert _set("left-turn", "planner.lower.n_obstacles=6").planner.lower.solver.backend == "rti"


@pytest.mark.parametrize("item, message", [
    ("planner.lower.bogus=1", r"--set planner\.lower\.bogus=1: unknown key 'bogus' in planner\.lower"),
    ("planner.lower.n_obstcles=1", r"unknown key 'n_obstcles' in planner\.lower; did you mean 'n_obstacles'"),
    ("planner=3", r"--set planner=3: key 'planner' must be a mapping of its keys \(upper, lower, mode"),
    ("planner.lower.solver=3", r"key 'planner\.lower\.solver' must be a mapping"),
    ("planner.lower.horizon=3", r"key 'planner\.lower\.horizon' must be a mapping of its keys \(dts\)"),
    ("planner.lower.weights=1", r"key 'planner\.lower\.weights' must be a mapping"),
    ("planner.lower.solver.backend=3", r"key 'planner\.lower\.solver\.backend' must be 'sqp', 'rti' or 'ipopt'"),
    ("planner.lower.boundary_margin=-1", (r"--set planner\.lower\.boundary_margin=-1: planner\.lower\.boundary_margin "
                                         r"must be in \[0, 1\)")),
    ("vehicle_overrides.accel_min=1", (r"--set vehicle_overrides\.accel_min=1: vehicle_overrides\.accel_min must be in "
                                      r"\[-20, 0\) m/s\^2 \(the ego must be able to brake\)")),
    ("vehicle_overrides.l_f=4", r"--set vehicle_overrides\.l_f=4: the ego vehicle .*wheelbase l_f \+ l_r \(5\.4 m\)"),
    ("vehicle_overrides.speed_max=40", r"the ego vehicle .*must span at least a stop from full speed"),
    ("vehicle_overrides.bogus=1", r"unknown key 'bogus' in vehicle_overrides; known keys: l_f, l_r"),
    ("vehicle=bmw", r"key 'vehicle' must be 'paper' or 'bmw_320i'"),
    ("adapter.yield_margin=-2", r"--set adapter\.yield_margin=-2: key 'adapter\.yield_margin' = -2 is below its minimum 0$"),
    ("adapter.yield_margn=2", r"unknown key 'yield_margn' in adapter; did you mean 'yield_margin'"),
    ("reward.collision=lots", r"key 'reward\.collision' must be a valid number"),
    ("traffic=true", r"key 'traffic' must be a number, not true/false"),
    ("traffic=2.5", r"key 'traffic' must be a valid integer"),
    ("duration=.nan", r"key 'duration' must be a number, not NaN"),
    ("ego_speed=99", r"key 'ego_speed' = 99 is above its maximum 16\.67"),
    ("human=nobody", r"--set human=nobody: key 'human' = 'nobody' is not a driver"),
    ("planner.mode=telepathy", r"key 'planner\.mode' must be 'hmpc', 'auto', 'human', 'blend' or 'filter'"),
    # ranges of the planner's, adapter's and vehicle's keys (planners.types.bounded)
    ("adapter.spacing=0", r"--set adapter\.spacing=0: key 'adapter\.spacing' = 0 must be above 0$"),
    ("planner.upper.alpha_route=-1", r"key 'planner\.upper\.alpha_route' = -1 is below its minimum 0$"),
    ("planner.lower.solver.qp_warm_start=3", r"key 'planner\.lower\.solver\.qp_warm_start' = 3 is above its maximum 2"),
    ("vehicle_overrides.steer_max=2", r"key 'vehicle_overrides\.steer_max' = 2 must be below 1\.5708$"),
    ("planner.lower.envelope.lat_fraction=1.5", r"key 'planner\.lower\.envelope\.lat_fraction' = 1\.5 is above its maximum 1$"),
    ("vehicle_overrides.speed_max=.inf", r"key 'vehicle_overrides\.speed_max' = inf must be finite$"),
    ("planner.lower.horizon.dts=[0.1,-0.1]", r"key 'planner\.lower\.horizon\.dts' entry 1 = -0\.1 must be above 0"),
    ("planner.beta41=-1", r"--set planner\.beta41=-1: planner\.beta41 must be a finite number >= 0"),
    # a key whose class checks it too keeps that check's reason
    ("planner.lower.slack_l1=10", r"planner\.lower\.slack_l1 must be >= 100 \(a small L1 penalty buys constraint"),
    ("planner.lower.envelope.relax_decel=8", r"planner\.lower\.envelope\.relax_decel must be <= 7 m/s\^2 \(the ego's braking"),
])
def test_set_errors_name_the_item_and_the_key(item, message):
    with pytest.raises(ConfigError, match=message):
        _set("left-turn", "duration=10", item)


VEHICLE_KEY = r"it is the env's ego vehicle, one for both levels: set the scenario's `vehicle` key"


@pytest.mark.parametrize("item, message", [
    ("planner.lower.vehicle.speed_max=10", (r"^--set planner\.lower\.vehicle\.speed_max=10: key 'planner\.lower\.vehicle' "
                                           rf"cannot be set: {VEHICLE_KEY}")),
    ("planner.upper.vehicle.l_f=1", rf"key 'planner\.upper\.vehicle' cannot be set: {VEHICLE_KEY}"),
    ("planner.lower.vehicle=3", rf"key 'planner\.lower\.vehicle' cannot be set: {VEHICLE_KEY}"),
    ("planner.upper.horizon=4", (r"^--set planner\.upper\.horizon=4: key 'planner\.upper\.horizon' cannot be set: it is "
                                r"the lower level's horizon, .*: set planner\.lower\.horizon\.dts$")),
])
def test_keys_the_env_or_the_planner_sets_say_which_key_to_set(item, message, tmp_path):
    """One vehicle, one horizon (issue 10): the planner's vehicles are the env's ego and the upper
    level's horizon the lower level's, so they are no keys, and setting one names the key to set."""
    with pytest.raises(ConfigError, match=message):
        _set("left-turn", item)
    custom = tmp_path / "custom.yaml"
    custom.write_text("env: HMPCLeftTurn-v0\nplanner:\n  lower:\n    vehicle:\n      speed_max: 10\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(custom))}: key 'planner\.lower\.vehicle' cannot be set"):
        load_scenario(str(custom))
    keys = {r["key"] for r in key_rows(type(load_scenario("left-turn")))}
    assert not {k for k in keys if k.startswith(("planner.upper.vehicle", "planner.lower.vehicle"))}
    assert "planner.upper.horizon" not in keys and {"vehicle", "vehicle_overrides.speed_max"} <= keys
    # code that builds a PlannerConfig without an env still sets them
    assert PlannerConfig(upper=UpperConfig(vehicle=vehicle_preset("bmw_320i")),
                         lower=MPCCConfig(vehicle=vehicle_preset("bmw_320i"))).lower.vehicle.width == 1.61


def test_the_scenario_vehicle_is_the_one_ego_vehicle():
    cfg = _set("left-turn", "vehicle=bmw_320i", "vehicle_overrides.speed_max=10")
    assert cfg.ego_vehicle() == vehicle_preset("bmw_320i", speed_max=10.0)
    assert load_scenario("left-turn").ego_vehicle() == vehicle_preset("paper")
    # a later layer's fields go on top of an earlier one's; null gives the field back to the preset
    later = apply(cfg, {"vehicle_overrides": {"accel_max": 2.0}}, "config override")
    assert later.vehicle_overrides == {"speed_max": 10.0, "accel_max": 2.0}
    assert apply(later, {"vehicle_overrides": {"speed_max": None}}, "x").vehicle_overrides == {"accel_max": 2.0}
    # CommonRoad keeps its preset and its own keys for the speed and lateral bounds
    assert load_scenario("commonroad").vehicle == "bmw_320i"
    with pytest.raises(ConfigError, match=r"--set vehicle_overrides\.speed_max=10: key 'vehicle_overrides\.speed_max' "
                                          r"cannot be set: in a CommonRoad scenario the ego's speed bound is key 'speed_bound'"):
        _set("commonroad", "vehicle_overrides.speed_max=10")
    with pytest.raises(ConfigError, match=r"key 'vehicle_overrides\.lat_max' cannot be set: .* is key 'lat_max'"):
        _set("commonroad", "vehicle_overrides.lat_max=2")
    keys = {r["key"] for r in key_rows(type(load_scenario("commonroad")))}  # hmpc list --keys commonroad
    assert {"speed_bound", "lat_max", "vehicle_overrides.width"} <= keys
    assert not {"vehicle_overrides.speed_max", "vehicle_overrides.lat_max"} & keys


def test_the_planner_section_is_checked_with_the_scenario_ego():
    """A stop from full speed must fit in the horizon (eq. (17), Sec. 4.1.1): of the scenario's ego,
    not of the planner's default vehicle, and whichever key (vehicle or horizon) comes first."""
    two_s = "planner.lower.horizon.dts=[" + ",".join(["0.1"] * 10 + ["0.2"] * 5) + "]"
    with pytest.raises(ConfigError, match=r"must span at least a stop from full speed at brake_decel \(3\.3 s\), got 2\.00 s"):
        _set("left-turn", two_s)
    for items in ((two_s, "vehicle_overrides.speed_max=8"), ("vehicle_overrides.speed_max=8", two_s)):
        cfg = _set("left-turn", *items)
        assert cfg.planner.lower.vehicle == cfg.planner.upper.vehicle == cfg.ego_vehicle()
        assert cfg.planner.upper.horizon == pytest.approx(2.0)
    # a faster ego with the longer horizon it needs, given in one layer
    assert _set("left-turn", "vehicle_overrides.speed_max=25", "planner.lower.horizon.dts=[" + ",".join(["0.2"] * 30)
                + "]").planner.lower.vehicle.speed_max == 25.0
    with pytest.raises(ConfigError, match=r"the ego vehicle .*stop from full speed at brake_decel \(6\.0 s\), got 5\.00 s"):
        _set("left-turn", "vehicle_overrides.speed_max=30")


def test_set_errors_blame_the_item_not_the_file():
    with pytest.raises(ConfigError) as err:
        _set("left-turn", "ego_speed=3", "planner.lower.bogus=1")
    assert str(err.value).startswith("--set planner.lower.bogus=1:") and "left-turn.yaml" not in str(err.value)
    with pytest.raises(ConfigError, match=r"^--set planner\.upper\.q_min=12: planner\.upper\.q_min \(12\)"):
        _set("left-turn", "planner.upper.q_min=12")
    assert _set("left-turn", "planner.upper.q_min=12", "planner.upper.q_max=14").planner.upper.q_max == 14


def test_file_errors_name_the_path(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    with pytest.raises(ConfigError, match=f"scenario file {re.escape(str(empty))} is empty"):
        load_scenario(str(empty))
    noenv = tmp_path / "noenv.yaml"
    noenv.write_text("ego_speed: 3\n")
    with pytest.raises(ConfigError, match=rf"{re.escape(str(noenv))}: key 'env' is missing"):
        load_scenario(str(noenv))
    typo = tmp_path / "typo.yaml"
    typo.write_text("env: HMPCLeftTurn-v1\n")
    with pytest.raises(ConfigError, match=r"key 'env' = 'HMPCLeftTurn-v1' is not a registered env; did you mean "
                                          r"'HMPCLeftTurn-v0'"):
        load_scenario(str(typo))
    custom = tmp_path / "custom.yaml"
    custom.write_text("env: HMPCLeftTurn-v0\nplanner:\n  lower:\n    boundary_margin: -0.1\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(custom))}: planner\.lower\.boundary_margin"):
        load_scenario(str(custom))
    custom.write_text("env: HMPCOvertake-v0\nobstacle_s: [40, 90, 120]\n")  # checked at load, not at reset
    with pytest.raises(ConfigError, match=r"'obstacle_s' \(3 entries\) and 'obstacle_lanes' \(2\)"):
        load_scenario(str(custom))


def test_adapter_and_reward_sections_reach_the_env_and_the_policy():

    env = gym.make("HMPCSharedControl-v0", config={"adapter": {"yield_margin": 2}, "reward": {"progress": 0.0},
                                                    "planner": {"beta42": 3}})
    base = env.unwrapped
    assert base.scenario.adapter.yield_margin == 2.0 and base.scenario.planner.lower.weights.beta42 == 3.0
    env.reset(seed=0)
    *_, reward, _, _, _ = env.step([0.0, 0.0])[:2], *env.step([0.0, 0.0])[1:]
    assert reward == 0.0  # progress weighted 0, no collision, on the road
    policy = policy_for(env)
    assert policy.planner.config.lower.weights.beta42 == 3.0
    assert policy.resets[0].__self__.config.yield_margin == 2.0


def test_cli_catches_its_own_errors_only(capsys, monkeypatch):
    assert main(["eval", "left-turn", "--controller", "human", "--set", "planner.lower.horizon=3"]) == 2
    assert "--set planner.lower.horizon=3: key 'planner.lower.horizon'" in capsys.readouterr().err

    def boom(*args, **kwargs):
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr("hmpc_env.cli._env_and_controller", boom)
    with pytest.raises(ValueError, match="a bug"):
        main(["eval", "left-turn"])


def test_list_keys_shows_types_defaults_ranges_and_planner_keys(capsys):
    assert main(["list", "--keys", "left-turn"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("planner.blend_lambda "))
    assert "float" in line and "0.5" in line and "[0, 1]" in line and "lambda" in line
    line = next(x for x in out.splitlines() if x.startswith("planner.lower.solver.backend "))
    assert "rti" in line and "sqp | rti | ipopt" in line
    line = next(x for x in out.splitlines() if x.startswith("oncoming_speed "))
    assert "[0, 16.67]" in line and "oncoming vehicle" in line
    assert "adapter.yield_margin" in out and "reward.offroad" in out


NUMBER = re.compile(r"(int|float|list\[(\d+ x )?(int|float)\])( \| null)?")


def test_every_number_key_has_a_range():
    """`hmpc list --keys` shows a range for every number of every scenario (planner, adapter,
    vehicle, reward, ...): each is a documented bound, not an unchecked float."""
    for name in scenario_names():
        if name.startswith("map-"):
            continue
        rows = key_rows(type(load_scenario(name)))
        unranged = [r["key"] for r in rows if NUMBER.fullmatch(r["type"]) and not r["range"]]
        assert not unranged, (name, unranged)
    rows = {r["key"]: r for r in key_rows(type(load_scenario("left-turn")))}
    assert rows["planner.upper.q_min"]["range"] == "[1, inf)"
    assert rows["planner.lower.boundary_margin"]["range"] == "[0, 1)"
    assert rows["vehicle_overrides.accel_min"]["range"] == "[-20, 0)"
    assert rows["planner.lower.horizon.dts"]["range"] == "(0, inf)"


def test_readme_key_table_is_current(capsys):
    text = README.read_text()
    assert README_BEGIN in text and README_END in text
    table = text.split(README_BEGIN, 1)[1].split(README_END, 1)[0].strip()
    assert table == readme_table(), "README's key table is stale: run `python -m hmpc_env.config README.md`"
    assert main(["list", "--keys", "--markdown"]) == 0
    assert capsys.readouterr().out.strip() == readme_table()


def test_every_packaged_scenario_loads():
    for name in scenario_names():
        if name.startswith("map-"):
            continue  # the maps need ../shared/maps; their keys are checked at load all the same
        load_scenario(name)


# ---- fuzz: a few hundred mutated values, never a traceback from deep inside ------------------------
def _leaves(obj, prefix=()):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from _leaves(value, prefix + (f.name,))
        else:
            yield prefix + (f.name,), value


def _garbage(rng: random.Random, value):
    kinds = [
        lambda: "".join(rng.choice("abcxyz_-.") for _ in range(rng.randint(0, 6))),
        lambda: rng.choice([None, True, False, [], {}, [1, "a"], {"x": {"y": 1}}, "1e6", ".inf", "nan"]),
        lambda: rng.choice([-1e12, -1.0, 0, 0.0, 1e-12, 1e12, float("inf"), float("-inf"), float("nan"), 3, 2.5]),
        lambda: [rng.uniform(-5, 5) for _ in range(rng.randint(0, 4))],
    ]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        kinds.append(lambda: value * rng.choice([-1, 0, 0.5, 2, 1e3, 1e9]))
    return rng.choice(kinds)()


def _typo(rng: random.Random, name: str) -> str:
    k = rng.randrange(len(name))
    return name[:k] + rng.choice("aeiouxz_") + name[k + 1:]


def _nest(path, value):
    out = value
    for part in reversed(path):
        out = {part: out}
    return out


@pytest.mark.parametrize("scenario", ["left-turn", "overtake"])
def test_fuzzed_values_fail_as_config_errors_naming_the_key(scenario):
    rng = random.Random(10 + len(scenario))
    base = load_scenario(scenario)
    leaves = list(_leaves(base))
    failures = accepted = 0
    for _ in range(200):
        path, value = rng.choice(leaves)
        mode = rng.random()
        if mode < 0.15:  # a typo in the key
            path = path[:-1] + (_typo(rng, path[-1]),)
            new = value
        elif mode < 0.25:  # garbage where a section is
            path = path[:-1] if len(path) > 1 else path
            new = _garbage(rng, None)
        else:
            new = _garbage(rng, value)
        try:
            apply(base, _nest(path, new), "fuzz")
        except ConfigError as err:
            failures += 1
            text = str(err)
            assert text.startswith("fuzz: "), text
            named = [".".join(path[:k]) for k in range(len(path), 0, -1)]
            assert any(n in text for n in named) or path[-1] in text, (path, new, text)
        else:
            accepted += 1
    assert failures > 120 and accepted > 0


def test_a_valid_config_builds_the_planner_config_unchanged():
    assert load_scenario("left-turn").planner == PlannerConfig()
