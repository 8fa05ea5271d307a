"""What a result was computed with: the package version, the base seed, the overrides and the
resolved scenario config. One function for ``hmpc eval --json`` and every sweep row."""
from __future__ import annotations

from hmpc_env.report import finite


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hmpc")
    except PackageNotFoundError:
        return "unknown (not installed)"


def config_dict(config) -> dict:
    """A resolved scenario config (frozen dataclasses) as plain JSON data of its keys (inf / nan
    as null): loaded as overrides it gives the same config."""
    from hmpc_env.config import config_keys

    return finite(config_keys(config))


def provenance(config, overrides: dict, seed: int) -> dict:
    """``{"version", "seed", "overrides", "config"}`` of a run of ``config`` (the scenario file
    with ``overrides`` on top) from base seed ``seed``."""
    return {"version": package_version(), "seed": int(seed), "overrides": finite(overrides),
            "config": config_dict(config)}
