"""Every sample map against carla.Map: lane centres (p99 <= 1 cm at 1 m), widths, flags, links."""
import pytest
from xodr_samples import sample_map, sample_maps

carla = pytest.importorskip("carla")

from hmpc_env.road.opendrive import load_xodr
from hmpc_env.road.opendrive.carla_oracle import compare_with_carla, driving_successor_pairs

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("carla_oracle")

MAPS = sample_maps()


@pytest.fixture(scope="module")
def comparisons():
    return {p.name: compare_with_carla(p) for p in MAPS}


@pytest.mark.parametrize("path", MAPS, ids=[p.stem for p in MAPS])
def test_lane_centres_widths_and_flags_agree_with_carla(comparisons, path):
    c = comparisons[path.name]
    assert c.waypoints > 0
    assert c.centre_p99_m <= 0.01, f"{path.name}: p99 {c.centre_p99_m * 100:.3f} cm"
    assert c.width_max_m <= 1e-4
    assert c.change_mismatches_standard == 0
    assert c.change_mismatches_attributed == 0


@pytest.mark.parametrize("name", ["Town01.xodr", "multi_intersections.xodr"])
def test_lane_graph_matches_carla_topology(comparisons, name):
    if sample_map(name) is None:
        pytest.skip(f"{name} absent (set HMPC_MAPS_DIR)")
    assert driving_successor_pairs(load_xodr(sample_map(name))) == comparisons[name].topology


def test_lane_graph_contains_carla_links_except_tapered_lanes(comparisons):
    """Elsewhere CARLA misses junction entries of some esmini maps, and continues the same lane
    id where two_plus_one's lane tapers to zero width; ours holds every other CARLA link."""
    for path in MAPS:
        missing = comparisons[path.name].topology - driving_successor_pairs(load_xodr(path))
        if path.name == "two_plus_one.xodr":
            assert missing == {(("1", 3, -1), ("1", 4, -1))}
        else:
            assert not missing, (path.name, missing)
