"""`hmpc sweep` / `hmpc tune` (issue 11): specs, the same rows on every backend, resume after a
kill, the tuned block, and the provenance of `hmpc eval --json`."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.dataset as ds
import pytest
import yaml

from hmpc_env.cli import main
from hmpc_env.config import load_scenario
from hmpc_env.sweep.store import read_rows, read_spec
from hmpc_env.sweep.tasks import TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
# the human steps the wheel at 0.3 s, so the weights change what the planner does
SMALL = ["shared-control", "--set", "duration=1.2", "--set", "step_time=0.3", "--quiet"]


def _rows(out) -> dict:
    """task_id -> row without the load-dependent columns (NaN as None, so rows compare)."""
    def clean(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    return {r["task_id"]: {k: clean(v) for k, v in r.items() if k not in TIMING_COLUMNS}
            for r in read_rows(out).to_pylist()}


@pytest.mark.parametrize(("args", "words"), [
    (["--grid", "planner.beta41"], ["--grid 'planner.beta41'", "KEY="]),
    (["--grid", "planner.beta41="], ["--grid 'planner.beta41='", "empty value"]),
    (["--grid", "planner.beta41=1,,2"], ["empty value"]),
    (["--grid", "planner.betta41=1,2"], ["--grid planner.betta41=1,2", "unknown key 'betta41'", "beta41"]),
    (["--grid", "planner.beta41=-1,2"], ["--grid planner.beta41=-1,2", "beta41", ">= 0"]),
    (["--random", "3", "--range", "planner.beta5=1:0.5"], ["--range 'planner.beta5=1:0.5'", "below hi"]),
    (["--random", "3", "--range", "planner.beta5=0:1:log"], ["log range needs lo > 0"]),
    (["--random", "3", "--range", "planner.beta5=a:1"], ["must be numbers"]),
    (["--random", "3", "--range", "planner.bogus=0:1"], ["--range planner.bogus=0:1", "unknown key 'bogus'"]),
    (["--random", "3"], ["needs at least one --range"]),
    (["--grid", "planner.beta5=1,2", "--random", "2", "--range", "planner.beta6=1:2"], ["one of them"]),
])
def test_bad_specs_are_clear_errors_naming_the_spec(tmp_path, capsys, args, words):
    assert main(["sweep", "shared-control", *args, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hmpc: error: ") and all(w in err for w in words), err
    assert not (tmp_path / "s" / "rows").exists()  # nothing ran


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for this module's two Ray tests (a start and a shutdown take about 5 s):
    started by a RayBackend as ``--backend ray --workers 2`` starts it, its two actors stopped at
    once (their CPUs are the tests' backends'), shut down by that backend's ``close`` after the
    tests. The tests' backends find it running, as on a cluster, and leave it up. Without Ray:
    None, and each test fails or skips as it did alone."""
    try:
        import ray
    except ImportError:
        yield None
        return
    from hmpc_env.sweep.backends import RayBackend

    owner = RayBackend(workers=2)
    assert owner._started  # this fixture's Ray: its close() shuts it down
    for actor in owner.actors:
        ray.kill(actor)
    owner.actors = []
    try:
        yield owner
    finally:
        owner.close()


# both on one local Ray (local_ray): one worker, one after the other (both slow: together at the front)
@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_same_rows_on_one_and_two_local_workers_and_on_ray(tmp_path, capsys, local_ray):
    """The deterministic budget: every row but its timings is the same on any backend and worker
    count; a worker retunes its planner between points instead of building another."""
    from hmpc_env.sweep import tasks as worker

    worker._ENVS.clear(), worker._CONTROLLERS.clear()  # what earlier tests (compare) left in this process
    grid = ["--grid", "planner.beta41=0.2,5", "--grid", "planner.beta6=4", "--episodes", "2"]
    outs = {}
    for name, extra in (("one", []), ("two", ["--workers", "2"]), ("ray", ["--backend", "ray", "--workers", "2"])):
        outs[name] = tmp_path / name
        assert main(["sweep", *SMALL, *grid, "--seed", "5", "--out", str(outs[name]), *extra]) == 0
    one = _rows(outs["one"])
    assert len(one) == 4 and all(r["error"] is None for r in one.values())
    assert _rows(outs["two"]) == one and _rows(outs["ray"]) == one
    r = next(iter(one.values()))
    assert {"task_id", "point", "point_label", "scenario", "human", "controller", "seed", "version", "error",
            "planner.beta41", "planner.beta6", "config", "collided", "offroad", "arrived", "min_boundary_margin_m",
            "intervention_steer_mean_deg", "fallback_share", "levels.shared"} <= set(r)
    assert json.loads(r["config"])["planner"]["lower"]["budget"] == "iterations"
    labels = {(row["point"], row["point_label"]) for row in one.values()}
    assert labels == {(0, "planner.beta41=0.2 planner.beta6=4"), (1, "planner.beta41=5 planner.beta6=4")}
    by_point = {row["point"]: row["intervention_steer_mean_deg"] for row in one.values() if row["seed"] == 5}
    assert len({round(v, 6) for v in by_point.values()}) > 1  # the weights matter
    for out in outs.values():  # the worker's CPU time is recorded beside the wall time, on every backend
        assert all(0.0 < r["cpu_s"] <= 2 * r["elapsed_s"] for r in read_rows(out).to_pylist())
    spec = read_spec(outs["one"])
    assert spec["swept"] == ["planner.beta41", "planner.beta6"] and spec["grid"]["planner.beta41"] == [0.2, 5]
    assert ds.dataset(outs["one"] / "rows", format="parquet").to_table().num_rows == 4  # the plots' reader
    assert "planner.beta41=5 planner.beta6=4" in capsys.readouterr().out  # the summary table
    assert len({k for k in worker._CONTROLLERS if k[0] == "shared-control"}) == 1  # retuned, never rebuilt
    # a different sweep in the same folder is refused
    assert main(["sweep", *SMALL, "--grid", "planner.beta41=1", "--out", str(outs["one"])]) == 2
    assert "holds a different sweep" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_ray_actors_run_at_the_drivers_priority_not_rays_worker_niceness(local_ray):
    """Ray starts workers at niceness +15: on a shared machine an episode in an actor then waits
    for a core a pool worker gets. The actors keep the raylet's niceness (a local Ray's: ours)."""
    pytest.importorskip("ray")
    from hmpc_env.sweep.backends import RayBackend

    backend = RayBackend(workers=1)  # on local_ray, the Ray this process started
    try:
        actor = backend.actors[0]
        nice = backend.ray.get(actor.__ray_call__.remote(lambda self: os.nice(0)))
    finally:
        backend.close()
    assert nice == os.nice(0)


def _start_and_stop(args: list[str], out: Path, rows: int, sig: int) -> subprocess.Popen:
    """Run ``hmpc ARGS`` in a process; send it ``sig`` once ``rows`` part files exist."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    # a test runner's worker may ignore SIGINT and a child inherits that: the sweep takes Ctrl-C as from a terminal
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.argv = ['hmpc', *sys.argv[1:]]; runpy.run_module('hmpc_env.cli', run_name='__main__')")
    proc = subprocess.Popen([sys.executable, "-c", code, *args], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(list((out / "rows").glob("part-*.parquet"))) < rows and proc.poll() is None:
        assert time.monotonic() < deadline, f"fewer than {rows} rows after 120 s"
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=120)
    return proc


@pytest.mark.slow
def test_interrupted_and_killed_sweep_resumes_without_losing_or_repeating_a_row(tmp_path):
    out = tmp_path / "killed"
    # 6 s episodes (about 0.5 s each): with 2 s ones the resumed driver once finished its last six
    # between two looks at the folder, before the kill
    args = ["sweep", *SMALL, "--set", "duration=6", "--grid", "planner.beta41=0.5,1,2,4", "--episodes", "2",
            "--batch", "1", "--out", str(out)]
    # Ctrl-C on 2 workers: nothing new starts, the running episodes finish and are kept
    proc = _start_and_stop([*args, "--workers", "2"], out, 1, signal.SIGINT)
    err = proc.stderr.read()
    assert proc.returncode == 130 and "run the same command again" in err, err
    first = _rows(out)
    assert 1 <= len(first) < 8
    # SIGKILL of the resumed driver after one more row
    _start_and_stop(args, out, len(first) + 1, signal.SIGKILL)
    before = _rows(out)
    assert len(first) < len(before) < 8, "the sweep finished before it was killed"
    assert main(args) == 0  # the same arguments: resume
    after = _rows(out)
    assert read_rows(out).num_rows == 8 == len(after)  # every task once: none lost, none repeated
    assert all(after[k] == v for k, v in before.items())  # the rows before the kill are kept as they were
    assert len((out / "rows.csv").read_text().splitlines()) == 9  # header and every row


@pytest.mark.slow
def test_tune_finds_a_feasible_block_that_loads_and_resumes(tmp_path, capsys):
    out = tmp_path / "tune"
    args = ["tune", *SMALL, "--range", "planner.beta41=0.1:10:log", "--range", "planner.beta5=0.05:1",
            "--episodes", "1", "--objective", "intervention", "--constraint", "collided=0,offroad=0",
            "--out", str(out)]
    assert main([*args, "--trials", "2"]) == 0
    text = capsys.readouterr().out
    block = text.split("paste into a scenario file:", 1)[1].strip()
    assert block.startswith("planner:")
    data = yaml.safe_load(block)
    config = load_scenario("shared-control", overrides=data)
    assert config.planner.lower.weights.beta41 == data["planner"]["beta41"]
    assert main([*args, "--trials", "3"]) == 0  # the study continues from its storage
    assert "3 finished trials" in capsys.readouterr().out
    rows = read_rows(out).to_pylist()
    assert sorted({r["point"] for r in rows}) == [0, 1, 2] and len(rows) == 3


def test_eval_json_records_config_overrides_seed_and_version(tmp_path):
    path = tmp_path / "e.json"
    assert main(["eval", "shared-control", "--set", "duration=0.5", "--set", "planner.beta42=3", "--seed", "7",
                 "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["seed"] == 7 and doc["version"] and doc["overrides"] == {"duration": 0.5, "planner": {"beta42": 3}}
    assert doc["config"]["planner"]["lower"]["weights"]["beta42"] == 3 and doc["config"]["duration"] == 0.5
