"""``hmpc train-human``: train a human-driver surrogate with stable-baselines3 (issue 12 item 3).

The policy's action is the human's command (:mod:`hmpc_env.rl.envs`); ``--under hmpc`` trains
it while the planner shares control. K envs run in SubprocVecEnv workers (DummyVecEnv for
K = 1), SB3's progress bar shows, EvalCallback evaluates every ``--eval-freq`` steps on envs
seeded apart from the training ones and CheckpointCallback saves beside ``--out``. The model is
saved with ``model.save(--out)`` plus its sidecar (:mod:`hmpc_env.humans.learned`), so that
``human: model:OUT`` drives with it; so are the checkpoints and the best evaluated model
(``OUT-best/best_model.zip``). With one env the same ``--seed`` gives the same model.
"""
from __future__ import annotations

import functools
import shlex
import sys
import warnings
from pathlib import Path

from hmpc_env.errors import ConfigError
from hmpc_env.scenario_args import positive_int

# hyperparameters per algorithm: PPO with short rollouts per env (episodes are 100-500 steps)
HYPER: dict[str, dict] = {
    "ppo": {"n_steps": 512, "batch_size": 128, "n_epochs": 5, "gamma": 0.99, "gae_lambda": 0.95,
            "learning_rate": 3e-4, "ent_coef": 0.0, "clip_range": 0.2,
            # exploration std 0.37 of the normalized range: std 1 steers off a lane within a second
            "policy_kwargs": {"log_std_init": -1.0}},
    "sac": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256, "gamma": 0.99,
            "train_freq": 1, "gradient_steps": 1},
}
EVAL_SEED_OFFSET = 10_000  # evaluation envs draw seeds apart from the training envs'


def env_factory(scenario: str, overrides: dict, under: str):
    from hmpc_env.rl.envs import make_training_env

    return functools.partial(make_training_env, scenario, overrides, under)


def train(scenario: str, algo: str = "ppo", timesteps: int = 100_000, under: str = "none", envs: int = 1,
          out: str | Path = "human.zip", seed: int = 0, tensorboard: str | None = None, eval_freq: int = 10_000,
          eval_episodes: int = 5, overrides: dict | None = None, labels: dict | None = None, progress: bool = True,
          checkpoint_freq: int | None = None, hyper: dict | None = None, command: str = ""):
    """Train, save ``out`` (+ sidecar) and return the model. ``overrides`` are scenario keys on top
    of :data:`hmpc_env.rl.envs.TRAINING_DEFAULTS`; errors in them name ``labels``' items."""
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from hmpc_env.config import load_scenario
    from hmpc_env.humans.learned import algorithms, write_sidecar
    from hmpc_env.rl.envs import UNDER, training_overrides

    algos = algorithms()
    if algo not in algos:
        raise ConfigError(f"--algo {algo}: known: {', '.join(algos)}")
    if under not in UNDER:
        raise ConfigError(f"--under {under}: known: {', '.join(UNDER)}")
    values = training_overrides(overrides)
    config = load_scenario(scenario, overrides=values, labels=labels, source="--set")  # bad keys fail here
    out = Path(out)
    if out.suffix != ".zip":
        out = out.with_name(out.name + ".zip")
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # the envs get the cores; a small MLP gains nothing from threads
    factory = env_factory(scenario, values, under)
    vec_cls = SubprocVecEnv if envs > 1 else DummyVecEnv
    vec = make_vec_env(factory, n_envs=envs, seed=seed, vec_env_cls=vec_cls)
    eval_env = make_vec_env(factory, n_envs=1, seed=seed + EVAL_SEED_OFFSET)
    try:
        model = algos[algo]("MlpPolicy", vec, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard,
                            **{**HYPER[algo], **(hyper or {})})
        stem = out.with_suffix("")
        sidecar = functools.partial(write_sidecar, algo=algo, scenario_config=config, scenario=scenario, under=under,
                                    command=command, timesteps=timesteps, seed=seed, envs=envs)

        class Checkpoints(CheckpointCallback):
            """SB3's checkpoints, each with its sidecar: any of them drives as ``model:PATH``."""

            def _on_step(self) -> bool:
                saved = self.n_calls % self.save_freq == 0
                ok = super()._on_step()
                if saved:
                    sidecar(self._checkpoint_path(extension="zip"))
                return ok

        best = Path(str(stem) + "-best")
        best.mkdir(parents=True, exist_ok=True)
        sidecar(best / "best_model.zip")  # before EvalCallback writes the zip: a run stopped early keeps both
        callbacks = [EvalCallback(eval_env, n_eval_episodes=eval_episodes, eval_freq=max(eval_freq // envs, 1),
                                  log_path=str(stem) + "-eval", best_model_save_path=str(best), verbose=0),
                     Checkpoints(save_freq=max((checkpoint_freq or eval_freq) // envs, 1),
                                 save_path=str(stem) + "-checkpoints", name_prefix=stem.name)]
        with warnings.catch_warnings():  # a DummyVecEnv evaluates beside SubprocVecEnv workers, on purpose
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=progress,
                        tb_log_name=stem.name)
    finally:
        vec.close()
        eval_env.close()
    model.save(out)
    sidecar(out)
    return model


def cmd_train_human(args) -> int:
    from hmpc_env.scenario_args import parse_sets_labelled, resolve_scenario

    if args.from_recordings:
        return _clone(args)
    if args.scenario is None:
        raise ConfigError("hmpc train-human: give a SCENARIO to train on, or --from-recordings PATH ...")
    scenario = resolve_scenario(args.scenario)
    overrides, labels = parse_sets_labelled(args.set)
    command = shlex.join(["hmpc", "train-human", *sys.argv[2:]]) if sys.argv[1:2] == ["train-human"] else ""
    train(scenario, algo=args.algo, timesteps=args.timesteps, under=args.under, envs=args.envs, out=args.out,
          seed=args.seed, tensorboard=args.tensorboard, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
          overrides=overrides, labels=labels, progress=not args.no_progress, command=command)
    out = Path(args.out)
    out = out if out.suffix == ".zip" else out.with_name(out.name + ".zip")
    print(f"wrote {out} and {out.with_suffix('.json')}; drive with it: hmpc eval {args.scenario} "
          f"--controller human --human model:{out}")
    return 0


def _clone(args) -> int:
    """Behaviour cloning from ``hmpc play --record`` drives (:func:`hmpc_env.play.bc.fit_bc`)."""
    from hmpc_env.play.bc import fit_bc

    if args.scenario is not None or args.set or args.under != "none":
        raise ConfigError("hmpc train-human --from-recordings: the scenario, its keys and the controller come "
                          "from the recordings (drop SCENARIO, --set and --under)")
    out = fit_bc(args.from_recordings, args.out, epochs=args.epochs, seed=args.seed,
                 command=shlex.join(["hmpc", "train-human", *sys.argv[2:]]))
    print(f"wrote {out} and {out.with_suffix('.json')}; drive with it: --human model:{out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("train-human", help="train a human-driver surrogate with stable-baselines3 (PPO or SAC)",
                       description="Trains an SB3 policy whose action is the human's command, optionally while "
                                   "the planner shares control, and saves it for `human: model:PATH`.")
    p.add_argument("scenario", nargs="?", help="a scenario name (see `hmpc list`), its gym id or a YAML path")
    p.add_argument("--from-recordings", nargs="+", metavar="PATH",
                   help="instead of RL: behaviour cloning of the human in these `hmpc play --record` drives")
    p.add_argument("--epochs", type=positive_int, default=200, help="with --from-recordings: passes over the data")
    p.add_argument("--algo", default="ppo", choices=("ppo", "sac"))
    p.add_argument("--timesteps", type=positive_int, default=100_000)
    p.add_argument("--under", default="none", choices=("none", "hmpc", "blend"),
                   help="train while the planner shares control in this mode (the reward is on what the car did)")
    p.add_argument("--envs", type=positive_int, default=1, help="parallel envs (SubprocVecEnv above 1)")
    p.add_argument("--out", required=True, help="the model zip to write (and its .json sidecar)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tensorboard", metavar="DIR", help="write TensorBoard logs here")
    p.add_argument("--eval-freq", type=positive_int, default=10_000, help="evaluate and checkpoint every F steps")
    p.add_argument("--eval-episodes", type=positive_int, default=5)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario key (over the training defaults action=normalized, observation=preview, "
                        "normalize_observation=true, human=idle), e.g. human_likeness.delay_steps=2")
    p.set_defaults(func=cmd_train_human)
