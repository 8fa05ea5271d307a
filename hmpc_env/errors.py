"""Errors shared across hmpc_env's modules, defined where every module may import them."""
from __future__ import annotations


class ConfigError(ValueError):
    """A scenario file or a config override is wrong; the message names where and which key."""


class OpenDriveError(ValueError):
    """A .xodr file the reader cannot use; the message names where the problem is.

    The location parts that are known are kept as attributes (``file``, ``element``, ``road``,
    ``lane``, ``line``) and written before the problem: ``town.xodr:812: <width> road 5 lane -1:
    width is negative (-0.4 m at s=3.0)``.
    """

    def __init__(self, problem: str, *, file: str | None = None, element: str | None = None,
                 road: str | None = None, lane: int | None = None, line: int | None = None):
        self.problem, self.file, self.element = problem, file, element
        self.road, self.lane, self.line = road, lane, line
        where = ":".join(str(p) for p in (file, line) if p is not None)
        parts = [where] if where else []
        if element:
            parts.append(f"<{element}>")
        if road is not None:
            parts.append(f"road {road}")
        if lane is not None:
            parts.append(f"lane {lane}")
        prefix = " ".join(parts)
        super().__init__(f"{prefix}: {problem}" if prefix else problem)
