"""Random roads of every geometry, offsets, sections and marks, read by us and by carla.Map."""
import numpy as np
import pytest

carla = pytest.importorskip("carla")

from xodr_samples import document, geometry, lane, road, section, write

from hmpc_env.road.opendrive.carla_oracle import compare_with_carla

# "increase"/"decrease" are left out: CARLA maps them to driver sides inconsistently
CHANGES = ("both", "none", None)
KINDS = ("broken", "solid", "solid broken", "broken solid", "none")


def random_road(rng: np.random.Generator) -> str:
    geos, s = [], 0.0
    for _ in range(6):
        length = float(rng.uniform(5, 60))
        kind = rng.integers(5)
        if kind == 0:
            shape = "<line/>"
        elif kind == 1:
            shape = f'<arc curvature="{rng.uniform(-0.05, 0.05)}"/>'
        elif kind == 2:
            shape = f'<spiral curvStart="{rng.uniform(-0.04, 0.04)}" curvEnd="{rng.uniform(-0.04, 0.04)}"/>'
        elif kind == 3:
            shape = f'<poly3 a="0" b="{rng.uniform(-0.3, 0.3)}" c="{rng.uniform(-0.01, 0.01)}" d="{rng.uniform(-2e-4, 2e-4)}"/>'
        else:
            # u(q) = L q + cu L q^2, v(q) = L (cv q^2 + dv q^3) in q = p / p_end; "normalized"
            # declares the curve's true length, "arcLength" runs p over the declared length with
            # speed >= 1 (the curve is at least as long as declared, as in real maps)
            rng_kind = "normalized" if rng.random() < 0.5 else "arcLength"
            p_end = 1.0 if rng_kind == "normalized" else length
            cu = rng.uniform(-0.1, 0.1) if rng_kind == "normalized" else rng.uniform(0.0, 0.01)
            powers = np.array([1.0, p_end, p_end**2, p_end**3])
            u = tuple(np.array([0.0, length, cu * length, 0.0]) / powers)
            v = tuple(np.array([0.0, 0.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)]) * length / powers)
            if rng_kind == "normalized":
                p = np.linspace(0.0, p_end, 20001)
                length = float(np.hypot(np.diff(np.polyval(u[::-1], p)), np.diff(np.polyval(v[::-1], p))).sum())
            shape = ('<paramPoly3 ' + " ".join(f'{k}U="{c}"' for k, c in zip("abcd", u)) + " "
                     + " ".join(f'{k}V="{c}"' for k, c in zip("abcd", v)) + f' pRange="{rng_kind}"/>')
        geos.append(geometry(shape, length, x=rng.uniform(-500, 500), y=rng.uniform(-500, 500),
                             hdg=rng.uniform(-np.pi, np.pi), s=s))
        s += length
    offset = f'<laneOffset s="0" a="{rng.uniform(-1, 1)}" b="{rng.uniform(-0.01, 0.01)}" c="0" d="0"/>'
    secs = ""
    for k, s0 in enumerate(np.sort(rng.uniform(0, s, 2)).tolist()):
        def lanes(sign):
            out = ""
            for i in range(1, 4):
                w = f'<width sOffset="0" a="{rng.uniform(2.5, 4)}" b="{rng.uniform(-0.005, 0.005)}" c="0" d="0"/>'
                change = CHANGES[rng.integers(len(CHANGES))]
                attr = f' laneChange="{change}"' if change else ""
                change2 = CHANGES[rng.integers(len(CHANGES))]
                attr2 = f' laneChange="{change2}"' if change2 else ""
                mark = (f'<roadMark sOffset="0" type="{KINDS[rng.integers(5)]}"{attr}/>'
                        f'<roadMark sOffset="{rng.uniform(1, 30)}" type="{KINDS[rng.integers(5)]}"{attr2}/>')
                out += lane(sign * i, w, marks=mark)
            return out
        secs += section(0.0 if k == 0 else s0, left=lanes(1), right=lanes(-1))
    return document(road("1", s, "".join(geos), secs, offset=offset))


@pytest.mark.parametrize("seed", range(8))
def test_random_road_agrees_with_carla(tmp_path, seed):
    path = write(tmp_path, random_road(np.random.default_rng(seed)))
    c = compare_with_carla(path)
    assert c.waypoints > 100
    assert c.centre_p99_m <= 0.01, c
    assert c.width_max_m <= 1e-4
    assert c.change_mismatches_standard == 0
    assert c.change_mismatches_attributed == 0
