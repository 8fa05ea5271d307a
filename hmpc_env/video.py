"""Write rendered frames as a GIF or MP4."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

GIF_SCALE = 0.75  # GIF frames are resized (area-averaged) to 3/4 size: the HUD text stays readable, 56 % of the pixels
FFMPEG_SUFFIXES = (".mp4", ".mov", ".mkv", ".avi", ".webm")


def video_problem(path: str | Path) -> str | None:
    """Why ``path`` cannot be written (a missing package, an unknown suffix), or None: checked
    before an episode runs, not after."""
    suffix = Path(path).suffix.lower()
    if suffix != ".gif" and suffix not in FFMPEG_SUFFIXES:
        return f"{path}: unknown video format {suffix or '(no suffix)'!r}; use .gif or one of {', '.join(FFMPEG_SUFFIXES)}"
    if importlib.util.find_spec("imageio") is None:
        return f"{path}: writing videos needs imageio (pip install 'hmpc[video]')"
    if suffix != ".gif" and importlib.util.find_spec("imageio_ffmpeg") is None:
        return f"{path}: writing {suffix} needs imageio-ffmpeg (pip install 'hmpc[video]'), or use a .gif path"
    return None


def resize(frame: np.ndarray, scale: float) -> np.ndarray:
    """``frame`` (h, w, 3) resized by ``scale`` with Pillow's area-averaging filter (slicing
    every other pixel would alias the lane marks and thin lines)."""
    from PIL import Image

    h, w = frame.shape[:2]
    size = (max(int(round(w * scale)), 1), max(int(round(h * scale)), 1))
    return np.asarray(Image.fromarray(np.ascontiguousarray(frame)).resize(size, Image.Resampling.BOX))


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    problem = video_problem(path)
    if problem:
        raise RuntimeError(problem)
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, [resize(f, GIF_SCALE) for f in frames], duration=1000.0 / fps, loop=0)
    else:
        try:
            imageio.mimsave(path, frames, fps=fps)
        except (ValueError, RuntimeError, ImportError) as err:
            raise RuntimeError(f"{path}: writing {path.suffix} needs imageio-ffmpeg (pip install 'hmpc[video]'), "
                               f"or use a .gif path ({err})") from None
    return path
