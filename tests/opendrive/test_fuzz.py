"""Seeded mutations of small maps: each loads and converts, or raises an OpenDriveError naming the
file and the element, within a second; never another exception type, never a hang."""
from collections import Counter

import pytest
from xodr_fuzz import base_maps, cases, real_maps, run_case
from xodr_samples import maps_dir

CASES = 100  # per seed: 500 in a full run (five seeds), seed 0's 100 in the fast loop (-m "not slow")
LIMIT_S = 1.0


@pytest.mark.parametrize("seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in (1, 2, 3, 4))])
def test_mutated_maps_give_a_network_or_a_located_opendrive_error(seed):
    maps = base_maps() | real_maps(maps_dir(), max_bytes=15_000)
    counts, failures = Counter(), []
    for _, file, what, text in cases(CASES, seed, maps):
        out = run_case(file, text, LIMIT_S)
        counts[out.kind] += 1
        if out.kind not in ("ok", "opendrive_error"):
            failures.append(f"{out.kind} {file} ({what}): {out.detail}")
    assert not failures, "\n".join(failures[:20])
    assert counts["ok"] > 0.1 * CASES and counts["opendrive_error"] > 0.3 * CASES, counts  # both kinds exercised


def test_the_mutations_are_seeded():
    maps = base_maps()
    first = [(f, w, t) for _, f, w, t in cases(20, 7, maps)]
    assert first == [(f, w, t) for _, f, w, t in cases(20, 7, maps)]
