"""Write rendered frames as a GIF or MP4."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, [f[::2, ::2] for f in frames], duration=1000.0 / fps, loop=0)
    else:
        try:
            imageio.mimsave(path, frames, fps=fps)
        except (ValueError, RuntimeError, ImportError) as err:
            raise RuntimeError(f"{path}: writing {path.suffix} needs imageio-ffmpeg (pip install 'hmpc[video]'), "
                               f"or use a .gif path ({err})") from None
    return path
