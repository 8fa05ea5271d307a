"""The lower level's parts: model, path windows, warm-start shift, backends, compiled cache. Solvers run
with the iteration budget (planner.lower.budget): what they solve, not how loaded the machine is."""
from __future__ import annotations

import math
import multiprocessing as mp_
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from planners.lower import codegen
from planners.lower.fallback import shift_trajectory
from planners.lower.model import bicycle_rhs, rk4_step, rollout
from planners.lower.mpcc import MPCC, MPCCConfig, MPCCWeights
from planners.lower.paths import arc_path, reference_from_polyline, straight_path
from planners.lower.problem import select_windows
from planners.lower.solvers import SolverOptions
from planners.types import EgoState, Horizon, HumanInput, ObstacleTrack, VehicleParams
from tests.mpcc_checks import assert_plan_feasible

VEH = VehicleParams()
DTS = Horizon().dts


# ----------------------------------------------------------------------------- model


def test_numpy_and_casadi_models_agree() -> None:
    z = np.array([1.0, -2.0, 7.0, 0.3, -0.2, 4.0])
    u = np.array([0.1, -1.5])
    zs, us = ca.SX.sym("z", 6), ca.SX.sym("u", 2)
    f = ca.Function("f", [zs, us], [rk4_step(zs, us, 0.2, VEH)])
    np.testing.assert_allclose(np.asarray(f(z, u)).ravel(), rk4_step(z, u, 0.2, VEH), rtol=1e-12, atol=1e-12)
    batch = rk4_step(np.tile(z, (5, 1)), np.tile(u, (5, 1)), 0.2, VEH)
    np.testing.assert_allclose(batch, np.tile(rk4_step(z, u, 0.2, VEH), (5, 1)))


def test_model_is_eq_1() -> None:
    # straight line under constant acceleration: x = v t + a t^2 / 2, s = x
    z = rollout(np.array([0, 0, 5.0, 0, 0, 0]), np.tile([0.0, 2.0], (10, 1)), [0.1] * 10, VEH)
    assert z[-1, 0] == pytest.approx(5.0 + 1.0) and z[-1, 5] == pytest.approx(z[-1, 0]) and z[-1, 2] == pytest.approx(7.0)
    # fixed steering: a circle of radius L / (tan(delta) cos(slip)) about the centroid's path
    delta = 0.2
    rhs = bicycle_rhs(np.array([0, 0, 4.0, 0.0, delta, 0]), np.zeros(2), VEH)
    assert rhs[3] == pytest.approx(4.0 * math.tan(delta) / VEH.wheelbase)
    slip = math.atan(VEH.l_r * math.tan(delta) / VEH.wheelbase)
    assert math.atan2(rhs[1], rhs[0]) == pytest.approx(slip)


# ----------------------------------------------------------------------------- reference windows


def test_windows_reproduce_the_path() -> None:
    path = arc_path(25.0, 5.0, np.pi / 2, 2.5, -2.5, 8.0, pieces=12, order=3)
    s = np.linspace(-4.0, 60.0, 31)
    blocks, cover = select_windows(path, s, window=2, order=3)
    W, n = 2, 4
    for k, sk in enumerate(s):
        wb, wc = blocks[k, : W + 1], blocks[k, W + 1 :].reshape(5, W, n)
        p = 0 if W == 1 or sk < wb[1] else 1
        u = sk - wb[p]
        val = sum(wc[:, p, j] * u**j for j in range(n))
        np.testing.assert_allclose(val, path.evaluate(sk), atol=1e-9)
        assert cover[k, 0] <= sk <= cover[k, 1]


def test_many_short_pieces_and_another_order() -> None:
    """P = 30 pieces of ~4 m (nodes leave their first windows) and quintic pieces."""
    planner = MPCC(MPCCConfig(budget="iterations"))
    x = np.linspace(-5.0, 115.0, 800)
    y = 1.5 * np.sin(x / 15.0)
    for pieces, order in ((30, 3), (6, 5)):
        path = reference_from_polyline(x, y, 2.5, -2.5, pieces, order, v_ref=9.0, s_origin=5.0)
        planner.reset()
        ego = EgoState(v=8.0, phi=0.0)
        plan = planner.solve(ego, path, (), HumanInput(), weights=MPCCWeights(beta41=0, beta42=0))
        assert plan.ok, plan.solver_status
        assert_plan_feasible(plan, path, (), VEH, DTS)


# ----------------------------------------------------------------------------- warm start


def test_shift_on_the_time_varying_grid() -> None:
    """A straight line at 5 m/s, seen 0.1 s later from the moved ego: the same line."""
    times = Horizon().times
    z = np.column_stack([5.0 * times, 0 * times, np.full_like(times, 5.0), 0 * times, 0 * times, 5.0 * times])
    u = np.zeros((30, 2))
    u[:, 1] = np.arange(30)  # tag each stage's input
    zs, us = shift_trajectory(times, z, u, 0.1, times)
    np.testing.assert_allclose(zs[:-1, 0], 5.0 * times[:-1], atol=1e-12)
    np.testing.assert_allclose(zs[:, 5], zs[:, 0], atol=1e-12)
    # fine steps move one stage, on the coarse tail t + 0.1 falls inside the same 0.2 s stage
    assert list(us[:9, 1]) == list(range(1, 10))
    assert us[10, 1] == 10 and us[11, 1] == 11


def test_rotation_of_the_shift() -> None:
    times = Horizon().times
    phi = 0.5 * times  # turning left at 0.5 rad/s, speed 4 m/s, exact circle
    r = 8.0
    z = np.column_stack([r * np.sin(phi), r * (1 - np.cos(phi)), np.full_like(times, 4.0), phi, 0 * times, 4.0 * times])
    zs, _ = shift_trajectory(times, z, np.zeros((30, 2)), 0.1, times)
    assert zs[0, :2] == pytest.approx([0.0, 0.0], abs=1e-12) and zs[0, 3] == pytest.approx(0.0)
    # the rest is the same circle seen from its new start (up to linear interpolation)
    np.testing.assert_allclose(zs[:10, 0], r * np.sin(zs[:10, 3]), atol=1e-9)


# ----------------------------------------------------------------------------- backends


@pytest.mark.parametrize("backend", ["rti", "ipopt"])
def test_other_backends_agree_with_sqp(backend: str) -> None:
    path = arc_path(40.0, 5.0, np.pi / 2, 2.5, -2.5, 8.0)
    opts = SolverOptions(backend=backend, codegen=backend != "ipopt")  # ipopt: pure CasADi here
    other, ref = MPCC(MPCCConfig(budget="iterations", solver=opts)), MPCC(MPCCConfig(budget="iterations"))
    ego = EgoState(v=6.0)
    for _ in range(15):  # RTI's steady state is what the real-time scheme promises
        a = other.solve(ego, path, (), HumanInput())
        b = ref.solve(ego, path, (), HumanInput())
        assert a.ok and b.ok, (a.status, a.solver_status)
        ego = EgoState(v=float(b.z[1, 2]), delta=float(b.z[1, 4]))
    assert_plan_feasible(a, path, (), VEH, DTS, tol=5e-3, dyn_tol=1e-4 if backend == "ipopt" else 1e-9)
    np.testing.assert_allclose(a.command(), b.command(), atol=0.02)


def test_without_a_compiler_the_solver_runs_in_casadi(monkeypatch: pytest.MonkeyPatch) -> None:
    import weakref

    from planners.lower import mpcc

    monkeypatch.setattr(codegen, "find_compiler", lambda preferred="gcc": None)
    monkeypatch.setattr(mpcc, "_SOLVERS", weakref.WeakValueDictionary())  # not this process's compiled ones
    planner = MPCC(MPCCConfig(budget="iterations"))
    assert not planner.solver(3, 1).compiled
    plan = planner.solve(EgoState(v=6.0), straight_path(80.0, 2.5, -2.5, 8.0), (), HumanInput())
    assert plan.ok


# ----------------------------------------------------------------------------- compiled cache


def _tiny(k: int) -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("tiny", [x], [x * k + 1])


def _build(directory: str) -> str:
    return str(codegen.compiled_library("tiny", [_tiny(3)], directory=directory))


def test_cache_builds_once_and_survives_concurrent_builders(tmp_path: Path) -> None:
    if codegen.find_compiler() is None:
        pytest.skip("no C compiler")
    ctx = mp_.get_context("fork")
    with ctx.Pool(3) as pool:
        paths = pool.map(_build, [str(tmp_path)] * 3)
    assert len(set(paths)) == 1 and Path(paths[0]).exists()
    assert [p.suffix for p in tmp_path.iterdir()].count(".so") == 1
    lib = ca.external("tiny", paths[0])
    assert float(lib(2.0)) == 7.0
    mtime = Path(paths[0]).stat().st_mtime_ns
    assert _build(str(tmp_path)) == paths[0] and Path(paths[0]).stat().st_mtime_ns == mtime  # reused
    other = codegen.compiled_library("tiny", [_tiny(4)], directory=tmp_path)  # new code, new file
    assert str(other) != paths[0]


def test_cache_dir_honours_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("HMPC_CACHE_DIR", str(tmp_path))
    assert codegen.cache_dir() == tmp_path
    monkeypatch.delenv("HMPC_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert codegen.cache_dir() == tmp_path / "xdg" / "hmpc"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert codegen.cache_dir() == Path.home() / ".cache" / "hmpc"


def test_a_missing_compiler_is_reported_once(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(codegen, "_warned", set())
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        libs = [codegen.compiled_library("tiny", [_tiny(k)], directory=tmp_path) for k in (3, 4)]
    assert libs == [None, None]
    messages = [str(w.message) for w in record]
    assert len(messages) == 1 and "CC='/nonexistent/cc' is not an executable" in messages[0], messages
    assert not list(tmp_path.glob("*.so"))


_QUICK_RUN = """
import sys, time
import casadi as ca
from planners.lower import codegen
def tiny(k):
    x = ca.SX.sym("x")
    return ca.Function("tiny", [x], [x * k + 1])
futures = [codegen.start_library(f"tiny{k}", [tiny(k)], ("-O1",), sys.argv[1], quick_flags=("-O0",)) for k in (5, 6)]
print(*(f.result() for f in futures))
time.sleep(2.0)  # no optimised build may start while this run lives
print(len(list(codegen.Path(sys.argv[1]).glob("*.so"))))
"""


def test_first_build_is_quick_and_reported_and_the_optimised_one_follows_the_run(tmp_path: Path) -> None:
    if codegen.find_compiler() is None:
        pytest.skip("no C compiler")
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _QUICK_RUN, str(tmp_path)], capture_output=True, text=True,
                         timeout=120, check=True)
    lines = run.stdout.split("\n")
    quick = [Path(q) for q in lines[0].split()]
    assert len(quick) == 2 and all(q.exists() for q in quick)  # both built concurrently on the pool
    assert lines[1] == "2", "an optimised build ran beside the run that needed the quick ones"
    assert run.stderr.count("building solvers") == 1 and "2 libraries ... done in" in run.stderr
    assert str(tmp_path) in run.stderr
    assert float(ca.external("tiny", str(quick[0]))(2.0)) == 11.0
    deadline = time.time() + 60  # the optimised builds run detached and niced, one at a time, after the run
    while len(list(tmp_path.glob("*.so"))) < 4 and time.time() < deadline:
        time.sleep(0.2)
    again = codegen.start_library("tiny5", [_tiny(5)], ("-O1",), tmp_path, quick_flags=("-O0",)).result()
    assert again != quick[0] and again.exists() and float(ca.external("tiny", str(again))(2.0)) == 11.0
    while list(tmp_path.glob("*.building")) and time.time() < deadline:  # the last one tidies up after its rename
        time.sleep(0.1)
    assert not list(tmp_path.glob("*.building")) and not list(tmp_path.glob("*.c")) and not list(tmp_path.glob("*.tmp"))


def test_obstacle_slots(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = MPCCConfig(n_obstacles=4)
    assert [cfg.slots(n) for n in range(7)] == [1, 1, 2, 4, 4, 4, 4]
    assert MPCCConfig(n_obstacles=3).slots(3) == 3
    assert MPCCConfig(slot_buckets=False).slots(1) == 4
    # more obstacles than slots: the nearest are kept
    planner = MPCC(MPCCConfig(budget="iterations", n_obstacles=1))
    far = ObstacleTrack(1, 4.7, 1.8, np.tile([60.0, 0.0, 0.0, 0.0], (31, 1)))
    near = ObstacleTrack(2, 4.7, 1.8, np.tile([30.0, 0.0, 0.0, 0.0], (31, 1)))
    assert [o.ident for o in planner._select_obstacles([far, near])] == [2]


def test_single_piece_path_and_time_decay() -> None:
    """P = 1 (shorter than the window) works; decay_index="time" counts k in first-step units."""
    from planners.lower.problem import stage_factors

    wt_step, wh_step = stage_factors(DTS, 0.25, 6.0, "step")
    _, wh_time = stage_factors(DTS, 0.25, 6.0, "time")
    assert wh_step[0] == wh_time[0] == 6.0 and wt_step[0] == 0.0
    np.testing.assert_allclose(wh_step[:11], wh_time[:11])  # identical on the 0.1 s steps
    assert wh_time[20] < wh_step[20]  # t_20 = 3 s: k = 30 first-step units, not 20 steps
    planner = MPCC(MPCCConfig(budget="iterations", decay_index="time"))
    path = straight_path(100.0, 2.5, -2.5, 8.0, pieces=1, order=3)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    assert plan.ok
    assert_plan_feasible(plan, path, (), VEH, DTS)


def test_a_first_run_builds_the_largest_bucket_and_plans_on_it(tmp_path: Path) -> None:
    """Cold start (issue 10): on an empty cache a wall-budget planner builds only the largest
    bucket's library now; fewer obstacles plan on it (its extra slots inactive) and the smaller
    buckets' libraries are left to the detached build for the next run. The iteration budget
    (deterministic plans) builds its own bucket on first use."""
    dts = (0.25,) * 20  # a shape no other test builds: this process holds no solver of it
    options = SolverOptions(cache_dir=str(tmp_path))
    planner = MPCC(MPCCConfig(n_obstacles=2, horizon=Horizon(dts=dts), solver=options))
    built = planner.prepare(3, defer_small=True)
    assert [s.ocp.shape.n_obstacles for s in built] == [2] and built[0].compiled
    assert not planner.solver(3, 1).ready
    # the detached -O1 builds, after this process: the largest's upgrade and the deferred one's
    assert len(list(tmp_path.glob("*.building"))) == 2
    path = straight_path(100.0, 2.5, -2.5, 8.0)
    plan = planner.solve(EgoState(v=6.0), path, (), HumanInput())
    assert plan.ok and planner._ready_solver(3, 0) is built[0]
    exact = MPCC(MPCCConfig(n_obstacles=2, horizon=Horizon(dts=dts), solver=options, budget="iterations"))
    assert exact.solve(EgoState(v=6.0), path, (), HumanInput()).ok
    assert exact.solver(3, 1).ready and exact._ready_solver(3, 0).ocp.shape.n_obstacles == 1


def test_prepare_builds_every_bucket() -> None:
    planner = MPCC(MPCCConfig(budget="iterations", n_obstacles=2))
    solvers = planner.prepare(3)
    assert [s.ocp.shape.n_obstacles for s in solvers] == [1, 2]
    again = MPCC(MPCCConfig(budget="iterations", n_obstacles=2))  # a second planner shares them (one process)
    assert [a is s for a, s in zip(again.start_builds(3), reversed(solvers), strict=True)] == [True, True]


def test_rti_rescues_a_rejected_iteration(monkeypatch: pytest.MonkeyPatch) -> None:
    """A car appears in the lane: one real-time iteration cannot absorb it, the full SQP does."""
    planner = MPCC(MPCCConfig(budget="iterations", solver=SolverOptions(backend="rti")))
    path = straight_path(100.0, 2.5, -2.5, 8.0)
    ego = EgoState(v=8.0)
    for _ in range(5):
        plan = planner.solve(ego, path, (), HumanInput())
        assert plan.ok
        ego = EgoState(v=float(plan.z[1, 2]), delta=float(plan.z[1, 4]))
    assert plan.iterations <= 1  # steady state: at most one SQP step per cycle
    solver, calls = planner.solver(3, 1), []
    inner = solver.solve

    def spy(*args, **kwargs):
        res = inner(*args, **kwargs)
        calls.append((kwargs.get("one_iteration"), res.status))
        return res

    monkeypatch.setattr(solver, "solve", spy)  # undone after the test: the solver is the process's, shared
    car = ObstacleTrack(3, 4.7, 1.8, np.tile([30.0, 0.0, 0.0, 0.0], (31, 1)))
    plan = planner.solve(ego, path, (car,), HumanInput())
    assert plan.ok
    assert calls[0][0] is True and calls[1][0] is False  # the real-time step, then the full SQP
    assert_plan_feasible(plan, path, (car,), VEH, DTS)


def test_compiled_and_virtual_machine_solvers_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    import weakref

    from planners.lower import mpcc

    path = arc_path(40.0, 5.0, np.pi / 2, 2.5, -2.5, 8.0)
    car = ObstacleTrack(3, 4.7, 1.8, np.tile([20.0, 4.5, 0.0, 0.0], (31, 1)))
    first = MPCC(MPCCConfig(budget="iterations"))
    compiled = first.solve(EgoState(v=6.0), path, (car,), HumanInput(steer=0.05))
    monkeypatch.setattr(codegen, "find_compiler", lambda preferred="gcc": None)
    # not this process's compiled solvers: while any planner of the same shape lives (the session's
    # `mpcc` fixture, or the one above) the process's cache would hand the second planner the compiled one
    monkeypatch.setattr(mpcc, "_SOLVERS", weakref.WeakValueDictionary())
    second = MPCC(MPCCConfig(budget="iterations"))
    vm = second.solve(EgoState(v=6.0), path, (car,), HumanInput(steer=0.05))
    assert all(s.compiled for s in first._solvers.values()) and not any(s.compiled for s in second._solvers.values())
    assert compiled.ok and vm.ok
    np.testing.assert_allclose(compiled.u, vm.u, atol=1e-8)
