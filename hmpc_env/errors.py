"""Errors shared across hmpc_env's modules, defined where every module may import them."""
from __future__ import annotations


class ConfigError(ValueError):
    """A scenario file or a config override is wrong; the message names where and which key."""
