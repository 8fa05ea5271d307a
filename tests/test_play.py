"""Drive it yourself (issue 14): key events to commands, recordings that replay exactly, the HUD
in a headless screenshot, and the play / replay commands end to end (SDL's dummy driver)."""
from __future__ import annotations

import json
import os
from math import radians

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from hmpc_env.cli import main
from hmpc_env.config import ControlsConfig
from hmpc_env.controllers import make_controller
from hmpc_env.errors import ConfigError
from hmpc_env.humans.interactive import KeyboardHuman
from hmpc_env.play.controls import Keys, gamepad_command, keyboard_command
from hmpc_env.play.recording import drive, load, replay
from hmpc_env.scenario_args import make_env

CFG = ControlsConfig()


def _hold(keys: Keys, steps: int, start=(0.0, 0.0), dt: float = 0.1) -> np.ndarray:
    cmd = np.array(start)
    for _ in range(steps):
        cmd = keyboard_command(keys, cmd, dt, CFG)
    return cmd


def test_the_wheel_turns_holds_and_returns_slowly():
    assert _hold(Keys(left=True), 10)[1] == pytest.approx(radians(CFG.steer_rate_deg))  # 1 s at 30 deg/s
    assert _hold(Keys(right=True), 100)[1] == pytest.approx(-radians(CFG.steer_max_deg))  # the end stop
    held = _hold(Keys(left=True, right=True), 10, start=(0.0, 0.3))
    assert held[1] == pytest.approx(0.3)  # both keys: the wheel holds its angle
    back = _hold(Keys(), 10, start=(0.0, 0.3))
    assert back[1] == pytest.approx(0.3 - radians(CFG.return_rate_deg))  # released: back at 8 deg/s
    assert _hold(Keys(), 100, start=(0.0, -0.3))[1] == 0.0  # and stops at the centre
    assert _hold(Keys(throttle=True), 1)[0] == CFG.throttle
    assert _hold(Keys(throttle=True, brake=True), 1)[0] == -CFG.brake  # brake wins
    assert _hold(Keys(), 1)[0] == CFG.coast


def test_gamepad_axes_steer_and_pedal():
    rest = (0.0, 0.0, 0.0, 0.0, -1.0, -1.0)
    assert np.allclose(gamepad_command(rest, CFG), [CFG.coast, 0.0])
    full_left_throttle = (-1.0, 0.0, 0.0, 0.0, -1.0, 1.0)
    assert np.allclose(gamepad_command(full_left_throttle, CFG), [CFG.throttle, radians(CFG.steer_max_deg)])
    assert gamepad_command((0.03, 0, 0, 0, 1.0, 1.0), CFG)[1] == 0.0  # inside the dead zone
    assert gamepad_command((0.0, 0, 0, 0, 1.0, 1.0), CFG)[0] == -CFG.brake  # brake wins


def _script(tracker, presses: dict):
    """An on_step hook posting key events at given steps: {step: [(type, key), ...]}."""
    import pygame

    def on_step(episode) -> bool:
        for kind, key in presses.get(len(episode.steps), []):
            pygame.event.post(pygame.event.Event(kind, key=key))
        return True

    return on_step


def _keyboard_drive(scenario: str, controller: str, presses: dict, steps: int, overrides=None, frames=None):
    import pygame

    from hmpc_env.play.window import KeyTracker

    pygame.display.init()
    env = make_env(scenario, overrides or {}, render=frames is not None)
    tracker = KeyTracker()
    human = KeyboardHuman(env.unwrapped.scenario, tracker.keys)
    for kind, key in presses.get(0, []):
        pygame.event.post(pygame.event.Event(kind, key=key))
    episode, recording = drive(env, make_controller(controller, env), 4, driver=human, max_steps=steps,
                               frames=frames, on_step=_script(tracker, presses))
    return env, episode, recording


def test_injected_key_events_give_the_expected_commands():
    import pygame

    presses = {0: [(pygame.KEYDOWN, pygame.K_LEFT), (pygame.KEYDOWN, pygame.K_w)],
               2: [(pygame.KEYUP, pygame.K_LEFT)], 8: [(pygame.KEYDOWN, pygame.K_s)]}
    _, episode, rec = _keyboard_drive("shared-control", "human", presses, 12)
    assert len(episode.steps) == 12
    expected, cmd = [], np.zeros(2)
    for k in range(13):  # the human proposes at reset and after each step, reading the keys then
        keys = Keys(left=k < 3, throttle=True, brake=k >= 9)
        cmd = keyboard_command(keys, cmd, 0.1, CFG)
        expected.append(cmd)
    assert np.array_equal(rec.human, np.array(expected))
    assert np.array_equal(rec.action, rec.human[:-1].astype(np.float32))  # applied unchanged (float32 in info)


def test_a_planner_drive_replays_bit_for_bit(tmp_path):
    """Recorded with the planner's deterministic budget (planner.lower.budget = iterations): the
    wall-clock budget is its one source of non-determinism (the README's exactness note)."""
    import pygame

    presses = {0: [(pygame.KEYDOWN, pygame.K_UP)], 10: [(pygame.KEYDOWN, pygame.K_RIGHT)],
               14: [(pygame.KEYUP, pygame.K_RIGHT)]}
    _, episode, rec = _keyboard_drive("left-turn", "hmpc", presses, 30, {"planner": {"lower": {"budget": "iterations"}}})
    path = rec.save(tmp_path / "drive")
    loaded = load(path)
    assert loaded.meta["config"]["planner"]["lower"]["budget"] == "iterations"
    assert np.any(np.abs(loaded.action - loaded.human[:-1]) > 1e-3)  # the planner did act on the input
    _, again, result = replay(loaded)
    assert result.exact, result
    assert np.array_equal(again.ego, loaded.ego) and np.array_equal(again.obs, loaded.obs)
    other, _, changed = replay(loaded, controller="human")  # another controller: another trajectory
    assert not changed.exact


def test_hud_screenshot_shows_the_intervention_bar_grow():
    """Holding the wheel left on Scenario III's 5 m lane: the planner keeps the car in it and the
    HUD's intervention bar grows from nothing."""
    import pygame

    from hmpc_env.play.hud import INTERVENTION, PANEL_WIDTH
    from hmpc_env.play.view import SIZE

    frames: list = []
    _, episode, _ = _keyboard_drive("shared-control", "hmpc", {0: [(pygame.KEYDOWN, pygame.K_LEFT)]}, 16,
                                    frames=frames)
    first, last = frames[0], frames[-1]
    assert first.shape == (SIZE[1], SIZE[0] + PANEL_WIDTH, 3)
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 20 and first.std() > 20  # not blank

    def bar(frame) -> int:
        return int(np.all(frame[:, SIZE[0]:] == INTERVENTION, axis=-1).sum())

    assert abs(episode.steps[-1]["intervention_steer"]) > radians(15)
    assert bar(last) > 5 * bar(first) + 300


@pytest.mark.slow
def test_play_records_and_replay_draws_a_video(tmp_path, capsys):
    path, video = tmp_path / "drive.npz", tmp_path / "replay.gif"
    assert main(["play", "shared-control", "--controller", "human", "--max-steps", "15", "--fast",
                 "--record", str(path)]) == 0
    assert path.exists()
    assert load(path).meta["config"]["planner"]["lower"]["budget"] == "iterations"  # --record: replayable
    assert main(["replay", str(path), "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert "bit-exact over 15 steps" in out and video.stat().st_size > 0
    # the drive trains a surrogate (behaviour cloning) that drives as human: model:PATH
    model = tmp_path / "clone"
    assert main(["train-human", "--from-recordings", str(path), "--out", str(model), "--epochs", "3"]) == 0
    assert main(["eval", "shared-control", "--controller", "hmpc", "--human", f"model:{model}.zip",
                 "--set", "duration=1.5"]) == 0
    assert main(["train-human", "shared-control", "--from-recordings", str(path), "--out", str(model)]) == 2
    assert "come from the recordings" in capsys.readouterr().err


def test_bad_recordings_and_a_missing_gamepad_are_clear_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="no such recording"):
        load(tmp_path / "nothing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    assert main(["replay", str(tmp_path / "other.npz")]) == 2
    assert "not an hmpc recording" in capsys.readouterr().err
    assert main(["play", "shared-control", "--human", "gamepad", "--max-steps", "1"]) == 2
    assert "no gamepad" in capsys.readouterr().err


@pytest.mark.slow  # trains a network
def test_behaviour_cloning_reproduces_the_recorded_human(tmp_path):
    from stable_baselines3 import PPO

    from hmpc_env.play.bc import fit_bc, pairs

    env = make_env("left-turn", {"human": "lane-keep"}, render=False)
    _, rec = drive(env, make_controller("human", env), 0, max_steps=60)
    saved = fit_bc([rec.save(tmp_path / "drive")], tmp_path / "bc", epochs=150, env=env)
    assert saved.exists()
    sidecar = json.loads((tmp_path / "bc.json").read_text())
    assert sidecar["format"] == "hmpc-human/1" and sidecar["algo"] == "ppo" and sidecar["under"] == "none"
    assert sidecar["env"]["action"] == "physical" and sidecar["env"]["observed_vehicles"] == 5
    obs, act = pairs([rec])
    act = np.clip(act, env.action_space.low, env.action_space.high)
    predicted, _ = PPO.load(saved, device="cpu").predict(obs, deterministic=True)
    scale = env.action_space.high - env.action_space.low
    fitted = np.mean(((predicted - act) / scale) ** 2)
    zero = np.mean((act / scale) ** 2)
    assert fitted < 0.25 * zero, (fitted, zero)


def test_hud_text_survives_pygame_quit():
    """The HUD's fonts are made once per process; a drive that ends with pygame.quit() (a closed
    window, another test) left them invalid and the next frame raised 'Invalid font'."""
    import pygame

    from hmpc_env.play.hud import _fonts

    small, _ = _fonts()
    small.render("before quit", True, (255, 255, 255))
    pygame.quit()
    surface = small.render("after quit", True, (255, 255, 255))
    assert surface.get_width() > 10
