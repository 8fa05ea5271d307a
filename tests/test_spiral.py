"""Cubic spirals by Newton (Sec. 3.1.1): convergence on the lattice's ranges, accuracy against
a dense integration, and each failure kind provoked."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planners.upper.spiral import SpiralOptions, SpiralStatus, sample_spirals, solve_spirals


def lattice_problems(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random problems in the ranges the lattice produces (UpperConfig defaults).

    Longitudinal reach 1..3 rows of ds_c in [5, 15] m; the goal on a lane centre of a road with
    curvature |k_r| <= 0.04 (1/k_r >= 25 m; sharper junction arcs only with reach <= 20 m,
    |k_r| <= 0.08), in the same or an adjacent lane (3-5 m wide); the ego up to 0.5 m and
    0.1 rad off its lane centre with |delta| <= 10 deg (kappa_0 = tan(delta) / 2.9).
    """
    rng = np.random.default_rng(seed)
    reach = rng.integers(1, 4, n) * rng.uniform(5.0, 15.0, n)
    k_r = rng.uniform(-0.04, 0.04, n)
    sharp = reach <= 20.0
    k_r[sharp] = rng.uniform(-0.08, 0.08, sharp.sum())
    lat = rng.integers(-1, 2, n) * rng.uniform(3.0, 5.0, n)
    th = k_r * reach
    safe = np.where(np.abs(k_r) > 1e-12, k_r, 1.0)
    cx = np.where(np.abs(k_r) > 1e-12, np.sin(th) / safe, reach)
    cy = np.where(np.abs(k_r) > 1e-12, (1.0 - np.cos(th)) / safe, 0.0)
    goal = np.stack([cx - np.sin(th) * lat, cy + np.cos(th) * lat, th, k_r / (1.0 - k_r * lat)], axis=1)
    # ego pose relative to its lane: small offset and heading error, bounded steering
    start = np.stack([np.zeros(n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.1, 0.1, n),
                      np.tan(rng.uniform(-np.radians(10), np.radians(10), n)) / 2.9], axis=1)
    return start, goal


def dense_endpoints(batch) -> np.ndarray:
    """End poses by one adaptive DOP853 run over all spirals (normalised arc length)."""
    kc = batch.kappa_poly()  # (N, 4) ascending powers of s
    n = len(batch.sf)
    sf = batch.sf

    def rhs(t, z):
        th = z[2 * n:]
        s = sf * t
        k = ((kc[:, 3] * s + kc[:, 2]) * s + kc[:, 1]) * s + kc[:, 0]
        return np.concatenate([sf * np.cos(th), sf * np.sin(th), sf * k])

    z0 = np.concatenate([batch.x0, batch.y0, batch.theta0])
    sol = solve_ivp(rhs, (0.0, 1.0), z0, method="DOP853", rtol=1e-11, atol=1e-11)
    return sol.y[:, -1].reshape(3, n).T


def test_lattice_range_problems_converge_and_hit_the_goal():
    start, goal = lattice_problems(1200)
    batch = solve_spirals(start, goal)
    ok = batch.ok
    assert ok.mean() >= 0.999, np.bincount(batch.status, minlength=5)
    end = dense_endpoints(batch.subset(np.flatnonzero(ok)))
    pos_err = np.hypot(end[:, 0] - goal[ok, 0], end[:, 1] - goal[ok, 1])
    head_err = np.abs(end[:, 2] - goal[ok, 2])
    assert pos_err.max() < 0.01
    assert np.degrees(head_err.max()) < 0.1
    # the end curvature is the lane's (boundary condition)
    _, _, _, _, kappa = sample_spirals(batch.subset(np.flatnonzero(ok)), 2)
    np.testing.assert_allclose(kappa[:, -1], goal[ok, 3], atol=1e-12)
    np.testing.assert_allclose(kappa[:, 0], start[ok, 3], atol=1e-12)
    assert batch.iterations[ok].max() <= 8


def test_sample_spirals_agrees_with_dense_integration_along_the_spiral():
    start, goal = lattice_problems(50, seed=3)
    batch = solve_spirals(start, goal)
    sub = batch.subset(np.flatnonzero(batch.ok)[:20])
    s, x, y, th, _ = sample_spirals(sub, 11)
    # a spiral cut at half its length: same curvature polynomial in s, so rescale the knots
    kc = sub.kappa_poly()
    t = np.array([0.0, 1 / 3, 2 / 3, 1.0]) * (sub.sf * 0.5)[:, None]
    short_p = np.stack([np.polyval(kc[i, ::-1], t[i]) for i in range(len(kc))])
    short = type(sub)(sub.x0, sub.y0, sub.theta0, short_p, sub.sf * 0.5, sub.status, sub.iterations)
    end = dense_endpoints(short)
    np.testing.assert_allclose(end[:, 0], x[:, 5], atol=1e-6)
    np.testing.assert_allclose(end[:, 1], y[:, 5], atol=1e-6)
    np.testing.assert_allclose(end[:, 2], th[:, 5], atol=1e-9)


def _one(start, goal, **kw):
    return SpiralStatus(int(solve_spirals(np.array([start], float), np.array([goal], float),
                                          SpiralOptions(**kw)).status[0]))


def test_circle_is_reported():
    # the goal asks for a full turn within a metre: the spiral would have to loop
    assert _one([0, 0, 0, 0], [1.0, 0.0, 2 * np.pi, 0.0]) == SpiralStatus.CIRCLE


def test_singular_jacobian_is_reported():
    # goal on the start point: zero length, and d(end pose)/d(p1, p2) vanishes with s_f
    assert _one([0, 0, 0, 0], [0, 0, 0, 0]) == SpiralStatus.SINGULAR


def test_iteration_limit_is_reported():
    # a U-turn needs about five Newton steps
    goal = [0.0, 10.0, np.pi, 0.1]
    assert _one([0, 0, 0, 0], goal) == SpiralStatus.OK
    assert _one([0, 0, 0, 0], goal, max_iter=2) == SpiralStatus.ITERATION_LIMIT


def test_endpoint_miss_of_simpson_only_newton_is_reported_and_refinement_fixes_it():
    # 33 m, turning by 0.9 rad: Simpson's rule on 9 points (Apollo) converges but misses the
    # goal by more than 5 mm under an accurate integration; phase 2 of the solver fixes that.
    start, goal = [0, 0, 0, 0.02904122], [30.4690457, 13.4378051, 0.892213605, -0.0210967687]
    assert _one(start, goal, refine=0) == SpiralStatus.ENDPOINT_MISS
    assert _one(start, goal) == SpiralStatus.OK


def test_statuses_are_per_spiral_in_one_batch():
    start = np.zeros((3, 4))
    goal = np.array([[20.0, 3.75, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 2 * np.pi, 0.0]])
    st = solve_spirals(start, goal).status.tolist()
    assert st == [SpiralStatus.OK, SpiralStatus.SINGULAR, SpiralStatus.CIRCLE]


@pytest.mark.parametrize("field,value", [("max_iter", 0), ("tol_pos", -1.0), ("circle_turn", 0.0)])
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SpiralOptions(**{field: value})
