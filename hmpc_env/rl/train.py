"""``hmpc train-human``: train a human-driver surrogate with stable-baselines3 (issue 12 item 3).

The policy's action is the human's command (:mod:`hmpc_env.rl.envs`); ``--under hmpc`` trains
it while the planner shares control. K envs run in SubprocVecEnv workers (DummyVecEnv for
K = 1), SB3's progress bar shows, EvalCallback evaluates every ``--eval-freq`` steps on envs
seeded apart from the training ones and CheckpointCallback saves beside ``--out``. The model is
saved with its sidecar (:mod:`hmpc_env.humans.learned`), so that ``human: model:OUT`` drives
with it: by default OUT is the best evaluated policy (``--keep best``; the last one is
``OUT-last.zip``); so are the checkpoints and ``OUT-best/best_model.zip``. PPO trains on
returns normalised by ``VecNormalize`` (observations are the env's own, already normalised).
The same ``--seed`` and ``--envs`` give the same model.
"""
from __future__ import annotations

import contextlib
import functools
import shlex
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np

from hmpc_env.errors import ConfigError
from hmpc_env.scenario_args import non_negative_int, positive_int

# hyperparameters per algorithm. PPO: long credit assignment (gamma 0.995, GAE 0.98: a left turn
# waits 5-10 s for its gap) and 10 epochs over rollouts of 1024 steps per env; measured on
# left-turn, the 0.99 / 0.95 / 5-epoch setting crept or crashed after 300k steps (README, "Surrogates")
HYPER: dict[str, dict] = {
    "ppo": {"n_steps": 1024, "batch_size": 256, "n_epochs": 10, "gamma": 0.995, "gae_lambda": 0.98,
            "learning_rate": 3e-4, "ent_coef": 0.0, "clip_range": 0.2,
            # exploration std 0.37 of the normalized range: std 1 steers off a lane within a second
            "policy_kwargs": {"log_std_init": -1.0}},
    "sac": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256, "gamma": 0.99,
            "train_freq": 1, "gradient_steps": 1},
}
PRETRAIN = ("none", "auto")  # --pretrain: the policy RL starts from
KEEP = ("best", "last")  # --keep: which policy is saved as --out
EVAL_SEED_OFFSET = 10_000  # evaluation envs draw seeds apart from the training envs'


def env_factory(scenario: str, overrides: dict, under: str):
    from hmpc_env.rl.envs import make_training_env

    return functools.partial(make_training_env, scenario, overrides, under)


def training_vec_env(factory, envs: int, seed: int, normalize_reward: bool, gamma: float):
    """The training VecEnv: K SubprocVecEnv workers (DummyVecEnv for K = 1); with
    ``normalize_reward`` its returns are scaled by SB3's ``VecNormalize`` (observations stay the
    env's own, already normalised)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    vec = make_vec_env(factory, n_envs=envs, seed=seed, vec_env_cls=SubprocVecEnv if envs > 1 else DummyVecEnv)
    return VecNormalize(vec, norm_obs=False, norm_reward=True, gamma=gamma) if normalize_reward else vec


PRETRAINED_LOG_STD = -2.0  # exploration std e^-2 = 0.14 of the normalized range after an imitation


@contextlib.contextmanager
def _actor_frozen(model):
    """PPO trains only its value function meanwhile: a random critic's advantages wrecked an
    imitated overtake policy within 40k steps (evaluated return 52 -> 10); with the critic
    fitted first (and PRETRAINED_LOG_STD) it rose from 77 to 220 in 120k steps."""
    actor = [*model.policy.mlp_extractor.policy_net.parameters(), *model.policy.action_net.parameters(),
             model.policy.log_std]
    for p in actor:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in actor:
            p.requires_grad_(True)


def _eval_from_the_start():
    from stable_baselines3.common.callbacks import EvalCallback

    class EvalFromTheStart(EvalCallback):
        """SB3's EvalCallback that also evaluates the policy RL starts from (an imitation's)."""

        def _on_training_start(self) -> None:
            super()._on_training_start()
            if self.n_calls == 0:  # once, not again when learn() continues
                self._on_step()

    return EvalFromTheStart


def train(scenario: str, algo: str = "ppo", timesteps: int = 100_000, under: str = "none", envs: int = 1,
          out: str | Path = "human.zip", seed: int = 0, tensorboard: str | None = None, eval_freq: int = 10_000,
          eval_episodes: int = 5, overrides: dict | None = None, labels: dict | None = None, progress: bool = True,
          checkpoint_freq: int | None = None, hyper: dict | None = None, command: str = "",
          normalize_reward: bool | None = None, keep: str = "best", pretrain: str = "none", demos: int = 16,
          pretrain_epochs: int = 100, dagger: int = 0, critic_steps: int = 40_000):
    """Train, save ``out`` (+ sidecar) and return the saved model. ``overrides`` are scenario keys
    on top of :data:`hmpc_env.rl.envs.TRAINING_DEFAULTS`; errors in them name ``labels``' items.
    ``keep="best"``: ``out`` is the policy of the best evaluation (PPO's last policy is often not
    its best), the last one is ``OUT-last.zip``; ``"last"``: ``out`` is the last policy.
    ``normalize_reward`` (default: for PPO) trains on returns scaled by SB3's ``VecNormalize``.
    ``pretrain="auto"``: before RL, the policy imitates ``demos`` drives of the planner in auto
    mode (:mod:`hmpc_env.rl.imitation`) for ``pretrain_epochs`` passes, then ``dagger`` DAgger
    rounds; the imitation's policy is evaluated before RL, so ``keep="best"`` never returns a
    policy worse than it, and PPO first fits only its value function for ``critic_steps``."""
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from hmpc_env.config import load_scenario
    from hmpc_env.humans.learned import algorithms, write_sidecar
    from hmpc_env.rl.envs import UNDER, training_overrides

    algos = algorithms()
    if algo not in algos:
        raise ConfigError(f"--algo {algo}: known: {', '.join(algos)}")
    if under not in UNDER:
        raise ConfigError(f"--under {under}: known: {', '.join(UNDER)}")
    if keep not in KEEP:
        raise ConfigError(f"--keep {keep}: known: {', '.join(KEEP)}")
    if pretrain not in PRETRAIN:
        raise ConfigError(f"--pretrain {pretrain}: known: {', '.join(PRETRAIN)}")
    if pretrain != "none" and algo != "ppo":
        raise ConfigError(f"--pretrain {pretrain} starts a PPO policy; got --algo {algo}")
    values = training_overrides(overrides)
    config = load_scenario(scenario, overrides=values, labels=labels, source="--set")  # bad keys fail here
    out = Path(out)
    if out.suffix != ".zip":
        out = out.with_name(out.name + ".zip")
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # the envs get the cores; a small MLP gains nothing from threads
    params = {**HYPER[algo], **(hyper or {})}
    factory = env_factory(scenario, values, under)
    vec = training_vec_env(factory, envs, seed, normalize_reward if normalize_reward is not None else algo == "ppo",
                           params["gamma"])
    eval_env = make_vec_env(factory, n_envs=1, seed=seed + EVAL_SEED_OFFSET)
    if isinstance(vec, VecNormalize):  # EvalCallback syncs the statistics of a wrapper alike
        eval_env = VecNormalize(eval_env, training=False, norm_obs=False, norm_reward=False)
    try:
        model = algos[algo]("MlpPolicy", vec, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard,
                            **params)
        # the sidecar's record of the imitation the policy started from (None: from scratch)
        pretrained = None
        if pretrain != "none":
            from hmpc_env.rl.imitation import imitate

            pretrained = imitate(model, scenario, values, demos, dagger, seed, pretrain_epochs, progress)
            with torch.no_grad():  # explore around the imitation, not 0.37 of the range away from it
                model.policy.log_std.fill_(PRETRAINED_LOG_STD)
            pretrained.update(log_std=PRETRAINED_LOG_STD, critic_steps=critic_steps)
        stem = out.with_suffix("")
        sidecar = functools.partial(write_sidecar, algo=algo, scenario_config=config, scenario=scenario, under=under,
                                    command=command, timesteps=timesteps, seed=seed, envs=envs, pretrained=pretrained)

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
        evaluator = (_eval_from_the_start() if pretrained else EvalCallback)(
            eval_env, n_eval_episodes=eval_episodes, eval_freq=max(eval_freq // envs, 1), log_path=str(stem) + "-eval",
            best_model_save_path=str(best), verbose=0)
        callbacks = [evaluator,
                     Checkpoints(save_freq=max((checkpoint_freq or eval_freq) // envs, 1),
                                 save_path=str(stem) + "-checkpoints", name_prefix=stem.name)]
        with warnings.catch_warnings():  # a DummyVecEnv evaluates beside SubprocVecEnv workers, on purpose
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            first = 0
            if pretrained and critic_steps > 0:
                first = min(critic_steps, timesteps)
                with _actor_frozen(model):
                    model.learn(total_timesteps=first, callback=callbacks, progress_bar=progress, tb_log_name=stem.name)
            if timesteps > first:
                model.learn(total_timesteps=timesteps - first, callback=callbacks, progress_bar=progress,
                            tb_log_name=stem.name, reset_num_timesteps=first == 0)
    finally:
        vec.close()
        eval_env.close()
    if keep == "best" and evaluator.best_mean_reward > -np.inf:  # an evaluation ran and wrote its best
        last = Path(str(stem) + "-last.zip")
        model.save(last)
        sidecar(last)
        shutil.copyfile(best / "best_model.zip", out)
        model = algos[algo].load(out, device="cpu")
    else:
        model.save(out)
    sidecar(out)
    return model


def _layers(text: str) -> list[int]:
    """``--net 256,256``: hidden layer sizes."""
    import argparse

    try:
        sizes = [int(x) for x in text.split(",")]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"--net {text!r}: give hidden layer sizes such as 256,256")
    return sizes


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
          overrides=overrides, labels=labels, progress=not args.no_progress, command=command, keep=args.keep,
          pretrain=args.pretrain, demos=args.demos, dagger=args.dagger, critic_steps=args.critic_steps,
          pretrain_epochs=args.pretrain_epochs,
          hyper=None if args.net is None else {"policy_kwargs": {**HYPER[args.algo].get("policy_kwargs", {}),
                                                                 "net_arch": args.net}})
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
    p.add_argument("--envs", type=positive_int, default=8,
                   help="parallel envs (SubprocVecEnv above 1; 8 keeps 2 cores busy, README \"Training speed\")")
    p.add_argument("--pretrain", default="none", choices=PRETRAIN,
                   help="auto: before RL the policy imitates drives of the planner in auto mode, its commands "
                        "applied with the learner's action noise (README \"Surrogates\")")
    p.add_argument("--demos", type=positive_int, default=16, help="with --pretrain auto: demonstration episodes "
                   "(and the episodes of each DAgger round)")
    p.add_argument("--dagger", type=non_negative_int, default=0, metavar="ROUNDS",
                   help="with --pretrain auto: DAgger rounds after the demonstrations (the learner drives, the "
                        "automation labels the states it reaches; hmpc_env.rl.imitation)")
    p.add_argument("--pretrain-epochs", type=positive_int, default=100, metavar="E",
                   help="with --pretrain auto: passes over the labels in each fit (DAgger rounds: half as many)")
    p.add_argument("--critic-steps", type=non_negative_int, default=40_000, metavar="N",
                   help="with --pretrain auto: PPO's first N steps train only the value function")
    p.add_argument("--net", type=_layers, default=None, metavar="N,N",
                   help="hidden layer sizes of the policy and value networks (default: SB3's 64,64)")
    p.add_argument("--keep", default="best", choices=KEEP,
                   help="save as --out the policy of the best evaluation (the last one goes to OUT-last.zip) "
                        "or the last policy")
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
