"""The installed hmpc's version (``hmpc --version``, recordings, models)."""
from __future__ import annotations


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("hmpc")
    except PackageNotFoundError:
        return "unknown (not installed)"
