"""Learning human-driver surrogates with stable-baselines3 (issue 12): the training envs
(:mod:`hmpc_env.rl.envs`) and ``hmpc train-human`` (:mod:`hmpc_env.rl.train`)."""
