"""A first run that needs nothing but the README (issue 10, items 6 and 7): scenario names and
gym ids, close-name suggestions, --version, --video checked up front, actions checked, and no
process-wide side effects on import."""
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401  (registers the envs)
from hmpc_env import cli
from hmpc_env.cli import main, resolve_scenario
from hmpc_env.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_names_gym_ids_and_paths_resolve():
    assert resolve_scenario("left-turn") == "left-turn"
    assert resolve_scenario("HMPCLeftTurn-v0") == "left-turn"
    assert resolve_scenario("hmpcleftturn-v0") == "left-turn"
    assert resolve_scenario("HMPCMap-v0") == "map-left-turn"  # the env's default scenario
    assert resolve_scenario("Left-Turn") == "left-turn"
    assert resolve_scenario("some/where.yaml") == "some/where.yaml"
    with pytest.raises(ConfigError, match="did you mean 'left-turn'"):
        resolve_scenario("left-trun")
    with pytest.raises(ConfigError, match="did you mean 'HMPCLeftTurn-v0'"):
        resolve_scenario("HMPCLeftTrun-v0")
    with pytest.raises(ConfigError, match="unknown scenario 'zzz' \\(scenarios: commonroad, grid"):
        resolve_scenario("zzz")


def test_hmpc_eval_takes_a_gym_id(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["eval", "HMPCLeftTurn-v0", "--set", "duration=0.3", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["scenario"] == "left-turn"


def test_hmpc_eval_unknown_scenario_suggests_close_names(capsys):
    assert main(["eval", "overtak"]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'overtak'; did you mean 'overtake'" in err and "Traceback" not in err


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.build_parser().parse_args(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith("hmpc ")


@pytest.mark.parametrize("path", ["out/a.webp", "out/noext"])
def test_video_format_is_checked_before_the_episode(path, monkeypatch, capsys):
    def never(*a, **k):
        raise AssertionError("the env was built before --video was checked")

    monkeypatch.setattr(cli, "_make_env", never)
    assert main(["eval", "left-turn", "--video", path]) == 2
    assert "unknown video format" in capsys.readouterr().err


def test_video_needs_ffmpeg_for_mp4_only(monkeypatch):
    from hmpc_env import video

    real = video.importlib.util.find_spec
    monkeypatch.setattr(video.importlib.util, "find_spec", lambda n: None if n == "imageio_ffmpeg" else real(n))
    assert "imageio-ffmpeg" in video.video_problem("x.mp4")
    assert video.video_problem("x.gif") is None  # a GIF needs imageio alone (the test extra has it)


def test_gif_frames_are_resized_not_sliced():
    from hmpc_env.video import resize

    frame = np.zeros((4, 6, 3), np.uint8)
    frame[:, 1::2] = 255  # one-pixel stripes: slicing [::2] keeps only the black ones
    small = resize(frame, 0.5)
    assert small.shape == (2, 3, 3) and np.all(np.abs(small.astype(int) - 128) <= 1)  # the stripes' mean


BAD_ACTIONS = [{"accel": 1.0}, 1 + 2j, [1j, 0.0], "0.1", b"01", ["1", 2], None, [True, False],
               [0.0], [0.0, 0.0, 0.0], [[0.0, 0.0]], [np.nan, 0.0], [0.0, np.inf], [1.0, [2.0]]]


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=[repr(a) for a in BAD_ACTIONS])
def test_bad_actions_are_rejected_naming_the_action_space(action):
    env = gym.make("HMPCLeftTurn-v0")
    env.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match=r"HMPCLeftTurn-v0: an action is 2 real numbers.*action space "
                                                      r"Box\(\[-7, -0.628\], \[3, 0.628\]\)"):
        env.step(action)


def test_good_actions_of_any_real_type_step():
    env = gym.make("HMPCLeftTurn-v0")
    env.reset(seed=0)
    for action in ([0.5, 0.0], (0, 0), np.array([1, 0], np.int64), np.array([0.5, 0.01], np.float32), [10.0, 2.0]):
        obs, *_ = env.step(action)
        assert env.observation_space.contains(obs)


def test_importing_hmpc_sets_no_matplotlib_backend_or_sdl_driver():
    code = """
import os, sys
import matplotlib
import hmpc_env, planners, hmpc_env.plots, hmpc_env.cli, hmpc_env.video, hmpc_env.envs.scenarios, hmpc_env.envs.map_env
import planners.hierarchical
import gymnasium as gym
env = gym.make("HMPCLeftTurn-v0", render_mode="rgb_array")
env.reset(seed=0)
frame = env.render()
print(matplotlib.rcParams._get_backend_or_none(), os.environ.get("SDL_VIDEODRIVER"), float(frame.std()) > 1.0)
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "SDL_VIDEODRIVER")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert done.stdout.split() == ["None", "None", "True"], done.stdout + done.stderr
