"""Outer approximation of Algorithm 1 and its clipping by new planes.

Every query direction :math:`d_k` of Algorithm 1 gives a half-space
:math:`\\{c \\mid d_k^T c \\le o_k\\}` containing the region, so

.. math::

    P_\\text{outer} = \\bigcap_k \\{c \\mid d_k^T c \\le o_k\\} \\supseteq P.

:class:`OuterApproximation` keeps it as a polytope with both
representations: vertices, facet planes, the polygon of each facet (a
cycle of vertex ids, counter-clockwise seen from outside) and a fan
triangulation of each polygon. A new plane :math:`n^T x \\le o` clips it
in place (:meth:`OuterApproximation.clip`): only the vertices beyond the
plane (:math:`n^T v - o >` ``eps``) and the facets they are on are
touched. Each touched facet polygon is clipped (the vertices beyond form
one arc, replaced by the two crossing points of its end edges, shared
with the facet across each edge), facets left with fewer than three
vertices disappear, and the new facet is the cycle of the cut segments.
The only pass over all vertices is one product :math:`V n - o`.

The volume is kept as the sum over the facets of the cones to a fixed
interior point ``apex``,

.. math::

    V(P_\\text{outer}) = \\frac{1}{3} \\sum_f (o_f - n_f^T a) S_f,

updated for the touched facets only (:math:`S_f` the facet area).

:class:`PlanarOuter` is the 2D counterpart (stability polygons), rebuilt
from all half-planes at every cut.
"""

from __future__ import annotations

import numpy as np

from .contacts import cross_rows
from .conversions import polyhedron_from_halfspaces
from .exceptions import GeometryError
from .polytope import HALFSPACE_TOL, Polyhedron, plane_heights

__all__ = ["FULL_CHECK_BUDGET", "OuterApproximation", "PlanarOuter"]

#: Initial capacity of the vertex, facet and triangle arrays.
_INITIAL_CAPACITY = 64

#: Largest (points x planes) product of a full check of
#: :meth:`OuterApproximation.check`; past it the quadratic part is left to
#: the per-step checks, which imply it.
FULL_CHECK_BUDGET = 1 << 22

#: Plane row of a free facet slot: every height is -inf.
_FREE_PLANE = np.array([0.0, 0.0, 0.0, -np.inf])


def _grow(array: np.ndarray, size: int, fill: float | int) -> np.ndarray:
    """``array`` with at least ``size`` rows (doubling), new rows ``fill``."""
    if array.shape[0] >= size:
        return array
    rows = max(size, 2 * array.shape[0])
    grown = np.full((rows, *array.shape[1:]), fill, dtype=array.dtype)
    grown[: array.shape[0]] = array
    return grown


def _facet_cycles(
    vertices: np.ndarray, normals: np.ndarray, member: np.ndarray
) -> list[list[int]]:
    """Vertex ids of each facet polygon, sorted by angle around its centre.

    All facets at once: in the orthonormal basis :math:`(u, w)` of each
    plane (:math:`u \\times w = n`), the angle of every member vertex
    about the mean of the facet's vertices, then one sort by (facet,
    angle); counter-clockwise seen from outside.

    Args:
        vertices: Vertices [m], shape ``(k, 3)``.
        normals: Unit facet normals, shape ``(m, 3)``.
        member: Incidence, ``member[v, f]`` when vertex ``v`` is on facet
            ``f``, shape ``(k, m)``; at least three vertices per facet.

    Returns:
        One list of vertex ids per facet.
    """
    facet, vertex = np.nonzero(member.T)  # grouped by facet
    count = np.bincount(facet, minlength=normals.shape[0])
    start = np.cumsum(count) - count
    xyz = vertices[vertex]
    centre = np.add.reduceat(xyz, start, axis=0) / count[:, None]
    axis = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    u = cross_rows(normals, axis)
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = cross_rows(normals, u)
    rel = xyz - centre[facet]
    angle = np.arctan2(
        np.einsum("ij,ij->i", rel, w[facet]),
        np.einsum("ij,ij->i", rel, u[facet]),
    )
    ordered = vertex[np.lexsort((angle, facet))].tolist()
    return [ordered[a : a + c] for a, c in zip(start.tolist(), count.tolist())]


class OuterApproximation:
    """Intersection of half-spaces in 3D with vertices, polygons, fans.

    Build it with :meth:`from_halfspaces` or :meth:`from_polytope`; refine
    it with :meth:`clip`. The vertex coordinates and the facet planes are
    kept in arrays (for the products over all of them) and mirrored in
    Python lists (for the few that each clip touches).

    Callers read the attributes only.

    Attributes:
        points: Vertex slots in homogeneous coordinates :math:`(x, 1)`
            [m], shape ``(capacity_v, 4)``; NaN for free slots (so every
            comparison with them is false).
        vertex_planes: Facets of each vertex slot, ``(capacity_v, w)``,
            ``-1`` for none (in any order).
        planes4: Plane of each facet slot as a row :math:`(n, -o)`, shape
            ``(capacity_f + 1, 4)``: the height of a point above it is
            ``planes4 @ (x, 1)``; :math:`(0, 0, 0, -\\infty)` for free
            slots, and a last row of zeros (the facet of index -1).
        cycles: Vertex ids of each facet polygon, counter-clockwise seen
            from outside (``None`` for free slots).
        tri_start: First fan triangle of each facet in ``fan``.
        tri_count: Number of fan triangles of each facet.
        fan: Fan triangles (vertex ids), ``(capacity_t, 3)``.
        fan_area: Their areas [m^2], ``(capacity_t,)``.
        apex: Fixed interior point of the volume formula [m], ``(3,)``.
        volume: :math:`V(P_\\text{outer})` [m^3].
        fresh: Vertex ids created or given a plane by the last clip.
        last_plane: Facet id of the last clip's plane (-1 if none).
        last_changed: Facet ids whose polygon the last clip changed or
            created (the new facet included).
        last_dropped: Facet ids the last clip removed.

    Args:
        apex: A point that stays strictly inside [m], shape ``(3,)``.
    """

    def __init__(self, apex: np.ndarray) -> None:
        cap = _INITIAL_CAPACITY
        self.points = np.full((cap, 4), np.nan)
        self.vertex_planes = np.full((cap, 4), -1, dtype=np.int64)
        self.coords: list[tuple[float, float, float] | None] = []
        self._vertex_free: list[int] = []
        # One more row than facet slots: vertex_planes' -1 entries index
        # the last one, a zero plane without triangles.
        self.planes4 = np.tile(_FREE_PLANE, (cap + 1, 1))
        self.planes4[-1] = 0.0
        self.tri_start = np.zeros(cap + 1, dtype=np.int64)
        self.tri_count = np.zeros(cap + 1, dtype=np.int64)
        self.cycles: list[list[int] | None] = []
        self._homogeneous = np.ones(4)  # (n, -o) of the plane clipping
        # Per facet slot: (n_x, n_y, n_z, o), o - n^T apex [m], area [m^2].
        self.planes: list[tuple[float, float, float, float] | None] = []
        self.facet_height: list[float] = []
        self.facet_area: list[float] = []
        self._facet_free: list[int] = []
        self.fan = np.zeros((4 * cap, 3), dtype=np.int64)
        self.fan_area = np.zeros(4 * cap)
        self._fan_end = 0
        self._fan_live = 0
        self.apex = np.asarray(apex, dtype=float).copy()
        self.volume = 0.0
        self.fresh = np.zeros(0, dtype=np.int64)
        self.last_plane = -1
        self.last_changed = np.zeros(0, dtype=np.int64)
        self.last_dropped = np.zeros(0, dtype=np.int64)

    # -- construction ---------------------------------------------------------

    @classmethod
    def from_halfspaces(
        cls,
        normals: np.ndarray,
        offsets: np.ndarray,
        interior_point: np.ndarray,
        *,
        tol: float = HALFSPACE_TOL,
    ) -> OuterApproximation:
        """Vertex enumeration of :math:`\\{x \\mid N x \\le o\\}` from scratch.

        qhull (cddlib fallback) through
        :func:`~robust_region.conversions.polyhedron_from_halfspaces`, then
        :meth:`from_polytope`.

        Args:
            normals: Unit normals, shape ``(m, 3)``.
            offsets: Offsets [m], shape ``(m,)``.
            interior_point: A strictly interior point [m], also the apex.
            tol: Incidence tolerance [m]: vertices of nearly parallel
                planes are only known to about 1e-8 m.

        Returns:
            The outer approximation.

        Raises:
            GeometryError: If the set is unbounded, the enumeration fails,
                or the volumes disagree.
        """
        poly = polyhedron_from_halfspaces(
            normals, offsets, interior_point=interior_point
        )
        return cls.from_polytope(
            normals,
            offsets,
            poly.vertices,
            interior_point,
            volume=poly.volume,
            tol=tol,
        )

    @classmethod
    def from_polytope(
        cls,
        normals: np.ndarray,
        offsets: np.ndarray,
        vertices: np.ndarray,
        apex: np.ndarray,
        *,
        volume: float | None,
        tol: float = HALFSPACE_TOL,
    ) -> OuterApproximation:
        """From planes and the vertices of their intersection.

        A plane is a facet when at least three vertices are on it (within
        ``tol``); of several planes with the same vertices, the first is
        kept. Each facet polygon is sorted by angle around its centre.

        Args:
            normals: Unit normals, shape ``(m, 3)``.
            offsets: Offsets [m], shape ``(m,)``.
            vertices: The vertices of the intersection [m], ``(k, 3)``.
            apex: A strictly interior point [m], shape ``(3,)``.
            volume: The volume of the intersection [m^3], to check the
                facet polygons against; ``None`` for no check.
            tol: Incidence tolerance [m].

        Returns:
            The outer approximation.

        Raises:
            GeometryError: If the volume from the polygons disagrees.
        """
        incidence = np.abs(vertices @ normals.T - offsets) <= tol
        facet = incidence.sum(axis=0) >= 3
        # Planes with the same vertex set are one facet: keep the first.
        seen: set[bytes] = set()
        keep = []
        for j in np.flatnonzero(facet).tolist():
            key = incidence[:, j].tobytes()
            if key not in seen:
                seen.add(key)
                keep.append(j)
        self = cls(np.asarray(apex, dtype=float))
        k = vertices.shape[0]
        self._vertex_slots(k)
        self.points[:k, :3] = vertices
        self.points[:k, 3] = 1.0
        self.coords = [tuple(row) for row in vertices.tolist()]  # type: ignore[misc]
        m = len(keep)
        self._facet_slots(m)
        self.planes4[:m, :3] = normals[keep]
        self.planes4[:m, 3] = -offsets[keep]
        heights = offsets[keep] - normals[keep] @ self.apex
        self.planes = [
            (float(n[0]), float(n[1]), float(n[2]), float(o))
            for n, o in zip(normals[keep], offsets[keep], strict=True)
        ]
        self.facet_height = heights.tolist()
        self.facet_area = [0.0] * m
        member = incidence[:, keep]
        degree = member.sum(axis=1)
        width = max(4, int(degree.max(initial=0)))
        self.vertex_planes = np.full(
            (self.points.shape[0], width), -1, dtype=np.int64
        )
        rows, cols = np.nonzero(member)
        rank = np.arange(rows.size) - (np.cumsum(degree) - degree)[rows]
        self.vertex_planes[rows, rank] = cols
        cycles: list[list[int] | None] = [
            *_facet_cycles(vertices, self.planes4[:m, :3], member)
        ]
        self.cycles = cycles
        self._refan(list(range(m)))
        self.volume = sum(
            h * a / 3.0
            for h, a in zip(self.facet_height, self.facet_area, strict=True)
        )
        if volume is None:
            return self
        surface = 6.0 * volume ** (2.0 / 3.0)
        allowed = 1e-7 * volume + 1e-6 * surface
        if not abs(self.volume - volume) <= allowed:
            raise GeometryError(
                f"inconsistent outer volume: {self.volume:.9g} m^3 from the "
                f"facet polygons, {volume:.9g} m^3 from qhull"
            )
        return self

    # -- capacity -------------------------------------------------------------

    def _vertex_slots(self, n: int) -> None:
        if self.points.shape[0] < n:
            self.points = _grow(self.points, n, np.nan)
            self.vertex_planes = _grow(self.vertex_planes, n, -1)

    def _facet_slots(self, n: int) -> None:
        old = self.planes4.shape[0] - 1
        if old < n:
            size = max(n, 2 * old)
            planes = np.tile(_FREE_PLANE, (size + 1, 1))
            planes[:old] = self.planes4[:old]
            planes[-1] = 0.0
            self.planes4 = planes
            # The extra last slot keeps no triangles (see __init__).
            count = np.zeros(size + 1, dtype=np.int64)
            count[: self.tri_count.shape[0] - 1] = self.tri_count[:-1]
            start = np.zeros(size + 1, dtype=np.int64)
            start[: self.tri_start.shape[0] - 1] = self.tri_start[:-1]
            self.tri_count, self.tri_start = count, start

    @property
    def facet_capacity(self) -> int:
        """Number of facet slots (ids are below it)."""
        return int(self.planes4.shape[0]) - 1

    @property
    def vertices(self) -> np.ndarray:
        """Vertex slots [m], ``(capacity_v, 3)``; NaN for free slots."""
        return self.points[:, :3]

    @property
    def normals(self) -> np.ndarray:
        """Unit outward normal of each facet slot, ``(capacity_f, 3)``."""
        return self.planes4[:-1, :3]

    @property
    def offsets(self) -> np.ndarray:
        """Offset [m] of each facet slot (``+inf``: free)."""
        return -self.planes4[:-1, 3]

    @property
    def vertex_end(self) -> int:
        """One past the last used vertex slot."""
        return len(self.coords)

    @property
    def facet_end(self) -> int:
        """One past the last used facet slot."""
        return len(self.cycles)

    def _new_vertices(
        self, coords: list[tuple[float, float, float]]
    ) -> list[int]:
        """Slots for new vertices (free ones first), coordinates set."""
        ids = []
        for xyz in coords:
            if self._vertex_free:
                v = self._vertex_free.pop()
                self.coords[v] = xyz
            else:
                v = len(self.coords)
                self.coords.append(xyz)
            ids.append(v)
        self._vertex_slots(len(self.coords))
        if ids:
            self.points[ids] = [(x, y, z, 1.0) for x, y, z in coords]
        return ids

    def _new_facet(self, normal: np.ndarray, offset: float) -> int:
        """A slot for a new facet, its plane set."""
        nx, ny, nz = normal.tolist()
        plane = (nx, ny, nz, offset)
        ax, ay, az = self.apex.tolist()
        height = offset - (nx * ax + ny * ay + nz * az)
        if self._facet_free:
            f = self._facet_free.pop()
            self.planes[f] = plane
            self.facet_height[f] = height
            self.facet_area[f] = 0.0
        else:
            f = len(self.cycles)
            self.cycles.append(None)
            self.planes.append(plane)
            self.facet_height.append(height)
            self.facet_area.append(0.0)
            self._facet_slots(f + 1)
        self.planes4[f] = (nx, ny, nz, -offset)
        return f

    def _add_plane(self, vertex: int, facet: int) -> None:
        row = self.vertex_planes[vertex]
        empty = np.flatnonzero(row < 0)
        if empty.size == 0:
            width = self.vertex_planes.shape[1]
            wider = np.full((self.vertex_planes.shape[0], 2 * width), -1)
            wider[:, :width] = self.vertex_planes
            self.vertex_planes = wider
            row = self.vertex_planes[vertex]
            empty = np.array([width])
        row[empty[0]] = facet

    # -- fans ---------------------------------------------------------------

    def _refan(self, facets: list[int]) -> None:
        """Fan-triangulate the polygons of ``facets``; set their areas.

        The triangles are appended to the arena ``fan`` (compacted when
        full); their areas :math:`\\frac{1}{2} \\det(n, v_i - v_0, v_{i+1}
        - v_0)` are positive for counter-clockwise polygons. A handful of
        small polygons: scalar code is cheaper than array calls here.
        """
        cycles, coords, planes = self.cycles, self.coords, self.planes
        rows: list[int] = []
        areas: list[float] = []
        starts: list[int] = []
        counts: list[int] = []
        position = self._fan_end
        old = 0
        tri_count = self.tri_count
        for f in facets:
            cycle = cycles[f]
            assert cycle is not None
            nx, ny, nz, _ = planes[f]  # type: ignore[misc]
            c0 = cycle[0]
            x0, y0, z0 = coords[c0]  # type: ignore[misc]
            previous = cycle[1]
            bx, by, bz = coords[previous]  # type: ignore[misc]
            bx, by, bz = bx - x0, by - y0, bz - z0
            surface = 0.0
            for v in cycle[2:]:
                cx, cy, cz = coords[v]  # type: ignore[misc]
                cx, cy, cz = cx - x0, cy - y0, cz - z0
                area = 0.5 * (
                    nx * (by * cz - bz * cy)
                    + ny * (bz * cx - bx * cz)
                    + nz * (bx * cy - by * cx)
                )
                rows += (c0, previous, v)
                areas.append(area)
                surface += area
                bx, by, bz, previous = cx, cy, cz, v
            self.facet_area[f] = surface
            count = len(cycle) - 2
            starts.append(position)
            counts.append(count)
            position += count
            old += int(tri_count[f])
        total = position - self._fan_end
        if position > self.fan.shape[0]:
            self._compact(self._fan_live + total)
            shift = self._fan_end - (position - total)
            starts = [start + shift for start in starts]
            position += shift
        start = position - total
        self.fan[start:position] = np.array(rows, dtype=np.int64).reshape(
            -1, 3
        )
        self.fan_area[start:position] = areas
        self._fan_live += total - old
        self.tri_start[facets] = starts
        tri_count[facets] = counts
        self._fan_end = position

    def _compact(self, needed: int) -> None:
        """Copy the live fan triangles to the front (grow if needed)."""
        live = np.flatnonzero(self.tri_count[: self.facet_end] > 0)
        count = self.tri_count[live]
        start = self.tri_start[live]
        index = np.repeat(start - (np.cumsum(count) - count), count)
        index += np.arange(index.size)
        fan = self.fan[index]
        area = self.fan_area[index]
        rows = max(2 * needed, self.fan.shape[0])
        self.fan = np.zeros((rows, 3), dtype=np.int64)
        self.fan_area = np.zeros(rows)
        self.fan[: fan.shape[0]] = fan
        self.fan_area[: fan.shape[0]] = area
        self.tri_start[live] = np.cumsum(count) - count
        self._fan_end = fan.shape[0]
        self._fan_live = fan.shape[0]

    # -- queries --------------------------------------------------------------

    def facet_ids(self) -> np.ndarray:
        """Ids of the facets, ascending."""
        return np.flatnonzero(self.planes4[: self.facet_end, 3] > -np.inf)

    def facet_triangles(
        self, facets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The fan triangles of some facets.

        Args:
            facets: Facet ids, shape ``(q,)``.

        Returns:
            ``(triangles, owner)``: the vertices [m] of each triangle,
            counter-clockwise seen from outside, shape ``(t, 3, 3)``, and
            the facet of each, shape ``(t,)``.
        """
        count = self.tri_count[facets]
        stop = np.cumsum(count)
        simplex = np.repeat(self.tri_start[facets] - stop + count, count)
        simplex += np.arange(simplex.size)
        owner = np.repeat(facets, count)
        return self.points[self.fan[simplex], :3], owner

    def edges(self) -> np.ndarray:
        """Edges of the facet polygons (vertex ids), shape ``(e, 2)``."""
        pairs = [
            (cycle[i - 1], cycle[i])
            for cycle in self.cycles
            if cycle is not None
            for i in range(len(cycle))
        ]
        if not pairs:
            return np.zeros((0, 2), dtype=np.int64)
        return np.unique(np.sort(np.array(pairs), axis=1), axis=0)

    def vertex_ids(self) -> np.ndarray:
        """Ids of the vertices (on at least three facets), ascending."""
        planes = self.vertex_planes[: self.vertex_end]
        return np.flatnonzero((planes >= 0).sum(axis=1) >= 3)

    def polyhedron(self) -> Polyhedron:
        """The outer approximation, facets in facet-id order."""
        ids = self.facet_ids()
        return Polyhedron.with_volume(
            self.planes4[ids, :3],
            -self.planes4[ids, 3],
            self.points[self.vertex_ids(), :3],
            self.volume,
        )

    # -- clipping -------------------------------------------------------------

    def clip(
        self, normal: np.ndarray, offset: float, eps: float
    ) -> np.ndarray | None:
        """Clip by :math:`\\{x \\mid n^T x \\le o\\}` in place.

        A vertex within ``eps`` of the plane is on it.

        Args:
            normal: Unit normal, shape ``(3,)``.
            offset: Offset [m].
            eps: Distance [m] under which a vertex is on the plane.

        Returns:
            The vertices [m] of the cut-off part
            :math:`P_\\text{outer} \\cap \\{n^T x \\ge o\\}` (those beyond
            the plane, those on it that the new facet keeps, and the new
            crossing points), or ``None`` if no vertex is beyond (nothing
            changed).

        Raises:
            GeometryError: If the plane leaves no interior or the
                combinatorics are inconsistent (the approximation may then
                be corrupt: rebuild it).
        """
        homogeneous = self._homogeneous
        homogeneous[:3] = normal
        homogeneous[3] = -offset
        s = self.points[: len(self.coords)] @ homogeneous
        beyond = np.flatnonzero(s > eps)
        if beyond.size == 0:
            return None
        if not (s < -eps).any():
            raise GeometryError(
                "the new plane leaves no interior in the outer approximation"
            )
        cycles, coords = self.cycles, self.coords
        touched = sorted(
            {
                f
                for row in self.vertex_planes[beyond].tolist()
                for f in row
                if f >= 0
            }
        )
        flat = [v for f in touched for v in cycles[f]]  # type: ignore[union-attr]
        values = s[flat].tolist()
        crossing: dict[tuple[int, int], int] = {}
        new_coords: list[tuple[float, float, float]] = []
        owners: list[list[int]] = []
        link: dict[int, int] = {}
        updated: list[int] = []
        new_cycles: list[list[int]] = []
        dropped: list[int] = []
        position = 0
        for f in touched:
            cycle = cycles[f]
            assert cycle is not None
            k = len(cycle)
            heights = values[position : position + k]
            position += k
            kept: list[int] = []
            leave = back = 0
            turns = 0
            for i in range(k):
                su = heights[i]
                j = i + 1 if i + 1 < k else 0
                sw = heights[j]
                u_out = su > eps
                if not u_out:
                    kept.append(cycle[i])
                if u_out == (sw > eps):
                    continue
                turns += 1
                u, w = cycle[i], cycle[j]
                inner_height = sw if u_out else su
                if inner_height < -eps:
                    # A crossing point on the edge, shared by both facets.
                    key = (u, w) if u < w else (w, u)
                    x = crossing.get(key)
                    if x is None:
                        x = -1 - len(new_coords)
                        crossing[key] = x
                        a, sa = (w, sw) if u_out else (u, su)
                        b, sb = (u, su) if u_out else (w, sw)
                        t = sa / (sa - sb)
                        ax, ay, az = coords[a]  # type: ignore[misc]
                        bx, by, bz = coords[b]  # type: ignore[misc]
                        new_coords.append(
                            (
                                ax + t * (bx - ax),
                                ay + t * (by - ay),
                                az + t * (bz - az),
                            )
                        )
                        owners.append([f])
                    else:
                        owners[-1 - x].append(f)
                    kept.append(x)
                    point = x
                else:
                    point = w if u_out else u  # a vertex on the plane
                if u_out:
                    back = point
                else:
                    leave = point
            if turns == 0:  # every vertex beyond: the facet is cut off
                dropped.append(f)
                continue
            if turns != 2:
                raise GeometryError(
                    f"outer facet {f} crosses the new plane {turns} times"
                )
            if leave != back:
                link[back] = leave
            if len(kept) >= 3:
                updated.append(f)
                new_cycles.append(kept)
            else:
                dropped.append(f)
        # The new facet: the cut segments (back -> leave) chained.
        if len(link) < 3:
            raise GeometryError("the new facet has fewer than 3 vertices")
        first = next(iter(link))
        cycle_new = [first]
        current = link[first]
        while current != first and len(cycle_new) <= len(link):
            cycle_new.append(current)
            current = link.get(current, first)
        if len(cycle_new) != len(link):
            raise GeometryError(
                "the new facet of the outer approximation is not one cycle"
            )
        if any(len(pair) != 2 for pair in owners):
            raise GeometryError(
                "an edge of the outer approximation is not shared by two "
                "facets"
            )
        # -- commit -----------------------------------------------------------
        beyond_list = beyond.tolist()
        # R = the part cut off: its vertices are those beyond, the
        # crossings and the vertices on the plane (on the new facet).
        on_plane = [v for v in cycle_new if v >= 0]
        removed_part = np.array(
            [coords[v] for v in beyond_list + on_plane] + new_coords,
            dtype=float,
        )
        for v in beyond_list:
            coords[v] = None
        self.points[beyond] = np.nan
        self.vertex_planes[beyond] = -1
        ids = self._new_vertices(new_coords)
        self._vertex_free.extend(beyond_list)
        height, area = self.facet_height, self.facet_area
        self.volume -= sum(height[f] * area[f] for f in updated + dropped) / 3
        new_facet = self._new_facet(normal, float(offset))
        if ids:
            self.vertex_planes[ids, :3] = [
                [pair[0], pair[1], new_facet] for pair in owners
            ]

        for v in on_plane:
            self._add_plane(v, new_facet)
        for f in dropped:
            for v in cycles[f]:  # type: ignore[union-attr]
                if coords[v] is not None:
                    row = self.vertex_planes[v]
                    row[row == f] = -1
            cycles[f] = None
            self.planes[f] = None
            area[f] = 0.0
            self._facet_free.append(f)
        if dropped:
            self.planes4[dropped] = _FREE_PLANE
            self._fan_live -= int(self.tri_count[dropped].sum())
            self.tri_count[dropped] = 0
        for f, kept in zip(updated, new_cycles, strict=True):
            cycles[f] = [ids[-1 - v] if v < 0 else v for v in kept]
        cycles[new_facet] = [ids[-1 - v] if v < 0 else v for v in cycle_new]
        changed = [*updated, new_facet]
        self._refan(changed)
        self.volume += sum(height[f] * area[f] for f in changed) / 3
        self.fresh = np.array(ids + on_plane, dtype=np.int64)
        self.last_plane = new_facet
        self.last_changed = np.array(changed, dtype=np.int64)
        self.last_dropped = np.array(dropped, dtype=np.int64)
        return removed_part

    # -- checks ---------------------------------------------------------------

    def check(
        self,
        points: np.ndarray,
        tol: float,
        old_volume: float,
        volume_rtol: float,
        *,
        full: bool,
    ) -> None:
        """Check the approximation against what is known.

        The new vertices of the last clip (``fresh``) satisfy every plane
        and lie on the planes they are listed on, and the volume did not
        grow (within ``volume_rtol``). By induction every vertex then
        satisfies every plane: the vertices a clip keeps are below its
        plane by construction. The support points need no check either:
        every plane is placed above all of them and every point below all
        planes when it is found (see
        :meth:`~robust_region.projection3d.RecursiveProjection3D.step`).

        With ``full``, everything that is linear in the size is checked
        again from the stored coordinates: every vertex on its listed
        planes, every polygon's area and the volume recomputed from them;
        every vertex and support point against every plane as well while
        that product stays below :data:`FULL_CHECK_BUDGET` pairs.

        Args:
            points: The support points [m], shape ``(n, 3)``.
            tol: Allowed violation [m].
            old_volume: Volume before the clip [m^3] (``inf``: none).
            volume_rtol: Allowed relative growth of the volume [-].
            full: Check everything (see above).

        Raises:
            GeometryError: On the first failed check.
        """
        if full:
            self._check_all(points, tol, volume_rtol)
        checked = self.fresh
        if checked.size:
            # Heights of the new vertices above every plane slot: at most
            # tol (free slots give -inf), and within tol of 0 on the
            # planes they are listed on (a -1 lists the zero last row).
            heights = plane_heights(self.planes4, self.points[checked])
            violation = heights.max()
            if violation > tol:
                raise GeometryError(
                    f"an outer vertex violates a plane by {violation:.3g} m"
                )
            rows = np.arange(checked.size)[:, None]
            drift = np.abs(heights[rows, self.vertex_planes[checked]]).max()
            if drift > tol:
                raise GeometryError(
                    f"an outer vertex is {drift:.3g} m off a plane it is on"
                )
        if not self.volume <= old_volume * (1.0 + volume_rtol):
            raise GeometryError(
                f"the outer volume grew from {old_volume:.6g} to "
                f"{self.volume:.6g} m^3"
            )

    def _check_all(
        self, points: np.ndarray, tol: float, volume_rtol: float
    ) -> None:
        """The ``full`` part of :meth:`check`."""
        ids = self.vertex_ids()
        vertices = self.points[ids]
        listed = self.vertex_planes[ids]
        on = np.einsum("kx,kwx->kw", vertices, self.planes4[listed])
        drift = float(np.abs(on).max(initial=0.0))
        if drift > tol:
            raise GeometryError(
                f"an outer vertex is {drift:.3g} m off a plane it is on"
            )
        facets = self.facet_ids().tolist()
        areas = [self.facet_area[f] for f in facets]
        self._refan(facets)  # recomputed from the coordinates
        fresh_areas = [self.facet_area[f] for f in facets]
        volume = (
            sum(self.facet_height[f] * a for f, a in zip(facets, fresh_areas))
            / 3.0
        )
        surface = float(np.sum(fresh_areas))
        if not (
            np.allclose(areas, fresh_areas, rtol=1e-9, atol=tol * surface)
            and abs(volume - self.volume)
            <= volume_rtol * volume + tol * surface
        ):
            raise GeometryError(
                f"inconsistent outer volume: {self.volume:.9g} m^3 kept, "
                f"{volume:.9g} m^3 from the facet polygons"
            )
        planes = self.planes4[: self.facet_end]
        homogeneous = np.column_stack([points, np.ones(points.shape[0])])
        for name, rows in (
            ("a support point", homogeneous),
            ("a vertex", vertices),
        ):
            if rows.shape[0] * planes.shape[0] > FULL_CHECK_BUDGET:
                continue
            excess = float((rows @ planes.T).max())
            if excess > tol:
                raise GeometryError(
                    f"{name} is {excess:.3g} m outside the outer approximation"
                )


class PlanarOuter:
    """Intersection of half-planes in 2D, rebuilt at every cut.

    Same interface as :class:`OuterApproximation` for the engine; the
    polygon's vertices are kept in counter-clockwise order for the cap
    areas (:func:`~robust_region.uncertainty.cap_volumes`).

    Args:
        normals: Unit normals, shape ``(m, 2)``.
        offsets: Offsets [m], shape ``(m,)``.
        interior_point: A strictly interior point [m], shape ``(2,)``.
    """

    def __init__(
        self,
        normals: np.ndarray,
        offsets: np.ndarray,
        interior_point: np.ndarray,
    ) -> None:
        self._normals = np.array(normals, dtype=float)
        self._offsets = np.array(offsets, dtype=float)
        self._interior = np.asarray(interior_point, dtype=float)
        self._build()

    @classmethod
    def from_halfspaces(
        cls,
        normals: np.ndarray,
        offsets: np.ndarray,
        interior_point: np.ndarray,
        *,
        tol: float = HALFSPACE_TOL,
    ) -> PlanarOuter:
        """Vertex enumeration from scratch (see the class)."""
        del tol  # the enumeration's own tolerance
        return cls(normals, offsets, interior_point)

    def _build(self) -> None:
        poly = polyhedron_from_halfspaces(
            self._normals, self._offsets, interior_point=self._interior
        )
        self._poly = poly
        center = poly.vertices.mean(axis=0)
        rel = poly.vertices - center
        self.polygon = poly.vertices[
            np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
        ]
        self.volume = poly.volume

    def polyhedron(self) -> Polyhedron:
        """The polygon."""
        return self._poly

    def clip(
        self, normal: np.ndarray, offset: float, eps: float
    ) -> np.ndarray | None:
        """Add a half-plane; returns the vertices beyond it (or ``None``)."""
        beyond = self.polygon[self.polygon @ normal - offset > eps]
        if beyond.shape[0] == 0:
            return None
        self._normals = np.vstack([self._normals, normal])
        self._offsets = np.append(self._offsets, offset)
        self._build()
        return beyond

    def check(
        self,
        points: np.ndarray,
        tol: float,
        old_volume: float,
        volume_rtol: float,
        *,
        full: bool,
    ) -> None:
        """Support points inside, volume not grown (see the 3D class)."""
        del full
        excess = float((points @ self._poly.A.T - self._poly.b).max())
        if excess > tol:
            raise GeometryError(
                f"a support point is {excess:.3g} m outside the outer "
                "approximation"
            )
        if not self.volume <= old_volume * (1.0 + volume_rtol):
            raise GeometryError(
                f"the outer volume grew from {old_volume:.6g} to "
                f"{self.volume:.6g} m^3"
            )
