"""`hmpc stress` (issue 9): drawn settings, the table, and the failure lines' reproduction commands."""
import json
import shlex

import numpy as np
import pytest

from hmpc_env.cli import build_parser, main, parse_sets
from hmpc_env.config import ConfigError
from hmpc_env.stress import (
    HUMAN_KINDS,
    draw_settings,
    episode_rng,
    failures,
    make_jobs,
    reproduce_command,
    run_job,
    scenario_fields,
    table_rows,
)
from scenarios import scenario_names

ROW_KEYS = {"scenario", "human", "episodes", "collisions", "unavoidable", "offroad", "arrival_rate", "levels",
            "fallbacks", "fallback_share", "max_lat_acc_solved_mps2", "max_lat_acc_fallback_mps2", "cycle_ms_p50",
            "cycle_ms_p99", "cycle_ms_max"}


def test_same_seed_draws_the_same_settings_and_another_seed_others():
    jobs = make_jobs(["left-turn", "overtake", "shared-control"], 20, 11, "hmpc", {})
    again = make_jobs(["shared-control", "overtake", "left-turn"], 20, 11, "hmpc", {})
    key = {(j["scenario"], j["index"]): (j["human"], j["settings"], j["command"]) for j in jobs}
    assert key == {(j["scenario"], j["index"]): (j["human"], j["settings"], j["command"]) for j in again}
    other = make_jobs(["left-turn", "overtake", "shared-control"], 20, 12, "hmpc", {})
    assert [j["settings"] for j in other] != [j["settings"] for j in jobs]
    assert {j["human"] for j in jobs} <= set(HUMAN_KINDS) and len({j["human"] for j in jobs}) >= 3
    for j in jobs:
        assert 0 <= j["settings"]["traffic"] <= 6 and j["settings"]["ego_speed"] > 0
        assert j["seed"] == 11 + j["index"]
    left = [j["settings"] for j in jobs if j["scenario"] == "left-turn"]
    assert all("oncoming_speed" in s and "oncoming_gap" in s for s in left)
    assert all(len(j["settings"]["obstacle_s"]) == 2 for j in jobs if j["scenario"] == "overtake")
    steps = [j["settings"] for j in jobs if j["scenario"] == "shared-control" and j["human"] == "step-steer"]
    assert steps and all(-36 <= s["step_angle_deg"] <= 36 and "step_time" in s for s in steps)


def test_drawn_settings_stay_inside_every_scenarios_key_ranges():
    from hmpc_env.cli import _make_env

    for scenario in ("grid", "map-e6mini", "multi-lane"):
        fields = scenario_fields(scenario)
        for k in range(3):
            human, settings = draw_settings(scenario, fields, episode_rng(0, scenario, k))
            env = _make_env(scenario, {**settings, "human": human}, render=False)  # raises on a bad value
            assert env.unwrapped.scenario.human == human
    # the extreme draws of every range, against the config layer's bounds (no env): a drawn 16.67
    # m/s rounded to 16.7, above ego_speed's maximum, once ended a 98-episode stress run
    from hmpc_env.config import load_scenario

    class Extreme:  # a Generator that always draws the top (or the bottom) of each range
        def __init__(self, top):
            self.top = top

        def uniform(self, lo, hi):
            return hi if self.top else lo

        def integers(self, lo, hi, size=None):
            v = hi - 1 if self.top else lo
            return np.full(size, v) if size else v

        def choice(self, options, p=None):
            return options[-1 if self.top else 0]

    for scenario in scenario_names():
        fields = scenario_fields(scenario)
        for top in (True, False):
            for human in HUMAN_KINDS:
                _, settings = draw_settings(scenario, fields, Extreme(top), human)
                load_scenario(scenario, overrides=settings)


def test_an_episode_that_raises_is_a_row_not_the_end_of_the_run():
    job = make_jobs(["shared-control"], 1, 0, "hmpc", {"duration": 1})[0]
    job["overrides"] = {**job["overrides"], "ego_speed": "fast"}  # fails in the worker's configure
    out = run_job(job)
    assert out["metrics"] is None and "ego_speed" in out["error"]
    rows, fails = table_rows([out]), failures([out])
    assert rows[0]["errors"] == 1 and rows[0]["episodes"] == 0
    assert fails[0]["failure"] == "error" and fails[0]["command"].startswith("hmpc eval shared-control")


def test_reproduction_command_parses_and_names_every_setting():
    overrides = {"ego_speed": 4.2, "traffic": 3, "obstacle_s": [52.5, 110.0], "obstacle_lanes": [1, 0],
                 "planner": {"lower": {"solver": {"backend": "sqp"}}}}
    cmd = reproduce_command("overtake", "hmpc", "drift", 1003, overrides)
    words = shlex.split(cmd)
    assert words[:3] == ["hmpc", "eval", "overtake"]
    args = build_parser().parse_args(words[1:])
    assert (args.scenario, args.controller, args.human, args.seed) == ("overtake", "hmpc", "drift", 1003)
    assert parse_sets(args.set) == overrides


def test_small_stress_run_prints_and_writes_the_table(tmp_path, capsys):
    out = tmp_path / "stress.json"
    rc = main(["stress", "shared-control", "left-turn", "--episodes", "2", "--seed", "3", "--set", "duration=2",
               "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    head = text.splitlines()[0].split()
    assert head[:8] == ["scenario", "human", "eps", "err", "coll", "unavoid", "offroad", "arrive"]
    assert {"fb_share", "lat_solved", "lat_fb", "ms_p50", "ms_p99", "ms_max"} <= set(head)
    doc = json.loads(out.read_text())  # strict JSON: NaN would not parse with the default hook either way
    assert doc["seed"] == 3 and doc["scenarios"] == ["shared-control", "left-turn"]
    *rows, total = doc["rows"]
    assert sum(r["episodes"] for r in rows) == 4 and len(doc["episodes"]) == 4
    # the last row totals the run: every episode, every cycle
    assert (total["scenario"], total["human"], total["episodes"]) == ("all", "all", 4)
    assert sum(total["levels"].values()) == sum(sum(r["levels"].values()) for r in rows)
    assert total["fallbacks"] == sum(r["fallbacks"] for r in rows)
    for row in rows:
        assert ROW_KEYS <= set(row), ROW_KEYS - set(row)
        assert row["scenario"] in ("shared-control", "left-turn") and row["human"] in HUMAN_KINDS
        assert sum(row["levels"].values()) > 0 and row["cycle_ms_p50"] > 0
    for ep in doc["episodes"]:
        args = build_parser().parse_args(shlex.split(ep["command"])[1:])
        assert args.seed == ep["seed"] and args.human == ep["human"]
        sets = parse_sets(args.set)
        assert sets["duration"] == 2 and all(sets[k] == v for k, v in ep["settings"].items())
        assert ep["metrics"]["steps"] <= 20
    for f in doc["failures"]:
        assert f["command"].startswith("hmpc eval ") and f["failure"] in ("collided", "offroad")
    # the slowest cycle names its episode and step, and how much of it was computing (not preempted)
    slow = doc["slowest_cycle"]
    assert slow["ms"] == max(r["cycle_ms_max"] for r in rows) and 0 < slow["cpu_ms"] <= slow["ms"] * 1.05 + 0.5
    assert "slowest cycle:" in text and slow["command"] in text


def test_bad_stress_input_names_the_flag(capsys):
    assert main(["stress", "no-such-scenario", "--episodes", "1"]) == 2
    assert "no-such-scenario" in capsys.readouterr().err
    assert main(["stress", "left-turn", "--episodes", "1", "--set", "oncomming_speed=3"]) == 2
    assert "oncomming_speed" in capsys.readouterr().err
    assert main(["stress", "left-turn", "--set", "human=drift"]) == 2
    assert "human" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["stress", "left-turn", "--workers", "0"])
    assert "--workers" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        parse_sets(["duration"])


def test_collision_classes_from_real_impacts():
    from hmpc_env.cli import _make_env
    from hmpc_env.runner import HumanController, run_episode
    from hmpc_env.stress import classify_collision
    from hmpc_env.vehicles import ConstantSpeedVehicle

    # the ego waits at rest in its lane; a car that keeps 6 m/s comes from behind
    env = _make_env("shared-control", {"ego_speed": 0.0, "human": "lane-keep", "duration": 4.0}, render=False)
    obs, info = env.reset(seed=0)
    env.unwrapped._add_vehicle(ConstantSpeedVehicle, ("start", "end", 0), 1.0, 6.0)
    steps = []
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(info["human_action"])
        steps.append(info)
        if terminated or truncated:
            break
    assert info["collided"]
    col = classify_collision(env, steps)
    assert col["unavoidable"] and col["kind"] == "rear-ended while stopped", col
    assert col["other_x_m"] < 0 and col["ego_speed_mps"] < 0.3 and col["in_lane"]

    # the human alone drives into a stationary car ahead: the ego hit it, nothing unavoidable
    env = _make_env("overtake", {"obstacle_lanes": [1, 1], "traffic": 0}, render=False)
    ep = run_episode(env, HumanController(), seed=0)
    assert ep.metrics["collided"]
    col = classify_collision(env, ep.steps)
    assert not col["unavoidable"] and col["kind"] == "ego hit the other vehicle" and col["other_x_m"] > 0, col
