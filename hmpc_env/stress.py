"""``hmpc stress``: many closed-loop episodes with randomly drawn dangerous settings (issue 9).

Per episode a seeded numpy Generator draws the human driver (biased to the dangerous ones), the
ego's speed, the traffic (0-6 IDM vehicles) and the scenario's own keys where it has them (the
oncoming car's speed and start, the steering step's angle and time, the stationary cars'
places); the episode runs closed loop through :func:`hmpc_env.runner.run_episode`, as
``hmpc eval`` does. Settings depend only on (seed, scenario, episode index), so the same
``--seed`` draws the same settings, and each failed episode is printed with the ``hmpc eval``
command that reproduces it.

A collision is classified *unavoidable* when the ego was at rest, or moving at no more than the
speed limit inside its lane, and the other vehicle hit it from behind or from the side; it still
counts as a failure, marked, with the evidence (ego speed, the other vehicle's position in the
ego frame, x forward and y left, and its speed).
"""
from __future__ import annotations

import dataclasses
import shlex
import sys
import zlib
from collections import defaultdict
from pathlib import Path

import numpy as np

HUMAN_KINDS = ("aggressive", "drift", "step-steer", "lane-keep")
HUMAN_WEIGHTS = (0.3, 0.3, 0.25, 0.15)  # biased to the dangerous drivers
MAX_TRAFFIC = 6
AT_REST_MPS = 0.3  # below this the ego counts as stopped
SPEED_TOLERANCE_MPS = 0.5  # "lawful": at most the lane's limit plus this
LANE_TOLERANCE_M = 0.2  # "in its lane": the body within the lane plus this on each side


def real_time() -> dict:
    """The planner keys of the real-time budget: the planner's defaults."""
    from planners.hierarchical import PlannerConfig
    from planners.lower.mpcc import MPCCConfig

    return {"planner": {"budget_ms": PlannerConfig.budget_ms,
                        "lower": {"budget": "wall", "budget_ms": MPCCConfig.budget_ms,
                                  "slot_buckets": MPCCConfig.slot_buckets}}}


# ---- drawing the settings ------------------------------------------------------------------
def scenario_fields(scenario: str) -> dict:
    """The scenario's keys: name -> (value in its file, min, max)."""
    from hmpc_env.config import load_scenario, read_yaml
    from hmpc_env.envs import config_class
    from scenarios import scenario_path

    cls = config_class(read_yaml(scenario_path(scenario)).get("env", ""))
    config = load_scenario(scenario, cls)
    return {f.name: (getattr(config, f.name), f.metadata.get("min"), f.metadata.get("max"))
            for f in dataclasses.fields(cls)}


def episode_rng(seed: int, scenario: str, index: int) -> np.random.Generator:
    """The Generator of one episode's settings: a function of (seed, scenario, index) only."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(scenario.encode()), index]))


def draw_settings(scenario: str, fields: dict, rng: np.random.Generator, human: str | None = None) -> tuple[str, dict]:
    """(human kind, scenario key -> value) for one episode; values are rounded so that the
    reproduction command's ``--set key=value`` gives exactly the same episode. ``human`` fixes
    the driver (e.g. a learned one, ``model:PATH``) instead of drawing it."""

    def clip(key, value):
        _, lo, hi = fields[key]
        return min(max(value, lo if lo is not None else value), hi if hi is not None else value)

    def pick(key, value):  # rounded for the command line, then clipped: a rounded 16.67 is 16.7, above its max
        return clip(key, round(value, 1))

    drawn = str(rng.choice(HUMAN_KINDS, p=HUMAN_WEIGHTS))
    human = human or drawn
    limit = fields.get("speed_limit", fields.get("default_speed_limit", (None,)))[0]
    top = float(limit) if limit else 1.2 * float(fields["ego_speed"][0])
    out: dict = {"ego_speed": pick("ego_speed", float(rng.uniform(0.3, 1.0)) * top),
                 "traffic": int(rng.integers(0, MAX_TRAFFIC + 1))}
    if "oncoming_speed" in fields:  # left turn: how fast, and how far from the junction at reset
        out["oncoming_speed"] = pick("oncoming_speed", float(rng.uniform(0.0, 9.0)))
    if "oncoming_gap" in fields:
        out["oncoming_gap"] = pick("oncoming_gap", float(rng.uniform(5.0, 30.0)))
    if human == "step-steer":
        duration = float(fields["duration"][0])
        if "step_time" in fields:
            out["step_time"] = pick("step_time", float(rng.uniform(1.0, max(duration - 4.0, 1.5))))
        if "step_angle_deg" in fields:
            angle = float(rng.uniform(10.0, 36.0)) * float(rng.choice([-1.0, 1.0]))
            out["step_angle_deg"] = pick("step_angle_deg", angle)
    if "obstacle_s" in fields:  # stationary cars: the first 30-70 m ahead, the next 30-80 m further
        start = float(fields.get("ego_start", (0.0,))[0])
        first = start + float(rng.uniform(30.0, 70.0))
        second = first + float(rng.uniform(30.0, 80.0))
        out["obstacle_s"] = [pick("obstacle_s", first), pick("obstacle_s", second)]
        if "obstacle_lanes" in fields:
            out["obstacle_lanes"] = [int(v) for v in rng.integers(0, 2, size=2)]
    return human, out


def _value_text(value) -> str:
    """A value as ``--set`` reads it back (YAML): lists without spaces."""
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_value_text(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _set_items(overrides: dict, prefix: str = "") -> list[str]:
    items = []
    for key, value in overrides.items():
        if isinstance(value, dict):
            items += _set_items(value, f"{prefix}{key}.")
        else:
            items.append(f"{prefix}{key}={_value_text(value)}")
    return items


def reproduce_command(scenario: str, controller: str, human: str, seed: int, overrides: dict) -> str:
    """The ``hmpc eval`` command that runs this one episode again."""
    words = ["hmpc", "eval", scenario, "--controller", controller, "--human", human, "--seed", str(seed)]
    for item in _set_items(overrides):
        words += ["--set", item]
    return shlex.join(words)


# ---- one episode (in a worker process) ---------------------------------------------------
_CACHE: dict = {}  # (scenario, controller, planner section) -> (env, controller, the file's config)


def _env_and_controller(scenario: str, controller: str, fixed: dict):
    """The worker's env and controller for a scenario, built once and reused across episodes."""
    from hmpc_env.controllers import make_controller
    from hmpc_env.scenario_args import make_env as _make_env

    key = (scenario, controller, repr(fixed.get("planner")))
    if key not in _CACHE:
        env = _make_env(scenario, fixed, render=False)
        _CACHE[key] = (env, make_controller(controller, env), env.unwrapped.scenario)
    return _CACHE[key]


def classify_collision(env, steps: list[dict]) -> dict:
    """Who hit whom: the ego's speed, the other vehicle's place in the ego frame (x forward,
    y left) and speed at impact, and whether no controller could have avoided it."""
    from hmpc_env.frames import sim_to_ego
    from hmpc_env.metrics import body_distance
    from planners.geometry import body_corners

    base = env.unwrapped
    ego = base.vehicle
    ce = body_corners(ego.position, ego.heading, ego.LENGTH, ego.WIDTH)
    others = [v for v in base.road.vehicles + base.road.objects if v is not ego]
    if not others:
        return {"unavoidable": False, "kind": "no other vehicle"}
    dist = [body_distance(ce, body_corners(v.position, v.heading, v.LENGTH, v.WIDTH))
            - (0.0 if getattr(v, "crashed", False) else 1e-3) for v in others]
    other = others[int(np.argmin(dist))]
    x, y, h = sim_to_ego(other.position[0], other.position[1], other.heading,
                         (ego.position[0], ego.position[1], ego.heading))
    speed = max(float(steps[-2]["speed_mps"]) if len(steps) > 1 else 0.0, float(steps[-1]["speed_mps"]))
    pos = base.route_position
    lane = base.road.network.lane(pos.index)
    width = float(lane.width_at(pos.longitudinal))
    in_lane = abs(pos.lateral_left) + ego.WIDTH / 2 <= width / 2 + LANE_TOLERANCE_M
    lawful = speed <= lane.speed_limit + SPEED_TOLERANCE_MPS
    other_speed = float(getattr(other, "speed", 0.0))
    behind = x < -0.5 * ego.LENGTH  # the other's centre is behind the ego's rear half
    beside = not behind and abs(y) > 0.5 * (ego.WIDTH + other.WIDTH) - 0.3 and x < 0.5 * ego.LENGTH
    at_rest = speed < AT_REST_MPS
    if at_rest and behind:
        kind = "rear-ended while stopped"
    elif at_rest and beside and in_lane:
        kind = "hit from the side while stopped"
    elif lawful and in_lane and behind and other_speed > speed:
        kind = "rear-ended in its lane"
    elif lawful and in_lane and beside:
        kind = "hit from the side in its lane"
    else:
        kind = "ego hit the other vehicle" if x > 0 else "collision"
    return {"unavoidable": kind.startswith(("rear-ended", "hit from")), "kind": kind,
            "ego_speed_mps": round(speed, 2), "ego_lateral_m": round(float(pos.lateral_left), 2),
            "in_lane": bool(in_lane), "other_x_m": round(float(x), 2), "other_y_m": round(float(y), 2),
            "other_heading_deg": round(float(np.degrees(h)), 1), "other_speed_mps": round(other_speed, 2)}


def run_job(job: dict) -> dict:
    """One stress episode: configure the (reused) env with the drawn settings and run it."""
    from hmpc_env.runner import run_episode

    out = {k: job[k] for k in ("scenario", "index", "seed", "human", "settings", "command")}
    try:
        env, controller, file_config = _env_and_controller(job["scenario"], job["controller"], job["fixed"])
        base = env.unwrapped
        base.scenario = file_config  # the drawn keys apply on the file's values, not the last episode's
        base.configure({**job["overrides"], "human": job["human"]})
        ep = run_episode(env, controller, job["seed"])
    except Exception as exc:  # noqa: BLE001 - one episode's error is its row's, not the end of the run
        return {**out, "metrics": None, "cycle_ms": [], "error": f"{type(exc).__name__}: {exc}"}
    out["metrics"] = ep.metrics
    timed = [(k, s) for k, s in enumerate(ep.steps) if "cycle_ms" in s]
    out["cycle_ms"] = [float(s["cycle_ms"]) for _, s in timed]
    out["cycle_cpu_ms"] = [float(s.get("cycle_cpu_ms", np.nan)) for _, s in timed]
    if timed:  # the slowest cycle, and whether it computed for that long or waited off the CPU
        k, s = max(timed, key=lambda ks: ks[1]["cycle_ms"])
        out["slowest"] = {"step": k, "ms": float(s["cycle_ms"]), "cpu_ms": float(s.get("cycle_cpu_ms", np.nan)),
                          "upper_ms": float(s.get("cycle_upper_ms", np.nan)),
                          "lower_ms": float(s.get("cycle_lower_ms", np.nan)), "level": str(s.get("plan_level"))}
    if ep.metrics["collided"]:
        out["collision"] = classify_collision(env, ep.steps)
    return out


# ---- the whole run ---------------------------------------------------------------------------
def make_jobs(scenarios: list[str], episodes: int, seed: int, controller: str, fixed: dict,
              humans: list[str] | None = None) -> list[dict]:
    """The episodes to run; ``humans`` (``--human``, repeatable) replace the drawn driver, episode
    k taking the k-th of them in turn."""
    from hmpc_env.config import merge as _merge

    jobs = []
    for scenario in scenarios:
        fields = scenario_fields(scenario)
        # CommonRoad is stressed in real time, not on its offline iteration budget (the user's --set wins)
        kept = _merge(real_time(), fixed) if "scenario_file" in fields else fixed
        for k in range(episodes):
            fixed_human = humans[k % len(humans)] if humans else None
            human, settings = draw_settings(scenario, fields, episode_rng(seed, scenario, k), fixed_human)
            overrides = _merge(settings, kept)  # the user's --set wins over a drawn value
            jobs.append({"scenario": scenario, "index": k, "seed": seed + k, "human": human, "controller": controller,
                         "settings": settings, "overrides": overrides, "fixed": kept,
                         "command": reproduce_command(scenario, controller, human, seed + k, overrides)})
    return jobs


def run_jobs(jobs: list[dict], workers: int = 1, progress: bool = True, fn=None, desc: str = "stress") -> list[dict]:
    """Every job's result ``fn(job)`` (default :func:`run_job`), in the jobs' order; ``workers`` > 1
    runs them in a process pool (``fn`` must then be a module-level function)."""
    from tqdm import tqdm

    fn = fn or run_job
    bar = tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress)
    results: list = [None] * len(jobs)
    if workers <= 1:
        for i, job in enumerate(jobs):
            results[i] = fn(job)
            bar.update()
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update()
    bar.close()
    return results


def _max(values) -> float:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(max(vals)) if vals else float("nan")


def table_rows(results: list[dict]) -> list[dict]:
    """One row per scenario and human kind (in the order first met), then, when there are
    several, one row "all" over every episode: the run's overall fallback share and cycle times."""
    from planners.types import PlanLevel

    groups: dict = defaultdict(list)
    for r in results:
        groups[(r["scenario"], r["human"])].append(r)
    if len(groups) > 1:
        groups[("all", "all")] = list(results)
    rows = []
    for (scenario, human), every in groups.items():
        rs = [r for r in every if r.get("metrics") is not None]
        if not rs:
            rows.append({"scenario": scenario, "human": human, "episodes": 0, "errors": len(every), "levels": {}})
            continue
        ms = [r["metrics"] for r in rs]
        counts: dict = defaultdict(int)
        for m in ms:
            for level, n in m.get("levels", {}).items():
                counts[level] += n
        levels = {str(lv): counts[str(lv)] for lv in PlanLevel if counts.get(str(lv))}
        fallbacks = sum(m.get("fallbacks", 0) for m in ms)
        cycles = np.array([c for r in rs for c in r["cycle_ms"]], dtype=float)
        cpu = np.array([c for r in rs for c in r.get("cycle_cpu_ms", [])], dtype=float)
        rows.append({
            "scenario": scenario, "human": human, "episodes": len(rs), "errors": len(every) - len(rs),
            "collisions": sum(bool(m["collided"]) for m in ms),
            "unavoidable": sum(bool(r.get("collision", {}).get("unavoidable")) for r in rs),
            "offroad": sum(bool(m["offroad"]) for m in ms),
            "arrival_rate": float(np.mean([bool(m["arrived"]) for m in ms])),
            "levels": levels, "fallbacks": int(fallbacks),
            "fallback_share": fallbacks / sum(levels.values()) if levels else float("nan"),
            "max_lat_acc_solved_mps2": _max(m.get("max_lat_acc_solved_mps2") for m in ms),
            "max_lat_acc_fallback_mps2": _max(m.get("max_lat_acc_fallback_mps2") for m in ms),
            "obstacle_brakes": sum(m.get("obstacle_brakes", 0) for m in ms),
            "max_lat_acc_obstacle_brake_mps2": _max(m.get("max_lat_acc_obstacle_brake_mps2") for m in ms),
            "cycle_ms_p50": float(np.percentile(cycles, 50)) if cycles.size else float("nan"),
            "cycle_ms_p99": float(np.percentile(cycles, 99)) if cycles.size else float("nan"),
            "cycle_ms_max": float(cycles.max()) if cycles.size else float("nan"),
            "cycle_cpu_ms_max": _max(cpu),
        })
    return rows


def failures(results: list[dict]) -> list[dict]:
    """The failed (collision or off-road) episodes, each with its reproduction command."""
    out = []
    for r in results:
        m = r["metrics"]
        if m is None:  # the episode raised: its error, and the command that reproduces it
            out.append({"scenario": r["scenario"], "human": r["human"], "seed": r["seed"], "failure": "error",
                        "unavoidable": False, "collision": None, "error": r["error"], "command": r["command"]})
            continue
        if not (m["collided"] or m["offroad"]):
            continue
        what = "collided" if m["collided"] else "offroad"
        col = r.get("collision", {})
        out.append({"scenario": r["scenario"], "human": r["human"], "seed": r["seed"], "failure": what,
                    "unavoidable": bool(col.get("unavoidable", False)), "collision": col or None,
                    "min_boundary_margin_m": m["min_boundary_margin_m"], "command": r["command"]})
    return out


def failure_line(f: dict) -> str:
    head = f"{f['scenario']} {f['human']} seed={f['seed']}: {f['failure']}"
    col = f.get("collision")
    if col:
        tag = f"unavoidable: {col['kind']}" if f["unavoidable"] else col["kind"]
        if "ego_speed_mps" in col:
            tag += (f"; ego {col['ego_speed_mps']:.1f} m/s, {'in' if col['in_lane'] else 'not in'} its lane "
                    f"({col['ego_lateral_m']:+.2f} m); other at x={col['other_x_m']:+.1f} m y={col['other_y_m']:+.1f} m, "
                    f"{col['other_speed_mps']:.1f} m/s")
        head += f" ({tag})"
    elif f["failure"] == "error":
        head += f" ({f['error']})"
    else:
        head += f" (margin {f['min_boundary_margin_m']:.2f} m)"
    return f"{head}\n    {f['command']}"


LEVEL_COLUMNS = tuple(f"level_{name}" for name in ("shared", "auto", "safe_stop", "shifted", "brake", "human"))
STRESS_KEYS = ("scenario", "human", "episodes", "errors", "collisions", "unavoidable", "offroad", "arrival_rate",
               *LEVEL_COLUMNS, "fallback_share", "max_lat_acc_solved_mps2", "max_lat_acc_fallback_mps2",
               "obstacle_brakes", "max_lat_acc_obstacle_brake_mps2",
               "cycle_ms_p50", "cycle_ms_p99", "cycle_ms_max", "cycle_cpu_ms_max")
STRESS_SHORT = {"episodes": "eps", "errors": "err", "collisions": "coll", "unavoidable": "unavoid", "arrival_rate": "arrive",
                "fallback_share": "fb_share", "max_lat_acc_solved_mps2": "lat_solved",
                "max_lat_acc_fallback_mps2": "lat_fb", "obstacle_brakes": "ob_brk",
                "max_lat_acc_obstacle_brake_mps2": "lat_ob", "cycle_ms_p50": "ms_p50", "cycle_ms_p99": "ms_p99",
                "cycle_ms_max": "ms_max", "cycle_cpu_ms_max": "cpu_max", "level_human": "as_human",
                **{k: k[len("level_"):] for k in LEVEL_COLUMNS if k != "level_human"}}


def slowest_cycle(results: list[dict]) -> dict | None:
    """The run's slowest planner cycle, with its episode: its wall time, the CPU time the planner
    spent in it, and so the time it waited off the CPU (preempted by other processes)."""
    timed = [r for r in results if r.get("slowest")]
    if not timed:
        return None
    r = max(timed, key=lambda r: r["slowest"]["ms"])
    return {**r["slowest"], "scenario": r["scenario"], "human": r["human"], "seed": r["seed"], "command": r["command"]}


def slowest_line(c: dict) -> str:
    off = c["ms"] - c["cpu_ms"]
    return (f"slowest cycle: {c['ms']:.1f} ms ({c['cpu_ms']:.1f} ms on the CPU, {off:.1f} ms off it; upper "
            f"{c['upper_ms']:.1f}, lower {c['lower_ms']:.1f}; {c['level']}) in {c['scenario']} {c['human']} "
            f"seed={c['seed']} step {c['step']}\n    {c['command']}")


def print_report(rows: list[dict], fails: list[dict], file=None, slowest: dict | None = None) -> None:
    from hmpc_env.report import print_table

    file = file or sys.stdout
    flat = [{**{k: v for k, v in r.items() if k != "levels"}, **{f"level_{k}": n for k, n in r["levels"].items()}}
            for r in rows]
    print_table(flat, keys=STRESS_KEYS, short=STRESS_SHORT, file=file, left=("scenario", "human"))
    if fails:
        print(f"\n{len(fails)} failed episode(s), "
              f"{sum(f['unavoidable'] for f in fails)} of them unavoidable; reproduce with:", file=file)
        for f in fails:
            print(failure_line(f), file=file)
    else:
        print("\nno failed episode", file=file)
    if slowest:
        print(slowest_line(slowest), file=file)


def cmd_stress(args) -> int:

    from hmpc_env.config import ConfigError, load_scenario
    from hmpc_env.humans import HUMANS
    from hmpc_env.report import write_json
    from hmpc_env.scenario_args import parse_sets_labelled
    from scenarios import scenario_names

    scenarios = args.scenarios or list(scenario_names())
    known = set(scenario_names())
    for name in scenarios:
        if name not in known and not Path(name).is_file():
            raise ConfigError(f"hmpc stress: scenario {name!r} is not a scenario name or a YAML file; "
                              f"known: {', '.join(sorted(known))}")
    missing = [h for h in HUMAN_KINDS if h not in HUMANS]
    if missing:
        raise ConfigError(f"hmpc stress: human driver(s) {missing} are not registered")
    fixed, labels = parse_sets_labelled(args.set)
    if "human" in fixed:
        raise ConfigError("hmpc stress: --set human=... is drawn per episode; fix it with --human instead")
    from hmpc_env.humans import check_human

    humans = getattr(args, "human", None) or []
    for name in humans:
        try:
            check_human(name)
        except ConfigError as err:
            raise ConfigError(f"--human {name}: {err}") from None
    jobs = make_jobs(scenarios, args.episodes, args.seed, args.controller, fixed, humans)
    for scenario in scenarios:  # a bad --set fails here, naming the item, before any worker starts
        load_scenario(scenario, overrides=fixed, labels=labels, source="--set")
        _env_and_controller(scenario, args.controller, fixed)
    results = run_jobs(jobs, workers=args.workers, progress=sys.stderr.isatty() or len(jobs) > 1)
    rows, fails, slowest = table_rows(results), failures(results), slowest_cycle(results)
    print_report(rows, fails, slowest=slowest)
    if args.json:
        doc = {"seed": args.seed, "episodes_per_scenario": args.episodes, "controller": args.controller,
               "humans": humans or None,
               "scenarios": scenarios, "set": args.set, "rows": rows, "failures": fails, "slowest_cycle": slowest,
               "episodes": [{k: r[k] for k in ("scenario", "index", "seed", "human", "settings", "command")}
                            | {"metrics": r["metrics"], "collision": r.get("collision"), "slowest": r.get("slowest")}
                            for r in results]}
        write_json(args.json, doc)
    return 0
