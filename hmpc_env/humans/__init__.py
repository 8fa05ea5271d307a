"""Human drivers by name: scripted ones here; learned and keyboard drivers register too."""
from __future__ import annotations

from hmpc_env.humans.scripted import SCRIPTED, HumanDriver

HUMANS: dict[str, type] = dict(SCRIPTED)


def make_human(name: str, config) -> HumanDriver:
    if name not in HUMANS:
        raise ValueError(f"unknown human driver '{name}'; known: {', '.join(sorted(HUMANS))}")
    return HUMANS[name](config)


__all__ = ["HUMANS", "HumanDriver", "make_human"]
