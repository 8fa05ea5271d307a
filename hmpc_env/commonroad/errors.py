"""The one error the CommonRoad reader raises for bad input."""
from __future__ import annotations

from hmpc_env.errors import ConfigError


class CommonRoadError(ConfigError):
    """A CommonRoad file hmpc cannot use; the message names the file and the element.

    ``USA_US101-3_3_T-1.xml: <lanelet 31>: successor 99 is not in the lanelet network``. A
    :class:`~hmpc_env.errors.ConfigError`, so the CLI prints it as ``hmpc: error: ...``.
    """

    def __init__(self, problem: str, *, file: str | None = None, element: str | None = None):
        self.problem, self.file, self.element = problem, file, element
        prefix = ": ".join(p for p in (file, f"<{element}>" if element else None) if p)
        super().__init__(f"{prefix}: {problem}" if prefix else problem)
