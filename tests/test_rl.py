"""Issue 12: the env for learning, human-likeness, learned drivers (train, save, load, use
everywhere a scripted one goes) and HMPCPolicy under SB3's predict contract."""
from __future__ import annotations

import itertools
import json
import warnings
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import hmpc_env  # noqa: F401
from hmpc_env.config import ConfigError, HumanLikenessConfig
from hmpc_env.envs.spaces import to_normalized, to_physical
from hmpc_env.humans.likeness import Imperfections
from planners.types import VehicleParams

# its module-scoped fixture is built once: under xdist every test of the module runs in one worker
pytestmark = pytest.mark.xdist_group("rl")


def _episode_return(env_id: str, config: dict, policy, seed: int = 0) -> tuple[float, dict]:
    env = gym.make(env_id, config=config)
    _, info = env.reset(seed=seed)
    total, n = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(policy(info, n))
        total, n = total + r, n + 1
        if term or trunc:
            return total, info


# ---- item 1: the env for learning -------------------------------------------------------------
@pytest.mark.parametrize("observation", ["vector", "preview", "kinematics"])
def test_check_env_passes_without_a_warning_under_normalized(observation):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make("HMPCSharedControl-v0", config={"action": "normalized", "observation": observation,
                                                   "normalize_observation": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)
    space = env.observation_space
    assert np.all(space.low == -1) and np.all(space.high == 1)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step(env.action_space.sample())
        assert space.contains(obs)


def test_normalized_action_zero_is_no_input_and_maps_piecewise():
    p = VehicleParams()
    assert np.allclose(to_physical([0.0, 0.0], p), [0.0, 0.0])
    assert np.allclose(to_physical([-1.0, -1.0], p), [p.accel_min, -p.steer_max])
    assert np.allclose(to_physical([1.0, 0.5], p), [p.accel_max, 0.5 * p.steer_max])
    u = np.array([[-3.5, 0.2], [1.5, -0.6]])
    assert np.allclose(to_physical(to_normalized(u, p), p), u)
    env = gym.make("HMPCSharedControl-v0", config={"action": "normalized"})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert np.allclose(info["applied_action"], [p.accel_max, 0.0])  # info stays physical
    _, _, _, _, info = env.step(np.array([-0.5, 0.0], dtype=np.float32))
    assert np.allclose(info["applied_action"], [0.5 * p.accel_min, 0.0])


def test_reward_ranks_calm_driving_above_crashing_and_leaving_the_road():
    human = lambda info, n: info["human_action"]
    calm, info = _episode_return("HMPCSharedControl-v0", {"human": "lane-keep"}, human)
    assert not (info["offroad"] or info["collided"])
    offroad, info = _episode_return("HMPCSharedControl-v0", {"human": "step-steer"}, human)
    assert info["offroad"] and offroad < calm
    speeding, _ = _episode_return("HMPCSharedControl-v0", {}, lambda i, n: np.array([3.0, 0.0]))
    assert speeding < calm  # progress pays only up to the speed limit
    # left turn: waiting for the oncoming car then turning arrives; not waiting collides
    wait = lambda info, n: info["human_action"] if n >= 60 else np.array([-2.0, info["human_action"][1]])
    waited, info = _episode_return("HMPCLeftTurn-v0", {}, wait)
    assert info["arrived"]
    crashed, info = _episode_return("HMPCLeftTurn-v0", {}, human)
    assert info["collided"] and crashed < waited - 50


def test_time_to_collision_of_discs_at_held_velocities():
    from types import SimpleNamespace as Car

    from hmpc_env.metrics import time_to_collision

    def car(x, y, vx, vy=0.0):
        return Car(position=np.array([x, y]), velocity=np.array([vx, vy]), LENGTH=4.7, WIDTH=1.8)

    ego = car(0.0, 0.0, 5.0)
    r = np.sqrt(4.7 * 1.8)  # two discs of radius sqrt(L W) / 2
    assert np.isclose(time_to_collision(ego, [car(20.0, 0.0, -5.0)]), (20.0 - r) / 10.0)  # head on
    assert time_to_collision(ego, [car(20.0, 3.75, -5.0)]) == np.inf  # the next lane passes
    assert time_to_collision(ego, [car(-20.0, 0.0, 4.0)]) == np.inf  # a slower car behind falls back
    assert time_to_collision(ego, [car(2.0, 0.5, 5.0)]) == 0.0  # already touching
    assert np.isclose(time_to_collision(ego, [car(30.0, 0.0, 0.0), car(12.0, 0.0, 1.0)]), (12.0 - r) / 4.0)
    assert time_to_collision(ego, []) == np.inf


def test_ttc_looks_at_the_envs_nearby_vehicles():
    from hmpc_env.metrics import TTC_RADIUS, time_to_collision

    env = gym.make("HMPCOvertake-v0", config={"obstacle_jitter": 0.0})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    base = env.unwrapped
    ego, near = base.vehicle, base.nearby_vehicles(TTC_RADIUS)
    assert near and ego not in near  # the stationary car ahead; never the ego (a disc overlapping itself)
    assert all(np.hypot(*(v.position - ego.position)) <= TTC_RADIUS for v in near)
    assert info["ttc_s"] == time_to_collision(ego, near) < np.inf


def test_reward_penalises_a_collision_course_before_the_collision():
    env = gym.make("HMPCOvertake-v0", config={"obstacle_jitter": 0.0})
    _, info = env.reset(seed=0)
    terms = []
    while True:  # straight at the stationary car in the ego's lane
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0]))
        terms.append((info["ttc_s"], info["rewards"]["ttc"]))
        if term or trunc:
            break
    assert info["collided"]
    ttc, pen = np.array(terms).T
    assert pen[0] == 0.0 and np.all(np.diff(pen[ttc < 3.0]) > 0) and pen[-2] > 0.5  # grows as it closes
    assert np.all(pen[ttc >= 3.0] == 0.0)


def test_reward_weights_are_keys():
    _, info = _episode_return("HMPCSharedControl-v0", {"human": "step-steer", "reward": {"offroad": 0.0}},
                              lambda i, n: i["human_action"])
    assert info["offroad"] and set(info["rewards"]) >= {"progress", "speeding", "jerk", "lat_acc", "lane",
                                                         "ttc", "collision", "offroad", "arrival"}
    with pytest.raises(ConfigError, match="reward.jerk"):
        gym.make("HMPCSharedControl-v0", config={"reward": {"jerk": -1}})


# ---- item 2: human-likeness -------------------------------------------------------------------
def test_imperfections_delay_noise_and_lapses_are_seeded():
    cfg = HumanLikenessConfig(delay_steps=2, lapse_rate=2.0, lapse_min_s=0.5, lapse_max_s=0.5)
    imp = Imperfections(cfg, 0.1, [-1, -1], [1, 1])
    imp.reset(np.random.default_rng(0))
    out = [imp.act(np.array([k, 0.0]) / 10) for k in range(5)]
    assert np.allclose([o[0] for o in out], [0.0, 0.0, 0.0, 0.1, 0.2])  # two steps late
    seen = [imp.observe(np.array([float(k)]))[0] for k in range(100)]
    frozen = sum(a == b for a, b in itertools.pairwise(seen))
    assert 10 < frozen < 90  # lapses happen and end
    again = Imperfections(cfg, 0.1, [-1, -1], [1, 1])
    again.reset(np.random.default_rng(0))
    [again.act(np.zeros(2)) for _ in range(5)]
    assert [again.observe(np.array([float(k)]))[0] for k in range(100)] == seen
    noisy = Imperfections(HumanLikenessConfig(action_noise=0.1), 0.1, [-1, -1], [1, 1])
    noisy.reset(np.random.default_rng(1))
    spread = np.std([noisy.act(np.zeros(2)) for _ in range(400)], axis=0)
    assert np.allclose(spread, 0.1, atol=0.02)


def test_human_likeness_keys_are_validated():
    with pytest.raises(ConfigError, match="lapse_max_s"):
        gym.make("HMPCSharedControl-v0", config={"human_likeness": {"lapse_min_s": 2.0, "lapse_max_s": 1.0}})


# ---- items 3, 4: train, save, load, drive ----------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A short real PPO run on the shared-control road (a straight 5 m lane) and its evaluation."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    from hmpc_env.rl.envs import training_overrides
    from hmpc_env.rl.train import env_factory, train

    out = tmp_path_factory.mktemp("rl") / "sc.zip"
    sets = {"duration": 6.0, "human_likeness": {"delay_steps": 1, "action_noise": 0.02}}
    model = train("shared-control", "ppo", 6144, out=out, seed=3, eval_freq=3072, eval_episodes=2,
                  overrides=sets, progress=False, hyper={"n_steps": 1024, "batch_size": 256})
    env = make_vec_env(env_factory("shared-control", training_overrides(sets), "none"), n_envs=1, seed=77)
    learned, _ = evaluate_policy(model, env, n_eval_episodes=4, deterministic=True)
    rng = np.random.default_rng(0)

    class Random:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return rng.uniform(-1, 1, size=(len(obs), 2)).astype(np.float32), None

    random, _ = evaluate_policy(Random(), env, n_eval_episodes=4)
    return {"path": out, "model": model, "learned": learned, "random": random}


@pytest.mark.slow
def test_short_training_beats_a_random_policy(trained):
    assert trained["learned"] > trained["random"] + 20, trained
    side = json.loads(trained["path"].with_suffix(".json").read_text())
    assert side["format"] == "hmpc-human/1" and side["algo"] == "ppo"
    assert side["env"]["action"] == "normalized" and side["env"]["human_likeness"]["delay_steps"] == 1
    assert (trained["path"].parent / "sc-eval" / "evaluations.npz").exists()
    assert list((trained["path"].parent / "sc-checkpoints").glob("sc_*_steps.zip"))
    # --keep best: OUT is the best evaluation's policy, the last one is beside it
    best = trained["path"].parent / "sc-best" / "best_model.zip"
    assert trained["path"].read_bytes() == best.read_bytes() and (trained["path"].parent / "sc-last.zip").exists()


@pytest.mark.slow
def test_save_load_round_trip_drives_as_trained(trained):
    from hmpc_env.humans import make_human
    from hmpc_env.humans.learned import load_model

    model, meta = load_model(trained["path"])
    assert meta["algo"] == "ppo"
    for a, b in zip(model.policy.parameters(), trained["model"].policy.parameters()):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())
    # physical action, vector observation env: the driver builds its own trained observation
    env = gym.make("HMPCSharedControl-v0", config={"human": f"model:{trained['path']}", "duration": 3.0})
    obs, info = env.reset(seed=5)
    assert isinstance(env.unwrapped.human, type(make_human(f"model:{trained['path']}", env.unwrapped.scenario)))
    actions = []
    done = False
    while not done:
        actions.append(info["human_action"])
        obs, r, term, trunc, info = env.step(info["human_action"])
        done = term or trunc
    assert env.action_space.contains(np.asarray(actions[5], dtype=np.float32))
    assert np.ptp(np.asarray(actions)[:, 0]) > 0  # it acts on what it sees
    env.reset(seed=5)
    first = env.unwrapped.human_proposal()
    env.reset(seed=5)
    assert np.allclose(env.unwrapped.human_proposal(), first)  # deterministic by default


@pytest.mark.slow
def test_learned_human_errors_name_the_file(trained, tmp_path):
    with pytest.raises(ConfigError, match="no such model file"):
        gym.make("HMPCSharedControl-v0", config={"human": f"model:{tmp_path / 'none.zip'}"})
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(ConfigError, match="bad.zip is not an SB3 model zip"):
        gym.make("HMPCSharedControl-v0", config={"human": f"model:{bad}"})
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("hello.txt", "x")
    with pytest.raises(ConfigError, match="other.zip is not an SB3 model zip"):
        gym.make("HMPCSharedControl-v0", config={"human": f"model:{other}"})
    # the same model with a sidecar claiming another observation: the spaces differ
    copy = tmp_path / "copy.zip"
    copy.write_bytes(trained["path"].read_bytes())
    side = json.loads(trained["path"].with_suffix(".json").read_text())
    side["env"]["observation"] = "kinematics"
    copy.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(ConfigError, match=r"copy.zip: the model was trained for the observation space"):
        gym.make("HMPCSharedControl-v0", config={"human": f"model:{copy}"}).reset(seed=0)
    side["env"].update(observation="preview", action="physical")
    copy.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(ConfigError, match=r"copy.zip: the model was trained for the action space"):
        gym.make("HMPCSharedControl-v0", config={"human": f"model:{copy}"}).reset(seed=0)


@pytest.mark.slow
def test_learned_human_in_eval_and_stress(trained, capsys, tmp_path):
    from hmpc_env.cli import main

    spec = f"model:{trained['path']}"
    out = tmp_path / "eval.json"
    assert main(["eval", "shared-control", "--controller", "human", "--human", spec, "--set", "duration=2",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["human"] == spec
    assert main(["eval", "shared-control", "--controller", "human", "--human", "model:/nope.zip"]) == 2
    assert "no such model file /nope.zip" in capsys.readouterr().err
    stress = tmp_path / "stress.json"
    assert main(["stress", "shared-control", "--episodes", "2", "--controller", "human", "--human", spec,
                 "--human", spec + "?sample", "--set", "duration=2", "--json", str(stress)]) == 0
    doc = json.loads(stress.read_text())
    assert [e["human"] for e in doc["episodes"]] == [spec, spec + "?sample"]
    assert f"--human '{spec}'" in doc["episodes"][0]["command"] or f"--human {spec}" in doc["episodes"][0]["command"]


def test_same_seed_same_model(tmp_path):
    from hmpc_env.rl.train import train

    sets = {"duration": 2.0}
    a = train("shared-control", "ppo", 256, out=tmp_path / "a.zip", seed=4, eval_freq=10_000, overrides=sets,
              progress=False, hyper={"n_steps": 128, "batch_size": 64, "n_epochs": 2})
    b = train("shared-control", "ppo", 256, out=tmp_path / "b.zip", seed=4, eval_freq=10_000, overrides=sets,
              progress=False, hyper={"n_steps": 128, "batch_size": 64, "n_epochs": 2})
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters()):
        assert np.array_equal(pa.detach().numpy(), pb.detach().numpy())


def test_pretraining_imitates_the_automation_then_trains(tmp_path):
    """--pretrain auto: the planner drives demonstrations, the policy's mean is fitted to them."""
    from hmpc_env.rl.imitation import demonstrations
    from hmpc_env.rl.train import train

    sets = {"duration": 2.0}
    obs, act, stats = demonstrations("overtake", {**sets, "action": "normalized", "observation": "preview",
                                                  "normalize_observation": True, "human": "idle"}, 1, 0, progress=False)
    assert obs.shape == (20, 46) and act.shape == (20, 2) and stats == {"episodes": 1, "arrived": 0, "pairs": 20}
    assert np.all(np.abs(act) <= 1.0) and act[:, 0].max() > 0.1  # normalized; the planner speeds up to 8 m/s
    train("overtake", "ppo", 256, out=tmp_path / "p.zip", seed=4, eval_freq=10_000, overrides=sets,
                  progress=False, hyper={"n_steps": 128, "batch_size": 64, "n_epochs": 1}, pretrain="auto", demos=1,
                  pretrain_epochs=300)
    side = json.loads((tmp_path / "p.json").read_text())
    assert side["pretrained"]["by"] == "auto" and side["pretrained"]["pairs"] == 20
    assert side["pretrained"]["loss"] < 0.01  # the fit imitates: mean squared error over each axis' range
    with pytest.raises(ConfigError, match="--pretrain"):
        train("overtake", "sac", 256, out=tmp_path / "q.zip", overrides=sets, progress=False, pretrain="auto")


def test_dagger_labels_the_learners_states_and_the_imitation_is_evaluated_before_rl(tmp_path):
    """--dagger: the learner drives (beta: the automation's share), the planner labels every state
    it reaches; the policy RL starts from is evaluated, so keep=best can return it."""
    from stable_baselines3 import PPO

    from hmpc_env.rl.envs import make_training_env
    from hmpc_env.rl.imitation import demonstrations
    from hmpc_env.rl.train import train

    sets = {"duration": 2.0, "action": "normalized", "observation": "preview", "normalize_observation": True,
            "human": "idle"}
    brake = PPO("MlpPolicy", make_training_env("overtake", sets, "none"), seed=0, device="cpu")
    brake.policy.predict = lambda obs, deterministic=True: (np.array([-1.0, 0.0], dtype=np.float32), None)
    obs_l, act, _ = demonstrations("overtake", sets, 1, 0, progress=False, learner=brake.policy, beta=0.0)
    obs_auto, _, _ = demonstrations("overtake", sets, 1, 0, progress=False)
    assert act[1:, 0].max() > 0.1  # labels: the automation still asks to speed up where the learner brakes
    assert np.allclose(obs_l[0], obs_auto[0]) and not np.allclose(obs_l[-1], obs_auto[-1])  # the learner's states
    train("overtake", "ppo", 128, out=tmp_path / "d.zip", seed=4, eval_freq=10_000, eval_episodes=1,
          overrides={"duration": 2.0}, progress=False, hyper={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
          pretrain="auto", demos=1, dagger=2, pretrain_epochs=20)
    side = json.loads((tmp_path / "d.json").read_text())
    assert [r["beta"] for r in side["pretrained"]["dagger"]] == [0.5, 0.25]
    assert side["pretrained"]["pairs"] == 60  # 3 x 20 steps of 2 s, all labelled
    assert len(np.load(tmp_path / "d-eval" / "evaluations.npz")["timesteps"]) == 1  # at the start, eval_freq unmet


def test_train_human_cli_errors():
    from hmpc_env.cli import main

    assert main(["train-human", "shared-control", "--timesteps", "10", "--out", "/tmp/x.zip",
                 "--set", "human_likeness.delay=1"]) == 2


# ---- item 3: the planner inside step; item 7: HMPCPolicy under SB3's contract --------------------
def test_training_env_under_hmpc_is_built_from_a_picklable_factory():
    import pickle

    from hmpc_env.rl.envs import training_overrides
    from hmpc_env.rl.train import env_factory

    factory = pickle.loads(pickle.dumps(env_factory("shared-control", training_overrides({"duration": 1.0}), "hmpc")))
    env = factory()
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(10):
        obs, r, term, trunc, info = env.step(np.array([1.0, 1.0], dtype=np.float32))  # full throttle, full left
        total += r
    assert info["human_input"][1] == pytest.approx(VehicleParams().steer_max)
    assert "plan_level" in info and info["applied_action"][1] < info["human_input"][1]  # the planner shares control


def test_hmpc_policy_predict_honours_the_sb3_contract():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    from hmpc_env.policy import policy_for

    vec = DummyVecEnv([lambda: gym.make("HMPCSharedControl-v0", config={"duration": 1.0})])
    policy = policy_for(vec.envs[0], mode="hmpc")
    obs = vec.reset()
    actions, state = policy.predict(obs, episode_start=np.array([True]))
    assert actions.shape == (1, 2) and state is None
    single, _ = policy.predict(obs[0])
    assert single.shape == (2,)
    with pytest.raises(ValueError, match="batch of 3 observations"):
        policy.predict(np.repeat(obs, 3, axis=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "not wrapped with a Monitor"
        mean, std = evaluate_policy(policy, vec, n_eval_episodes=1)
    assert np.isfinite(mean) and mean > 0


def test_the_shipped_left_turn_surrogate_waits_for_the_gap_and_arrives():
    """model:left-turn alone, on seeds its training never saw: it brakes for the oncoming car,
    then turns and arrives (a seed where it creeps or crashes fails this)."""
    for seed in (900, 901):
        total, info = _episode_return("HMPCLeftTurn-v0", {"human": "model:left-turn"},
                                      lambda i, n: i["human_action"], seed=seed)
        assert info["arrived"] and not (info["collided"] or info["offroad"]) and total > 80, (seed, total, info)


def test_the_shipped_overtake_surrogate_passes_both_parked_cars_and_arrives():
    """model:overtake alone, on seeds its training never saw: two lane changes and the sharp turn."""
    for seed in (900, 901):
        total, info = _episode_return("HMPCOvertake-v0", {"human": "model:overtake"},
                                      lambda i, n: i["human_action"], seed=seed)
        assert info["arrived"] and not (info["collided"] or info["offroad"]), (seed, total, info)


def test_the_shipped_surrogate_keeps_its_lane():
    """model:shared-control (hmpc_env/humans/models/) over its scenario's 15 s, without the step."""
    total, info = _episode_return("HMPCSharedControl-v0", {"human": "model:shared-control"},
                                  lambda i, n: i["human_action"], seed=900)
    assert not (info["collided"] or info["offroad"]) and info["time_s"] >= 15.0 - 1e-6 and total > 100
