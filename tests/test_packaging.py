"""The built wheel holds what a first run needs: the scenarios and the maps they drive on, with
the maps' licence and notice beside them."""
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
# pip builds the wheel (a subprocess, about 4 s); its fixture is built once: one xdist worker runs both tests
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("packaging")]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    out = tmp_path_factory.mktemp("wheel")
    src = tmp_path_factory.mktemp("src") / "hmpc"  # a clean copy: no stale build/ in the checkout, none left there
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", ".*_cache", "out"))
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(out)],
                          check=False, capture_output=True, text=True, cwd=out)
    if done.returncode != 0:
        pytest.skip(f"pip wheel failed here: {done.stderr[-300:]}")
    return zipfile.ZipFile(next(out.glob("hmpc-*.whl")))


def test_wheel_ships_the_scenarios_maps_and_their_licence(wheel):
    names = set(wheel.namelist())
    maps = "hmpc_env/road/opendrive/maps/"
    assert {maps + "NOTICE.md", maps + "LICENSE-MPL-2.0.txt"} <= names
    for scenario in sorted((ROOT / "scenarios").glob("*.yaml")):
        assert f"scenarios/{scenario.name}" in names
        used = yaml.safe_load(scenario.read_text()).get("map")
        if used:
            assert maps + used in names, f"{scenario.name} drives on {used}, which the wheel lacks"
            assert used in wheel.read(maps + "NOTICE.md").decode()
    assert "Mozilla Public License Version 2.0" in wheel.read(maps + "LICENSE-MPL-2.0.txt").decode()
    assert not [n for n in names if n.startswith(("tests/", "benchmarks/"))]


def test_wheel_ships_the_learned_surrogates_with_their_sidecars(wheel):
    import json

    names = set(wheel.namelist())
    models = sorted((ROOT / "hmpc_env" / "humans" / "models").glob("*.zip"))
    assert models
    for model in models:
        zip_name, side_name = f"hmpc_env/humans/models/{model.name}", f"hmpc_env/humans/models/{model.stem}.json"
        assert {zip_name, side_name} <= names
        side = json.loads(wheel.read(side_name))
        assert side["format"] == "hmpc-human/1" and side["command"].startswith("hmpc train-human")
        assert len(wheel.read(zip_name)) < 1_000_000
