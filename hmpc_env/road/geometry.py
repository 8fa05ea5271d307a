"""Reference lines from curvature profiles (lines, arcs, clothoids), in the map frame."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ReferenceLine:
    """A sampled planar curve: arc length, position, heading, curvature (map frame)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def offset(self, lateral_left: float | np.ndarray) -> np.ndarray:
        """Points ``lateral_left`` metres to the left of the line, shape (n, 2)."""
        n = np.column_stack([-np.sin(self.heading), np.cos(self.heading)])
        return np.column_stack([self.x, self.y]) + np.asarray(lateral_left)[..., None] * n


def reference_line(segments: list[tuple], start=(0.0, 0.0, 0.0), step: float = 0.5) -> ReferenceLine:
    """Integrate a curvature profile into a reference line.

    ``segments`` are ``("line", length)``, ``("arc", length, kappa)`` or
    ``("spiral", length, kappa_start, kappa_end)`` (a clothoid: curvature linear in s).
    """
    s_parts, k_parts, s0 = [np.zeros(1)], [None], 0.0
    for seg in segments:
        kind, length = seg[0], float(seg[1])
        if length <= 0:
            raise ValueError(f"segment {seg!r}: length must be > 0")
        n = max(int(np.ceil(length / step)), 1)
        u = np.linspace(0.0, length, n + 1)[1:]
        if kind == "line":
            k = np.zeros_like(u)
        elif kind == "arc":
            k = np.full_like(u, float(seg[2]))
        elif kind == "spiral":
            k = float(seg[2]) + (float(seg[3]) - float(seg[2])) * u / length
        else:
            raise ValueError(f"unknown segment kind {kind!r} (line, arc, spiral)")
        if k_parts[0] is None:
            k_parts[0] = np.array([k[0] if kind != "spiral" else float(seg[2])])
        s_parts.append(s0 + u)
        k_parts.append(k)
        s0 += length
    s = np.concatenate(s_parts)
    kappa = np.concatenate(k_parts)
    heading = start[2] + np.concatenate(([0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))))
    # midpoint heading per step integrates arcs exactly to second order
    hm = 0.5 * (heading[1:] + heading[:-1])
    ds = np.diff(s)
    x = start[0] + np.concatenate(([0.0], np.cumsum(ds * np.cos(hm))))
    y = start[1] + np.concatenate(([0.0], np.cumsum(ds * np.sin(hm))))
    return ReferenceLine(s, x, y, heading, kappa)

