"""The benchmark report (python -m benchmarks) and the lower-level comparison's arithmetic."""
from __future__ import annotations

import pytest

from benchmarks.lower_level import BASELINE, markdown, summarise
from benchmarks.report import Benchmark, main, run


def test_quick_report_has_machine_versions_commands_and_tables(tmp_path):
    assert main(["--quick", "--only", "upper_level", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    for part in ("## Machine", "| cores |", "| casadi |", "load average", "python -m benchmarks --quick",
                 "`python benchmarks/upper_level.py --reps 20 --out "):
        assert part in text
    assert "total" in text.split("## upper-level", 1)[1]  # the script's own table is in its section
    assert (tmp_path / "upper_level.json").is_file()


def test_a_missing_script_is_reported_not_run(tmp_path):
    outcome = run(Benchmark("no_such_benchmark", "nothing"), tmp_path, quick=True)
    assert outcome.returncode is None and outcome.note.startswith("not run: benchmarks/no_such_benchmark.py")


def _rows(ms, cost=10.0, first=True, command=(0.5, 0.01)):
    return [{"ms": t, "cpu_ms": t, "level": "shared", "first": first, "iterations": 1, "cost": cost, "command": command} for t in ms]


def test_ratio_and_agreement_against_the_baseline():
    base = [{"ms": t, "cpu_ms": t, "ok": True, "iterations": 10, "cost": 10.0, "command": (0.5, 0.01)} for t in (24, 25, 26, 30)]
    table = summarise({BASELINE: {"s": base}, "rti": {"s": _rows([2.4, 2.5, 2.6, 9.0], cost=10.5)},
                       "sqp": {"s": _rows([4.0] * 4, first=False)}}, BASELINE)
    assert table["rti"]["ratio_to_baseline"] == pytest.approx(25.5 / 2.55)  # medians
    assert table["rti"]["agreement"]["cycles"] == 4
    assert table["rti"]["agreement"]["cost_rel"]["median"] == pytest.approx(0.05)
    assert table["rti"]["agreement"]["accel_mps2"]["max"] == 0.0
    assert table["sqp"]["agreement"] == {"cycles": 0}  # no cycle served by the first level: nothing compared
    assert "| rti | 4 | 2.55 |" in markdown(table)
