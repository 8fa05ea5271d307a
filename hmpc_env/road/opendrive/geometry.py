"""Plan-view geometry of an OpenDRIVE road: line, arc, spiral, poly3, paramPoly3.

Distances along every shape are arc length.

Each shape answers in its own local frame (start at the origin, heading 0) for arrays of
distances ``ds`` along it; :class:`PlanView` places the shapes and evaluates the reference
line at arrays of s. Beyond a shape's length (a geometry shorter than the gap to the next one,
or a road declared longer than its plan view) the reference line continues along the tangent.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import fresnel

# Gauss-Legendre nodes and weights on [0, 1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W
_MAX_PANEL_TURN = 0.25  # rad of heading change per quadrature panel
_MAX_NODES = 1 << 20  # quadrature nodes evaluated at once
_FRESNEL_TURN = 50.0  # rad: spirals winding more than this use the Fresnel closed form


def _integrate(f, t: np.ndarray, panels: int = 1, start: np.ndarray | float = 0.0) -> np.ndarray:
    """∫ f over [start, start + t] for each t (vectorised), with equal Gauss-Legendre panels."""
    k = np.arange(panels)[:, None]
    nodes = ((k + _GL_X[None, :]) / panels).ravel()  # (panels * 12,) on [0, 1]
    weights = np.tile(_GL_W, panels) / panels
    start = np.broadcast_to(np.asarray(start, dtype=float), t.shape)
    out = np.empty(t.shape)
    chunk = max(1, _MAX_NODES // nodes.size)  # bound the memory of long, winding shapes
    for i in range(0, t.size, chunk):
        ti, si = t[i:i + chunk], start[i:i + chunk]
        out[i:i + chunk] = (f(si[:, None] + ti[:, None] * nodes[None, :]) * weights).sum(axis=1) * ti
    return out


@dataclass(frozen=True)
class Line:
    def local(self, ds: np.ndarray):
        return ds, np.zeros_like(ds), np.zeros_like(ds)


@dataclass(frozen=True)
class Arc:
    curvature: float

    def local(self, ds: np.ndarray):
        k = self.curvature
        if abs(k) < 1e-12:
            return Line().local(ds)
        h = k * ds
        return np.sin(h) / k, (1.0 - np.cos(h)) / k, h


@dataclass(frozen=True)
class Spiral:
    """Clothoid: curvature linear in ds from ``curv_start`` to ``curv_end`` over ``length``.

    Integrated by Gauss-Legendre quadrature with panels of at most 0.25 rad of turn: exact to
    rounding for any curvature rate, including the near-zero rates where the Fresnel form
    cancels catastrophically. Spirals winding more than 50 rad use the Fresnel form.
    """

    curv_start: float
    curv_end: float
    length: float

    def local(self, ds: np.ndarray):
        c0 = self.curv_start
        rate = (self.curv_end - c0) / self.length if self.length > 0 else 0.0
        turn = max(abs(c0), abs(self.curv_end)) * self.length
        if turn > _FRESNEL_TURN and rate != 0.0:
            return self._fresnel(ds, c0, rate)
        panels = max(1, int(np.ceil(turn / _MAX_PANEL_TURN)))

        def heading(u):
            return c0 * u + 0.5 * rate * u * u

        x = _integrate(lambda u: np.cos(heading(u)), ds, panels)
        y = _integrate(lambda u: np.sin(heading(u)), ds, panels)
        return x, y, heading(ds)

    @staticmethod
    def _fresnel(ds: np.ndarray, c0: float, rate: float):
        """Closed form through the Fresnel integrals, for spirals that wind many times."""
        sign, scale = np.sign(rate), np.sqrt(np.pi / abs(rate))
        phi = -0.5 * c0 * c0 / rate  # heading = phi + rate / 2 (ds + c0 / rate)^2
        w0 = c0 / rate / scale
        s0, k0 = fresnel(w0)
        s1, k1 = fresnel((ds + c0 / rate) / scale)
        dc, dsn = k1 - k0, s1 - s0
        x = scale * (np.cos(phi) * dc - sign * np.sin(phi) * dsn)
        y = scale * (np.sin(phi) * dc + sign * np.cos(phi) * dsn)
        return x, y, c0 * ds + 0.5 * rate * ds * ds


@dataclass(frozen=True)
class ParamPoly3:
    """u(p), v(p) cubics in the local frame, p over [0, length] (``arcLength``) or [0, 1]
    (``normalized``). Distances along the geometry are true arc length (as in CARLA and
    esmini): p is found from ds by Newton steps on the Gauss-Legendre arc-length integral.
    Where the curve over its p range is shorter than the declared length, the rest continues
    along the end tangent (as CARLA's table lookup does).
    """

    u_coef: tuple[float, float, float, float]
    v_coef: tuple[float, float, float, float]
    normalized: bool
    length: float

    def _eval(self, p):
        au, bu, cu, du = self.u_coef
        av, bv, cv, dv = self.v_coef
        return au + p * (bu + p * (cu + p * du)), av + p * (bv + p * (cv + p * dv))

    def _tangent(self, p):
        _, bu, cu, du = self.u_coef
        _, bv, cv, dv = self.v_coef
        return bu + p * (2.0 * cu + 3.0 * p * du), bv + p * (2.0 * cv + 3.0 * p * dv)

    def _speed(self, p):
        tu, tv = self._tangent(p)
        return np.hypot(tu, tv)

    def local(self, ds: np.ndarray):
        p_end = 1.0 if self.normalized else self.length
        arc_end = float(_integrate(self._speed, np.array([p_end]), panels=8)[0])
        target = np.minimum(ds, arc_end)  # a curve shorter than declared continues straight
        p = target * (p_end / arc_end) if arc_end > 0 else np.zeros_like(ds)
        for _ in range(4):
            speed = np.maximum(self._speed(p), 1e-9)
            p = np.clip(p - (_integrate(self._speed, p, panels=4) - target) / speed, 0.0, p_end)
        u, v = self._eval(p)
        tu, tv = self._tangent(p)
        h = np.arctan2(tv, tu)
        extra = ds - target
        return u + extra * np.cos(h), v + extra * np.sin(h), h


def poly3(a: float, b: float, c: float, d: float, length: float) -> ParamPoly3:
    """The ``<poly3>`` shape v(u) = a + b u + c u^2 + d u^3: a paramPoly3 with u(p) = p."""
    return ParamPoly3((0.0, 1.0, 0.0, 0.0), (a, b, c, d), False, length)


Shape = Line | Arc | Spiral | ParamPoly3


@dataclass(frozen=True)
class Segment:
    """One ``<geometry>`` record: a shape placed at (x, y, hdg) from reference-line s."""

    s: float
    x: float
    y: float
    hdg: float
    length: float
    shape: Shape

    def evaluate(self, ds: np.ndarray):
        """Map-frame (x, y, heading) at distances ``ds`` from this segment's start."""
        ds = np.asarray(ds, dtype=float)
        inside = np.minimum(np.maximum(ds, 0.0), self.length)
        lx, ly, lh = self.shape.local(inside)
        extra = ds - inside  # tangent continuation beyond the ends
        lx, ly = lx + extra * np.cos(lh), ly + extra * np.sin(lh)
        c, s = np.cos(self.hdg), np.sin(self.hdg)
        return self.x + c * lx - s * ly, self.y + s * lx + c * ly, self.hdg + lh


@dataclass(frozen=True, eq=False)
class PlanView:
    """The reference line: segments sorted by s."""

    segments: tuple[Segment, ...]

    def __post_init__(self):
        object.__setattr__(self, "_starts", np.array([g.s for g in self.segments]))

    def evaluate(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) of the reference line at s (any shape)."""
        s = np.asarray(s, dtype=float)
        flat = s.ravel()
        idx = np.clip(np.searchsorted(self._starts, flat, side="right") - 1, 0, len(self.segments) - 1)
        out = np.empty((3, flat.size))
        for i in np.unique(idx):
            m = idx == i
            seg = self.segments[i]
            out[:, m] = seg.evaluate(flat[m] - seg.s)
        x, y, h = (o.reshape(s.shape) for o in out)
        return x, y, h
