"""Where maps are found: a path, else a file name in ``$HMPC_MAPS_DIR``, else in the maps shipped
inside the package (:data:`PACKAGED`, the ones the scenarios use; licences in its NOTICE.md)."""
from __future__ import annotations

import os
from pathlib import Path

PACKAGED = Path(__file__).resolve().parent / "maps"


def map_folders() -> list[Path]:
    """Existing folders to look for maps in, in order: $HMPC_MAPS_DIR, then the packaged maps."""
    folders = [os.environ.get("HMPC_MAPS_DIR"), PACKAGED]
    return [Path(f) for f in folders if f and Path(f).is_dir()]


def packaged_maps() -> list[Path]:
    """The .xodr files shipped inside the package."""
    return sorted(PACKAGED.glob("*.xodr"))


def find_map(name: str | Path) -> Path | None:
    """``name`` as a path (absolute or relative to the working directory), else the file of that
    name in :func:`map_folders`; None when there is none."""
    for path in [Path(name)] + [folder / name for folder in map_folders()]:
        if path.is_file():
            return path.resolve()
    return None
