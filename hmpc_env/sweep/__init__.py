"""Sweeps and tuning (issue 11): ``hmpc sweep`` runs closed-loop episodes over a grid or random
points of scenario and planner keys, humans and seeds, on a local process pool or Ray, into a
resumable Parquet store (:mod:`hmpc_env.sweep.store`); ``hmpc tune`` searches the betas with
Optuna on the same task runner and store."""
