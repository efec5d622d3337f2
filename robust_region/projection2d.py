"""Recursive projection in the plane (Bretl & Lall; paper section II-A).

Given a support oracle of a convex region :math:`p \\subset R^2`, which
returns a point :math:`v^* \\in \\arg\\max_{v \\in p} d^T v`, the algorithm
keeps

* an inner approximation: the convex hull of the support points found,
* an outer approximation: the intersection of the half-planes
  :math:`d_i^T x \\le d_i^T v_i`,

whose difference is a disjoint union of triangles, one per inner edge
:math:`(v_i, v_{i+1})`, with apex :math:`w_i` where the two supporting lines
meet. Each step queries the outward normal of the edge whose triangle has
the largest area, and splits that triangle in two.
"""

from __future__ import annotations

import bisect
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .exceptions import EmptyRegionError, GeometryError
from .polygon import Polygon

LOGGER = logging.getLogger(__name__)

SupportFunction2D = Callable[[np.ndarray], np.ndarray]

#: Support points closer than this are considered equal [m].
POINT_TOL = 1e-9


@dataclass
class _Support:
    angle: float
    direction: np.ndarray
    point: np.ndarray
    offset: float
    xy: tuple[float, float] = (0.0, 0.0)  # ``point`` as floats (fast path)
    dxy: tuple[float, float] = (0.0, 0.0)  # ``direction`` as floats


def _line_intersection(a: _Support, b: _Support) -> tuple[float, float] | None:
    (a0, a1), (b0, b1) = a.dxy, b.dxy
    det = a0 * b1 - a1 * b0
    if abs(det) < 1e-14:
        return None
    return (
        (a.offset * b1 - a1 * b.offset) / det,
        (a0 * b.offset - a.offset * b0) / det,
    )


def _triangle_area(
    a: tuple[float, float], w: tuple[float, float], b: tuple[float, float]
) -> float:
    return 0.5 * abs(
        (w[0] - a[0]) * (b[1] - a[1]) - (w[1] - a[1]) * (b[0] - a[0])
    )


@dataclass
class RecursiveProjection2D:
    """Inner and outer polygon approximations refined by support queries.

    Args:
        support: Oracle ``d -> v*`` (unit direction in, point in [m] out).
        init_directions: Initial directions; default three at 120 degrees,
            whose supporting lines always bound a triangle.
        point_tol: Support points closer than this are merged [m].

    Raises:
        EmptyRegionError: The region is flat (a segment or a point).
    """

    support: SupportFunction2D
    init_directions: npt.ArrayLike | None = None
    point_tol: float = POINT_TOL
    supports: list[_Support] = field(default_factory=list, init=False)
    _angles: list[float] = field(default_factory=list, init=False)
    iterations: int = field(default=0, init=False)
    support_calls: int = field(default=0, init=False)
    support_time: float = field(default=0.0, init=False)
    geometry_time: float = field(default=0.0, init=False)
    history: list[tuple[int, float, float]] = field(
        default_factory=list, init=False
    )

    def __post_init__(self) -> None:
        """Query the initial directions."""
        if self.init_directions is None:
            angles = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3]) + 0.1
            dirs = np.column_stack([np.cos(angles), np.sin(angles)])
        else:
            dirs = np.atleast_2d(np.asarray(self.init_directions, float))
            dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
        for d in dirs:
            self._insert(self._query(d))
        gaps = np.diff(
            [s.angle for s in self.supports]
            + [self.supports[0].angle + 2 * np.pi]
        )
        if np.max(gaps) >= np.pi:
            raise GeometryError(
                "initial directions do not positively span the plane: the "
                "outer approximation would be unbounded"
            )
        if self._flat():
            # Several initial directions can share one support point (a
            # corner of the region): query both normals of the line through
            # the points before concluding that the region is flat.
            pts = self._points()
            spread = pts - pts.mean(axis=0)
            _, _, vt = np.linalg.svd(spread)
            normal = vt[-1] / np.linalg.norm(vt[-1])
            for d in (normal, -normal):
                self._insert(self._query(d))
        self._areas = [self._area(i) for i in range(len(self.supports))]
        self._check_not_flat()
        pts = np.array([s.point for s in self.supports])
        x, y = pts[:, 0], pts[:, 1]
        self._inner_area = 0.5 * float(
            np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
        )
        self._record()

    def _query(self, direction: np.ndarray) -> _Support:
        start = time.perf_counter()
        point = np.asarray(self.support(direction), dtype=float)
        self.support_time += time.perf_counter() - start
        self.support_calls += 1
        dx, dy = float(direction[0]), float(direction[1])
        px, py = float(point[0]), float(point[1])
        angle = math.atan2(dy, dx) % (2 * math.pi)
        offset = dx * px + dy * py
        return _Support(angle, direction, point, offset, (px, py), (dx, dy))

    def _points(self) -> np.ndarray:
        return np.array([s.point for s in self.supports])

    def _insert(self, item: _Support) -> int:
        index = bisect.bisect_left(self._angles, item.angle)
        self._angles.insert(index, item.angle)
        self.supports.insert(index, item)
        return index

    def _area(self, i: int) -> float:
        """Area of the uncertainty triangle between supports i and i+1."""
        a = self.supports[i]
        b = self.supports[(i + 1) % len(self.supports)]
        dx = a.xy[0] - b.xy[0]
        dy = a.xy[1] - b.xy[1]
        if dx * dx + dy * dy <= self.point_tol**2:
            return 0.0
        w = _line_intersection(a, b)
        if w is None:
            return 0.0
        return _triangle_area(a.xy, w, b.xy)

    def _flat(self) -> bool:
        centered = self._points() - self._points().mean(axis=0)
        return bool(np.linalg.matrix_rank(centered, tol=self.point_tol) < 2)

    def _check_not_flat(self) -> None:
        pts = self._points()
        if self._flat():
            raise EmptyRegionError(
                "the region is flat: every support point lies on one line "
                f"(points {np.array2string(pts, precision=4)}); collinear "
                "contacts or an empty interior"
            )

    def _record(self) -> None:
        self.history.append(
            (self.support_calls, self.inner_area, self.outer_area)
        )

    @property
    def inner_area(self) -> float:
        """Area of the inner approximation [m^2]."""
        return self._inner_area

    @property
    def outer_area(self) -> float:
        """Area of the outer approximation [m^2]."""
        return self.inner_area + math.fsum(self._areas)

    @property
    def relative_gap(self) -> float:
        """:math:`(A_{out} - A_{in}) / A_{in}` [-]."""
        return math.fsum(self._areas) / max(self.inner_area, 1e-300)

    def step(self, direction: npt.ArrayLike | None = None) -> None:
        """One iteration: query the normal of the largest triangle's edge.

        Args:
            direction: Optional direction to query instead (used to refine
                toward given points); it must point into one triangle.
        """
        start = time.perf_counter()
        if direction is None:
            areas = self._areas
            i = max(range(len(areas)), key=areas.__getitem__)
            a = self.supports[i].point
            b = self.supports[(i + 1) % len(self.supports)].point
            ex, ey = float(b[0] - a[0]), float(b[1] - a[1])
            norm = math.hypot(ex, ey)
            d = np.array([ey / norm, -ex / norm])
            neighbours = (a, b)
        else:
            d = np.asarray(direction, dtype=float)
            d = d / np.linalg.norm(d)
            neighbours = None
        self.geometry_time += time.perf_counter() - start
        item = self._query(d)
        start = time.perf_counter()
        # The true support value is at least that of every known point:
        # an interior-point solution slightly inside must not cut the
        # outer approximation into the inner one.
        # For an edge normal, the known maximum is at the edge's ends.
        if neighbours is None:
            known = float(np.max(self._points() @ d))
        else:
            known = max(float(d[0] * p[0] + d[1] * p[1]) for p in neighbours)
        if item.offset < known:
            item.offset = known
        index = self._insert(item)
        n = len(self.supports)
        prev = (index - 1) % n
        a, b = self.supports[prev].point, self.supports[(index + 1) % n].point
        v = item.point
        self._inner_area += 0.5 * float(
            (v[0] - a[0]) * (b[1] - a[1]) - (v[1] - a[1]) * (b[0] - a[0])
        )
        self._areas.insert(index, 0.0)
        self._areas[prev] = self._area(prev)
        self._areas[index] = self._area(index)
        self.iterations += 1
        self.geometry_time += time.perf_counter() - start
        self._record()

    def refine(self, direction: npt.ArrayLike) -> bool:
        """Query ``direction`` if it points into an uncertainty triangle.

        The support point of a direction lies between the support points
        of the neighbouring directions (by angle), so a query splits the
        triangle of that angular sector; when the triangle has zero area
        the boundary is known there and nothing is done.

        Args:
            direction: Query direction (any non-zero length).

        Returns:
            True when a query was made.
        """
        d = np.asarray(direction, dtype=float)
        angle = math.atan2(float(d[1]), float(d[0])) % (2 * math.pi)
        index = bisect.bisect_right(self._angles, angle) - 1
        if self._areas[index % len(self._areas)] <= 0.0:
            return False
        self.step(d)
        return True

    def run(
        self,
        *,
        tol: float = 1e-3,
        abs_tol: float = 0.0,
        max_iter: int = 500,
        time_limit: float | None = None,
        on_step: Callable[[float], None] | None = None,
    ) -> str:
        """Refine until the relative area gap is <= ``tol``.

        Stops at the first of, checked before each step:

        .. math::

            A_{out} - A_{in} \\le tol \\, A_{in}, \\qquad
            A_{out} - A_{in} \\le \\text{abs\\_tol},

        ``max_iter`` iterations in total, or ``time_limit`` seconds since
        the call. Each step is one support query, so the time limit is
        overrun by at most one query and its bookkeeping.

        Args:
            tol: Relative gap :math:`(A_{out} - A_{in})/A_{in}` [-].
            abs_tol: Absolute gap [m^2].
            max_iter: Maximum number of iterations (support queries after
                the initial ones), counted since the engine was built.
            time_limit: Wall-time budget of this call [s]; ``None`` for no
                limit, a value <= 0 stops before the first step.
            on_step: Called after each step with the relative gap [-].

        Returns:
            Why it stopped: ``"tol"``, ``"abs_tol"``, ``"max_iter"`` or
            ``"time_limit"``.
        """
        deadline = (
            None if time_limit is None else time.perf_counter() + time_limit
        )
        while True:
            gap = math.fsum(self._areas)
            if gap <= tol * self.inner_area:
                return "tol"
            if gap <= abs_tol:
                return "abs_tol"
            if self.iterations >= max_iter:
                return "max_iter"
            if deadline is not None and time.perf_counter() >= deadline:
                return "time_limit"
            self.step()
            if on_step is not None:
                on_step(self.relative_gap)

    def inner(self) -> Polygon:
        """Inner approximation (certified points' hull)."""
        return Polygon.from_vertices([s.point for s in self.supports])

    def outer(self) -> Polygon:
        """Outer approximation: vertices are the triangles' apexes."""
        vertices: list[tuple[float, float]] = []
        n = len(self.supports)
        for i in range(n):
            a, b = self.supports[i], self.supports[(i + 1) % n]
            vertices.append(a.xy)
            if self._areas[i] > 0.0:
                w = _line_intersection(a, b)
                if w is not None:
                    vertices.append(w)
        return Polygon.from_vertices(np.array(vertices))
