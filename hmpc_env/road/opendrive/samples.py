"""Where sample maps live: ``$HMPC_MAPS_DIR``, else ``<repo>/../shared/maps`` (never in the repo)."""
from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def map_folders() -> list[Path]:
    """Existing folders to look for maps in, in order."""
    folders = [os.environ.get("HMPC_MAPS_DIR"), REPO.parent / "shared" / "maps"]
    return [Path(f) for f in folders if f and Path(f).is_dir()]


def find_map(name: str | Path) -> Path | None:
    """``name`` as a path (absolute or relative to the working directory), else the file of that
    name in :func:`map_folders`; None when there is none."""
    for path in [Path(name)] + [folder / name for folder in map_folders()]:
        if path.is_file():
            return path.resolve()
    return None
