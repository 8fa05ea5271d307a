"""The one error the OpenDRIVE reader raises for bad input (defined in :mod:`hmpc_env.errors`,
so that the CLI catches it without importing the reader)."""
from __future__ import annotations

from hmpc_env.errors import OpenDriveError

__all__ = ["OpenDriveError"]
