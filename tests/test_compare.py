"""``hmpc compare``: a scripted and a learned driver, alone and under each kind of shared control,
on the sweep engine (issue 12 item 5)."""
from __future__ import annotations

import pytest

from hmpc_env.cli import main
from hmpc_env.compare import arms
from hmpc_env.sweep.store import read_rows


def test_arms_cover_every_controller_of_the_issue():
    names = [a.name for a in arms("lane-keep", "m.zip", "u.zip")]
    assert names == ["scripted", "scripted+hmpc", "learned", "learned+hmpc", "learned-under-hmpc+hmpc",
                     "learned+blend", "learned+filter", "auto"]
    assert {a.controller for a in arms("lane-keep", "m.zip", None)} == {"human", "hmpc", "blend", "filter", "auto"}


@pytest.mark.slow
def test_compare_a_learned_and_a_scripted_driver(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "shared-control", "--human-model", "shared-control", "--episodes", "2", "--seed", "5",
            "--set", "duration=1.5", "--set", "step_time=1", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for arm in ("scripted+hmpc", "learned+filter", "auto"):
        assert arm in text
    rows = read_rows(out).to_pylist()
    assert len(rows) == 7 * 2 and not any(r["error"] for r in rows)
    assert (out / "compare.png").stat().st_size > 10_000
    # the scripted driver steps the wheel to 36 deg at 1 s: alone it leaves its lane, hmpc takes the step away
    alone = [r for r in rows if r["point_label"] == "scripted"]
    shared = [r for r in rows if r["point_label"] == "scripted+hmpc"]
    assert all(r["intervention_steer_mean_deg"] == 0.0 for r in alone)
    assert all(r["intervention_steer_max_deg"] > 5.0 and not r["offroad"] for r in shared)
    assert main(argv) == 0  # resumed: nothing left to run, the same table
    assert len(read_rows(out).to_pylist()) == 14


def test_a_missing_model_is_named(tmp_path, capsys):
    assert main(["compare", "shared-control", "--human-model", str(tmp_path / "none.zip"), "--out",
                 str(tmp_path / "c")]) == 2
    assert "--human-model" in capsys.readouterr().err
