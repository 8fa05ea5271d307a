"""Human drivers by name: scripted ones here, learned ones as ``model:PATH`` (an SB3 zip,
:mod:`hmpc_env.humans.learned`); other kinds register a prefix in ``PREFIXES``."""
from __future__ import annotations

from hmpc_env.errors import ConfigError
from hmpc_env.humans.scripted import SCRIPTED, HumanDriver

HUMANS: dict[str, type] = dict(SCRIPTED)
# "prefix:argument" drivers: prefix -> "module:function", function(argument, config) -> HumanDriver,
# and "module:check" that validates the argument (raises ConfigError) without loading it
PREFIXES: dict[str, tuple[str, str]] = {"model": ("hmpc_env.humans.learned:learned_human",
                                                  "hmpc_env.humans.learned:check_spec")}


def _resolve(target: str):
    from importlib import import_module

    module, name = target.split(":")
    return getattr(import_module(module), name)


def check_human(name: str) -> None:
    """ConfigError unless ``name`` is a registered driver or a valid ``prefix:argument``."""
    prefix, sep, arg = name.partition(":")
    if sep and prefix in PREFIXES:
        _resolve(PREFIXES[prefix][1])(arg)
        return
    if name not in HUMANS:
        raise ConfigError(f"key 'human' = {name!r} is not a driver; known: {', '.join(sorted(HUMANS))}, "
                          f"or {', '.join(p + ':PATH' for p in PREFIXES)}")


def make_human(name: str, config) -> HumanDriver:
    prefix, sep, arg = name.partition(":")
    if sep and prefix in PREFIXES:
        return _resolve(PREFIXES[prefix][0])(arg, config)
    if name not in HUMANS:
        raise ValueError(f"unknown human driver '{name}'; known: {', '.join(sorted(HUMANS))}")
    return HUMANS[name](config)


__all__ = ["HUMANS", "PREFIXES", "HumanDriver", "check_human", "make_human"]
