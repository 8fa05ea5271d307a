"""``hmpc tune``: search planner (or scenario) keys with Optuna for the best mean of a metric
over seeds and humans, subject to constraints, on the sweep's task runner, backends and store.

    hmpc tune left-turn --trials 30 --objective intervention --constraint collided=0,offroad=0 \\
        --human lane-keep,drift --episodes 3 --workers 2 --out out/tune

Each trial is one point: its episodes (scenarios x humans x seeds) run on the backend and go to
the store (``--out DIR``, read like a sweep's, the trial number as ``point``). The objective is
the trial's mean of the metric; each ``--constraint KEY=V`` (or ``KEY<=V``, ``KEY>=V``) bounds the
trial's mean of KEY (for collided / offroad: the rate), and an episode that raised makes the
trial infeasible. The constraints go to Optuna's sampler (``Trial.set_constraint``, which TPE reads) and the
best trial is the best feasible one. The study lives in ``--storage`` (default
``sqlite:///DIR/optuna.db``): the same command again continues it up to ``--trials`` finished
trials; a trial cut short by a kill is marked failed and its point tried again first, so its
finished episodes are reused from the store.
"""
from __future__ import annotations

import argparse
import math
import sys
from datetime import datetime, timezone

from hmpc_env.errors import ConfigError
from hmpc_env.scenario_args import positive_int
from hmpc_env.sweep.cli import add_run_arguments

# Table 2's betas around the paper's values (1, 1, 0.25, 6), when no --range is given
DEFAULT_RANGES = ("planner.beta41=0.1:10:log", "planner.beta42=0.1:10:log", "planner.beta5=0.02:1:log",
                  "planner.beta6=0.5:30:log")
ALIASES = {"intervention": "intervention_steer_mean_deg", "intervention_accel": "intervention_accel_mean",
           "margin": "min_boundary_margin_m", "clearance": "min_clearance_m", "speed": "mean_speed_mps",
           "jerk": "jerk_rms", "time": "time_to_goal_s"}


def register(sub) -> None:
    p = sub.add_parser("tune", help="search the betas with Optuna for the least intervention (or another metric) "
                                    "subject to safety", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--search", default="optuna", choices=("optuna",))
    p.add_argument("--trials", type=positive_int, default=20, help="finished trials the study should have")
    p.add_argument("--objective", default="intervention",
                   help=f"a per-episode metric (or an alias: {', '.join(ALIASES)}); its mean over a trial's episodes")
    p.add_argument("--direction", default="minimize", choices=("minimize", "maximize"))
    p.add_argument("--constraint", action="append", default=[], metavar="KEY=V[,KEY<=V,KEY>=V]",
                   help="bounds on a trial's mean of a metric (default: collided=0,offroad=0)")
    p.add_argument("--range", action="append", default=[], metavar="KEY=LO:HI[:log]",
                   help=f"a searched key (default: {' '.join(DEFAULT_RANGES)})")
    add_run_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="the trials' episode rows (as a sweep's)")
    p.add_argument("--storage", help="Optuna storage URL (default: sqlite:///DIR/optuna.db)")
    p.add_argument("--study", default="hmpc-tune", help="the study's name in the storage")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_tune)


def metric_name(name: str, flag: str) -> str:
    from hmpc_env.sweep.store import _metric_types

    key = ALIASES.get(name, name)
    if key not in _metric_types():
        raise ConfigError(f"{flag} {name!r}: not a per-episode metric; known: {', '.join(_metric_types())} "
                          f"(aliases: {', '.join(ALIASES)})")
    return key


def parse_constraints(items: list[str]) -> list[tuple[str, str, float, str]]:
    """``collided=0,offroad=0`` -> [(metric, "<=" or ">=", bound, item)]."""
    out = []
    for item in (i.strip() for group in items for i in group.split(",")):
        if not item:
            continue
        for op in ("<=", ">=", "="):
            if op in item:
                key, raw = item.split(op, 1)
                break
        else:
            raise ConfigError(f"--constraint {item!r}: expected KEY=V, KEY<=V or KEY>=V")
        try:
            bound = float(raw)
        except ValueError:
            raise ConfigError(f"--constraint {item!r}: the bound {raw!r} is not a number") from None
        out.append((metric_name(key.strip(), "--constraint"), ">=" if op == ">=" else "<=", bound, item))
    return out


def trial_scores(rows: list[dict], objective: str, constraints: list) -> tuple[float, list[float]]:
    """(the objective's mean, the constraint values: <= 0 when met) of one trial's rows."""
    ok = [r for r in rows if r.get("error") is None]

    def mean(key: str) -> float:
        vals = [float(r[key]) for r in ok if r.get(key) is not None and math.isfinite(float(r[key]))]
        return sum(vals) / len(vals) if vals else math.nan

    values = []
    for key, op, bound, _ in constraints:
        m = mean(key)
        values.append(math.inf if math.isnan(m) else (m - bound if op == "<=" else bound - m))
    values.append(float(len(rows) - len(ok)))  # an episode that raised: infeasible
    return mean(objective), values


def best_block(params: dict) -> str:
    """The best point as a YAML block for a scenario file (``planner:`` with the betas by name)."""
    import yaml

    from hmpc_env.sweep.spec import nest

    return yaml.safe_dump(nest({k: float(f"{v:.4g}") for k, v in params.items()}), sort_keys=False).rstrip()


def cmd_tune(args) -> int:
    import optuna
    import yaml

    from hmpc_env.config import load_scenario
    from hmpc_env.provenance import package_version
    from hmpc_env.sweep import spec as sp
    from hmpc_env.sweep.backends import make_backend
    from hmpc_env.sweep.cli import run_settings
    from hmpc_env.sweep.run import interrupted_message, run_tasks
    from hmpc_env.sweep.store import Store, read_rows
    from hmpc_env.sweep.tasks import make_tasks

    scenarios, humans, seeds, fixed, labels = run_settings(args)
    ranges = sp.parse_ranges(args.range or list(DEFAULT_RANGES))
    objective = metric_name(args.objective, "--objective")
    constraints = parse_constraints(args.constraint or ["collided=0,offroad=0"])
    range_labels = {tuple(r.key.split(".")): f"--range {r.spec}" for r in ranges}
    corners = [sp.Point(i, {r.key: (r.lo if i == 0 else r.hi) for r in ranges}, range_labels) for i in (0, 1)]
    sp.validate(scenarios, humans, corners, fixed, labels)  # a bad key or bound fails before any episode
    spec = {"search": args.search, "study": args.study, "scenarios": scenarios, "humans": humans,
            "controller": args.controller, "episodes": args.episodes, "seed": args.seed,
            "swept": [r.key for r in ranges], "ranges": [r.spec for r in ranges], "objective": objective,
            "direction": args.direction, "constraints": [c[3] for c in constraints], "set": args.set,
            "budget": args.budget, "version": package_version(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    store = Store(args.out, spec, {r.key: "float64" for r in ranges}, batch=max(1, len(seeds) * len(humans)))
    storage = args.storage or f"sqlite:///{store.out.resolve() / 'optuna.db'}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(storage=storage, study_name=args.study, direction=args.direction, load_if_exists=True)
    # TPE reads the trials' constraints (set_constraint); seeded by the trials so far, so that a
    # resumed study does not draw its first trials' points again
    study.sampler = optuna.samplers.TPESampler(seed=args.seed + len(study.trials))
    dists: dict[str, optuna.distributions.BaseDistribution] = {r.key: optuna.distributions.FloatDistribution(r.lo, r.hi, log=r.log) for r in ranges}
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # cut short by a kill: try its point first
        study.enqueue_trial(t.params, skip_if_exists=False)
    known = {r["task_id"]: r for r in read_rows(store.out).to_pylist()}
    backend = make_backend(args.backend, args.workers, args.address)

    def finished() -> int:
        return len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))

    try:
        while finished() < args.trials:
            trial = study.ask(dists)
            point = sp.Point(trial.number, dict(trial.params), range_labels)
            tasks = make_tasks(scenarios, humans, args.controller, [point], seeds, fixed)
            for row in run_tasks(tasks, backend, store, progress=not args.quiet,
                                 label=f"trial {trial.number} ({finished() + 1}/{args.trials})"):
                known[row["task_id"]] = row
            value, cons = trial_scores([known[t["task_id"]] for t in tasks], objective, constraints)
            for name, c in zip([*(item for *_, item in constraints), "errors=0"], cons):
                trial.set_constraint(name, c)
            if math.isnan(value):
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            else:
                study.tell(trial, value)
    except KeyboardInterrupt:
        interrupted_message(store, len(known))
        return 130
    finally:
        backend.close()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    feasible = [t for t in done if t.constraints and all(c <= 0 for c in t.constraints.values())]
    print(f"study {args.study!r} in {storage}: {len(done)} finished trials, {len(feasible)} feasible")
    if not feasible:
        print("hmpc: no trial met the constraints; widen --range or relax --constraint", file=sys.stderr)
        return 1
    best = (min if args.direction == "minimize" else max)(feasible, key=lambda t: math.nan if t.value is None else t.value)
    block = best_block(best.params)
    load_scenario(scenarios[0], overrides=yaml.safe_load(block), source="the best trial's block")  # it loads
    print(f"best: trial {best.number}, {objective} = {best.value:.4g} (mean over {len(seeds) * len(humans) * len(scenarios)}"
          f" episodes); paste into a scenario file:\n\n{block}\n")
    return 0
