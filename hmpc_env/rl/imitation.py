"""A surrogate's first policy by imitation: ``hmpc train-human --pretrain auto``.

PPO alone does not find an overtake: the steering-rate bound of (4b) (10 deg/s) low-passes its
per-step Gaussian steering noise to nothing, so no rollout ever changes lanes, and the learner
settles behind the first parked car (README, "Surrogates"). Here the planner in ``auto`` mode
(the automation, which arrives in every seed) drives the training env as a demonstrator; its
commands are the labels, and they reach the car with the learner's action noise, so the
recorded states include the recoveries from it (noise injection, as in DART). Not with its
reaction delay: the planner assumes its command acts at once, and delayed by one step it
braked to a stop behind the first parked car in 2 of 3 overtake seeds. The policy's mean action
is regressed onto the labels (:func:`fit_policy`, also behaviour cloning's fit of recorded
drives); PPO then trains from there on the env's own reward, with the delay and the lapses.

Cloning alone drifts: on overtake the cloned policy (16 demonstrations) collided or left the road
in 10 of 10 unseen seeds, in states the demonstrations never visited. :func:`imitate` therefore
runs DAgger (Ross et al., 2011) rounds after it: the learner drives (in each step the
automation's command instead with probability ``beta``, halved each round), the planner labels
every state the learner reaches with what it would command there, and the policy is fitted again
on all labels so far.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

DEMO_SEED_OFFSET = 20_000  # demonstrations draw seeds apart from training (seed + i) and evaluation (+10000)


def demonstrations(scenario: str, overrides: dict, episodes: int, seed: int,
                   progress: bool = True, learner=None, beta: float = 1.0) -> tuple[np.ndarray, np.ndarray, dict]:
    """(observations, actions in the env's action space, stats) of ``episodes`` drives labelled by
    the planner in ``auto`` mode, with the iteration budget (the same labels on any machine). The
    planner drives; with ``learner`` (an SB3 policy) the learner's deterministic action is applied
    instead in each step with probability 1 - ``beta`` (DAgger's mixture)."""
    from tqdm import tqdm

    from hmpc_env.policy import planner_config_for, policy_for
    from hmpc_env.rl.envs import make_training_env

    # the planner drives without the reaction delay (it stalls behind parked cars with it); the
    # learner drives with it, as it will be evaluated; lapses (a frozen observation) never: the labels
    # are for the state the learner saw
    likeness = {**overrides.get("human_likeness", {}), "lapse_rate": 0.0}
    if learner is None:
        likeness["delay_steps"] = 0
    env = make_training_env(scenario, {**overrides, "human_likeness": likeness}, "none")
    base: Any = env.unwrapped  # an hmpc env
    config = planner_config_for(env, "auto")
    policy = policy_for(env, "auto", dataclasses.replace(config, lower=dataclasses.replace(config.lower,
                                                                                          budget="iterations")))
    obs_rows, act_rows, arrived = [], [], 0
    rng = np.random.default_rng(seed)
    what = "demonstrations by auto" if learner is None else f"learner drives, auto labels (beta {beta:.2f})"
    try:
        for k in tqdm(range(episodes), desc=f"{scenario} [{what}]", unit="ep", disable=not progress):
            obs, info = env.reset(seed=seed + DEMO_SEED_OFFSET + k)
            policy.reset()
            while True:
                command, _ = policy.predict(obs)
                label = base.action_from_command(command)
                obs_rows.append(np.asarray(obs, dtype=np.float32))
                act_rows.append(np.asarray(label, dtype=np.float32))
                action = label
                if learner is not None and rng.random() >= beta:
                    action, _ = learner.predict(obs, deterministic=True)
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    arrived += bool(info["arrived"])
                    break
    finally:
        env.close()
    return np.stack(obs_rows), np.stack(act_rows), {"episodes": episodes, "arrived": arrived, "pairs": len(obs_rows)}


def imitate(model, scenario: str, overrides: dict, demos: int, rounds: int, seed: int, epochs: int,
            progress: bool = True) -> dict[str, Any]:
    """Fit ``model``'s policy (SB3 PPO) to ``demos`` demonstrations by the automation, then run
    ``rounds`` DAgger rounds of ``demos`` episodes each (beta 0.5, 0.25, ...); returns the record
    for the model's sidecar."""
    span = model.action_space.high - model.action_space.low
    obs, act, stats = demonstrations(scenario, overrides, demos, seed, progress=progress)
    loss = fit_policy(model.policy, obs, act, span, epochs, seed=seed)
    record: dict[str, Any] = {"by": "auto", **stats, "epochs": epochs, "loss": loss, "dagger": []}
    for r in range(1, rounds + 1):
        beta = 0.5**r
        # seeds seed + 20000 + 1000 r + k: apart from the demonstrations' (k < 1000) and evaluation's
        o, a, st = demonstrations(scenario, overrides, demos, seed + 1000 * r,
                                  progress=progress, learner=model.policy, beta=beta)
        obs, act = np.concatenate([obs, o]), np.concatenate([act, a])
        loss = fit_policy(model.policy, obs, act, span, max(epochs // 2, 1), seed=seed + r)
        record["dagger"].append({"beta": beta, "episodes": demos, "arrived": st["arrived"], "pairs": st["pairs"],
                                 "loss": loss})
    record["pairs"] = len(obs)
    return record


def fit_policy(policy, obs: np.ndarray, act: np.ndarray, scale: np.ndarray, epochs: int, lr: float = 1e-3,
               batch_size: int = 256, seed: int = 0) -> float:
    """Regress an SB3 ``ActorCriticPolicy``'s deterministic action (the Gaussian's mean) onto
    ``act`` for ``obs``, each axis' error over its ``scale`` (its range); returns the last loss."""
    import torch

    policy.set_training_mode(True)
    optimiser = torch.optim.Adam(policy.parameters(), lr=lr)
    x, y = torch.as_tensor(obs), torch.as_tensor(act)
    span = torch.as_tensor(np.asarray(scale, dtype=np.float32))
    gen = torch.Generator().manual_seed(seed)
    loss = torch.tensor(float("nan"))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small batches: on a loaded 2-core machine 2 threads ran 17x slower
    try:
        for _ in range(epochs):
            for idx in torch.randperm(len(x), generator=gen).split(batch_size):
                mean = policy.get_distribution(x[idx]).mode()
                loss = (((mean - y[idx]) / span) ** 2).mean()
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
    finally:
        torch.set_num_threads(threads)
        policy.set_training_mode(False)
    return float(loss.detach())
