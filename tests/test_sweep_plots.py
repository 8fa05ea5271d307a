"""hmpc plot-sweep on a small real sweep folder: `hmpc sweep` of a 2 x 2 grid of planner.beta41 /
planner.beta5 x 2 seeds of a shortened shared-control, plus one errored row (a part of its own)."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pyarrow as pa
import pyarrow.csv
import pyarrow.dataset
import pyarrow.parquet
import pytest

from hmpc_env.cli import main
from hmpc_env.config import ConfigError
from hmpc_env.sweep.plots import pareto_front, plot_sweep, read_sweep

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("sweep_plots")

SEEDS = 2


def _write_rows(folder, rows: list[dict]) -> None:
    table = pa.Table.from_pylist(rows)
    (folder / "rows").mkdir(parents=True)
    pyarrow.parquet.write_table(table, folder / "rows" / "part-0.parquet")
    pyarrow.csv.write_csv(table, folder / "rows.csv")


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep") / "sweep"
    assert main(["sweep", "shared-control", "--grid", "planner.beta41=0.5,4", "--grid", "planner.beta5=0.1,1",
                 "--episodes", str(SEEDS), "--set", "duration=1", "--set", "step_time=0.3", "--out", str(folder)]) == 0
    table = pyarrow.dataset.dataset(folder / "rows", format="parquet").to_table()
    row = table.slice(0, 1).to_pylist()[0]
    metrics = [f.name for f in table.schema if pa.types.is_floating(f.type) or pa.types.is_boolean(f.type)]
    bad = {**row, **{k: None for k in metrics if not k.startswith("planner.")}, "task_id": "errored", "seed": 99,
           "error": "RuntimeError: worker died"}  # an errored row: null metrics, left out of the plots
    pyarrow.parquet.write_table(pa.Table.from_pylist([bad], schema=table.schema), folder / "rows" / "zz-errored.parquet")
    return folder


def _is_image(path) -> bool:
    import matplotlib.image

    img = matplotlib.image.imread(path)
    return img.ndim == 3 and img.shape[0] > 100 and float(np.std(img[..., :3])) > 0.01  # not blank


def test_plot_sweep_writes_three_non_blank_figures(sweep_dir, tmp_path):
    sweep = read_sweep(sweep_dir)
    assert sweep.n == SEEDS * 4 and sweep.errors == 1  # the errored row is left out
    paths = plot_sweep(sweep_dir, metric="intervention_steer_mean_deg", out=tmp_path / "figs")
    assert [p.name for p in paths] == ["metric_intervention_steer_mean_deg.png", "intervention_vs_margin.png",
                                       "cycle_time.png"]
    assert all(_is_image(p) for p in paths)


def test_cli_plot_sweep_and_its_errors(sweep_dir, tmp_path, capsys):
    assert main(["plot-sweep", str(sweep_dir), "--metric", "jerk_rms", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "metric_jerk_rms.png").is_file()
    assert main(["plot-sweep", str(sweep_dir), "--metric", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "hmpc: error: --metric 'bogus'" in err and "jerk_rms" in err  # the columns are listed
    assert main(["plot-sweep", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err


def test_no_finished_row_is_a_clear_error(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps({"swept": ["planner.beta41"]}))
    _write_rows(tmp_path, [{"point": 0, "point_label": "beta41=1", "scenario": "s", "human": "h", "seed": 0,
                            "planner.beta41": 1.0, "error": "boom", "jerk_rms": None}])
    with pytest.raises(ConfigError, match="no row has finished"):
        plot_sweep(tmp_path)


def test_pareto_front_on_a_hand_made_table():
    # (intervention, margin): less intervention and more margin are better
    x = np.array([1.0, 2.0, 3.0, 2.5, 1.0, 4.0, np.nan])
    y = np.array([0.5, 1.0, 2.0, 0.9, 0.4, 2.0, 9.0])
    # 0: best intervention; 1, 2: each buys margin; 3 is beaten by 1, 4 by 0 (same x, less y),
    # 5 by 2 (same y, more x); a nan point is never on the front
    assert pareto_front(x, y).tolist() == [True, True, True, False, False, False, False]
    assert pareto_front([1.0, 1.0], [2.0, 2.0]).tolist() == [True, True]  # equal points dominate neither


def test_a_key_swept_over_names_is_plotted_by_name(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps({"swept": ["planner.lower.solver.backend", "planner.beta41"]}))
    rows = [{"point": i, "point_label": f"p{i}", "scenario": "s", "human": "drift", "seed": 0, "error": None,
             "planner.lower.solver.backend": name, "planner.beta41": b, "jerk_rms": 1.0 + i, "intervention_steer_mean_deg": 2.0 - i / 4,
             "min_clearance_m": 0.5 + i / 8, "min_boundary_margin_m": 1.0, "collided": i == 3}
            for i, (name, b) in enumerate(itertools.product(("rti", "sqp"), (0.5, 2.0)))]
    _write_rows(tmp_path, rows)
    paths = plot_sweep(tmp_path, metric="jerk_rms")
    assert len(paths) == 2 and all(_is_image(p) for p in paths)  # no cycle-time columns: no third figure
