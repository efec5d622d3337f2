"""Inner approximation of Algorithm 1: the convex hull of support points.

:math:`P_\\text{inner} = \\operatorname{conv}\\{c^*_k\\}` grows by one
support point per iteration. :class:`IncrementalHull` updates it in place
(beneath-beyond): a new point :math:`p` sees the facets
:math:`F = \\{x \\mid n^T x \\le o\\}` with :math:`n^T p - o >`
``tol``; they are removed and :math:`p` is coned to their horizon. The work
is proportional to the facets :math:`p` sees, plus one vectorised product
:math:`N p - o` over all facet planes (about 10 ns per facet).

The surface is a triangulation whose triangles are grouped into *faces*,
the facets of the polytope: coplanar triangles (every vertex within
``tol`` of the face plane) share one face, as in
:func:`~robust_region.conversions.merge_coplanar_triangles`. Each face
keeps its plane and the slab :math:`[\\text{low}, o]` of the heights
:math:`n^T v` of its vertices, with :math:`o - \\text{low} \\le`
``tol``; the face plane supports the hull. A new point within ``tol`` of a
face that borders the visible region joins that face when the slab stays
within ``tol`` (a face that cannot take it in is treated as visible), and
consecutive new triangles that are coplanar form one face. Faces are never
split: they are created, extended, or removed whole, so a face id names
the same plane until the face is removed (the uncertainty volumes of
Algorithm 1 are cached by face id).

A point within ``tol`` of the hull (it sees no face by more than ``tol``)
is not added: the hull stays the hull of a subset of the support points,
so every vertex is a support point and the inner approximation stays
certified. Every update is checked locally before it is applied (the
visible region is a disc, the new faces support their neighbours); a
configuration that fails (nearly degenerate triangles) raises
:class:`DegenerateUpdate`, and the caller rebuilds the hull from all
points with qhull (:meth:`IncrementalHull.from_points`).

:class:`PlanarHull` is the 2D counterpart (stability polygons), rebuilt
from scratch at each point: polygons are small.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .conversions import coplanar_groups, polyhedron_from_vertices
from .exceptions import GeometryError
from .polytope import Polyhedron

__all__ = [
    "DegenerateUpdate",
    "HullChange",
    "IncrementalHull",
    "PlanarHull",
]

#: Initial capacity of the triangle and face arrays (grown by doubling).
_INITIAL_CAPACITY = 64

#: Plane row of a free face slot: every height is -inf.
_FREE_PLANE = np.array([0.0, 0.0, 0.0, -np.inf])

#: Most faces a point may be made to see beyond those it sees by more
#: than ``tol`` (faces too close to take it in) before the update is
#: declared degenerate.
_MAX_EXPANSIONS = 8


class DegenerateUpdate(GeometryError):
    """The incremental update met a degenerate configuration.

    Raised before anything is changed; the caller rebuilds the hull from
    scratch (qhull), which handles any configuration.
    """


class HullChange(NamedTuple):
    """What adding a point changed.

    Attributes:
        removed: Face ids that no longer exist, shape ``(r,)``.
        changed: Face ids whose plane is new or moved, shape ``(c,)``:
            the new faces and the extended faces whose offset grew.
        extended: Face ids that gained triangles without their plane
            moving, shape ``(e,)`` (their uncertainty volume is the same,
            their area is not).
    """

    removed: np.ndarray
    changed: np.ndarray
    extended: np.ndarray = np.zeros(0, dtype=np.int64)


def _grow(array: np.ndarray, size: int, fill: float | int) -> np.ndarray:
    """``array`` with at least ``size`` rows (doubling), new rows ``fill``."""
    if array.shape[0] >= size:
        return array
    rows = max(size, 2 * array.shape[0])
    grown = np.full((rows, *array.shape[1:]), fill, dtype=array.dtype)
    grown[: array.shape[0]] = array
    return grown


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross products of ``(k, 3)`` arrays.

    Cheaper than :func:`numpy.cross` on small arrays.
    """
    out = np.empty_like(u)
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out


class IncrementalHull:
    """Convex hull in 3D updated point by point, with merged faces.

    Build it with :meth:`from_points`. Vertices are point indices (the
    order in which the support points were found); the coordinates of
    every point given are kept, hull vertex or not. The triangulation is
    held in Python lists (each update touches a few triangles, for which
    scalar code is cheaper than array calls); the face planes, which every
    update scans, in arrays.

    Callers read the attributes only.

    Attributes:
        planes: Plane of each face slot as a row :math:`(n, -o)`, shape
            ``(capacity, 4)``, so that the height of a point above it is
            ``planes @ (x, 1)``; :math:`(0, 0, 0, -\\infty)` for free slots
            (every height is then :math:`-\\infty`).
        lows: Lowest height :math:`n^T v` [m] of a vertex of each face.
        volume: Volume of the hull [m^3].
        tol: Coplanarity tolerance [m].

    Args:
        tol: Coplanarity tolerance [m].
    """

    def __init__(self, tol: float) -> None:
        self.tol = float(tol)
        cap = _INITIAL_CAPACITY
        self.xyz = np.zeros((cap, 3))  # [m] every point, by index
        self.coords: list[tuple[float, float, float]] = []
        self.count = 0  # points stored
        # Reference point of the tetrahedron volumes [m].
        self.center = (0.0, 0.0, 0.0)
        # Triangles: vertices counter-clockwise seen from outside, the
        # neighbour across edge (v_i, v_{i+1}), face (-1: free slot),
        # signed volume of the tetrahedron (center, v_0, v_1, v_2).
        self.tri: list[tuple[int, int, int]] = []
        self.nbr: list[list[int]] = []
        self.tri_face: list[int] = []
        self.tri_volume: list[float] = []
        self._tri_free: list[int] = []
        # Faces: plane, slab bottom, triangles, one of them (anchor).
        self.planes = np.tile(_FREE_PLANE, (cap, 1))
        self.lows = np.full(cap, np.inf)
        self._homogeneous = np.ones(4)  # (p, 1) of the point being added
        self.face_tris: list[list[int] | None] = []
        self.anchor: list[int] = []
        self._face_free: list[int] = []
        self.volume = 0.0

    # -- construction ---------------------------------------------------------

    @classmethod
    def from_points(cls, points: np.ndarray, tol: float) -> IncrementalHull:
        """Hull of ``points`` from scratch (qhull), faces merged.

        The faces are the groups of
        :func:`~robust_region.conversions.coplanar_groups`.

        Args:
            points: Points [m], shape ``(n, 3)``, full-dimensional.
            tol: Coplanarity tolerance [m].

        Returns:
            The hull, ready for :meth:`add`.

        Raises:
            GeometryError: If qhull fails.
        """
        self = cls(tol)
        n = points.shape[0]
        self._store(n)
        self.xyz[:n] = points
        self.coords = [tuple(row) for row in points.tolist()]  # type: ignore[misc]
        self.count = n
        center = points.mean(axis=0)
        self.center = tuple(center.tolist())  # type: ignore[assignment]
        try:
            hull = ConvexHull(points - center)
        except QhullError as exn:
            raise GeometryError(
                f"qhull failed on the inner hull: {exn}"
            ) from exn
        group, normals = coplanar_groups(hull, tol)
        simplices = hull.simplices.astype(np.int64)
        rel = hull.points
        edge1 = rel[simplices[:, 1]] - rel[simplices[:, 0]]
        edge2 = rel[simplices[:, 2]] - rel[simplices[:, 0]]
        flip = (
            np.einsum("kx,kx->k", _cross(edge1, edge2), hull.equations[:, :3])
            < 0
        )
        # Neighbour across edge (v_e, v_e+1) = qhull's opposite v_e+2.
        order = np.where(flip[:, None], [0, 2, 1], [0, 1, 2])
        tri = np.take_along_axis(simplices, order, axis=1)
        nbr = np.take_along_axis(
            hull.neighbors.astype(np.int64), order[:, [2, 0, 1]], axis=1
        )
        a, b, c = rel[tri[:, 0]], rel[tri[:, 1]], rel[tri[:, 2]]
        volumes = np.einsum("kx,kx->k", a, _cross(b, c)) / 6.0
        self.tri = [tuple(row) for row in tri.tolist()]  # type: ignore[misc]
        self.nbr = nbr.tolist()
        self.tri_face = group.tolist()
        self.tri_volume = volumes.tolist()
        f = normals.shape[0]
        self._faces(f)
        heights = np.einsum("kvx,kx->kv", rel[tri], normals[group])
        high = np.full(f, -np.inf)
        low = np.full(f, np.inf)
        np.maximum.at(high, group, heights.max(axis=1))
        np.minimum.at(low, group, heights.min(axis=1))
        self.planes[:f, :3] = normals
        self.planes[:f, 3] = -(high + normals @ center)
        self.lows[:f] = low + normals @ center
        by_face = np.argsort(group, kind="stable")
        starts = np.searchsorted(group[by_face], np.arange(f + 1)).tolist()
        members = by_face.tolist()
        self.face_tris = [
            members[starts[face] : starts[face + 1]] for face in range(f)
        ]
        self.anchor = [members[starts[face]] for face in range(f)]
        self.volume = float(volumes.sum())
        return self

    # -- capacity -------------------------------------------------------------

    def _store(self, n: int) -> None:
        self.xyz = _grow(self.xyz, n, 0.0)

    def _faces(self, n: int) -> None:
        """Make room for ``n`` face slots (the lists hold the used ones)."""
        if self.planes.shape[0] < n:
            size = max(n, 2 * self.planes.shape[0])
            planes = np.tile(_FREE_PLANE, (size, 1))
            planes[: self.planes.shape[0]] = self.planes
            self.planes = planes
            self.lows = _grow(self.lows, n, np.inf)

    def _new_face(self) -> int:
        if self._face_free:
            return self._face_free.pop()
        self.face_tris.append(None)
        self.anchor.append(-1)
        self._faces(len(self.face_tris))
        return len(self.face_tris) - 1

    def _new_triangle(self) -> int:
        if self._tri_free:
            return self._tri_free.pop()
        self.tri.append((0, 0, 0))
        self.nbr.append([-1, -1, -1])
        self.tri_face.append(-1)
        self.tri_volume.append(0.0)
        return len(self.tri) - 1

    # -- queries --------------------------------------------------------------

    @property
    def capacity(self) -> int:
        """Number of face slots (ids are below it)."""
        return int(self.planes.shape[0])

    @property
    def face_end(self) -> int:
        """One past the last used face slot."""
        return len(self.face_tris)

    @property
    def normals(self) -> np.ndarray:
        """Unit outward normal of each face slot, ``(capacity, 3)``."""
        return self.planes[:, :3]

    @property
    def offsets(self) -> np.ndarray:
        """Offset :math:`o` [m] of each face slot (``+inf``: free)."""
        return -self.planes[:, 3]

    def face_ids(self) -> np.ndarray:
        """Ids of the faces, ascending."""
        return np.flatnonzero(self.planes[: self.face_end, 3] > -np.inf)

    def anchors(self, faces: np.ndarray) -> np.ndarray:
        """A point of each face's plane [m], on the hull, ``(k, 3)``.

        A vertex of the face projected on its plane (it moves by at most
        ``tol``).
        """
        tri, anchor = self.tri, self.anchor
        vertex = self.xyz[[tri[anchor[f]][0] for f in faces.tolist()]]
        plane = self.planes[faces]
        height = np.einsum("kx,kx->k", vertex, plane[:, :3]) + plane[:, 3]
        return vertex - height[:, None] * plane[:, :3]

    def face_triangles(
        self, faces: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The triangles of some faces.

        Args:
            faces: Face ids, shape ``(q,)``.

        Returns:
            ``(triangles, owner)``: the vertices [m] of each triangle,
            counter-clockwise seen from outside, shape ``(t, 3, 3)``, and
            the face of each, shape ``(t,)``.
        """
        tri, members = self.tri, self.face_tris
        index: list[tuple[int, int, int]] = []
        owner: list[int] = []
        for f in faces.tolist():
            triangles = members[f]
            assert triangles is not None
            index.extend(tri[t] for t in triangles)
            owner.extend([f] * len(triangles))
        vertices = np.array(index, dtype=np.int64).reshape(-1, 3)
        return self.xyz[vertices], np.array(owner, dtype=np.int64)

    def edges(self) -> np.ndarray:
        """Edges of the triangulation (point indices), shape ``(e, 2)``.

        The diagonals of merged faces are included.
        """
        _, tri, _ = self._arrays()
        pairs = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        return np.unique(np.sort(pairs, axis=1), axis=0)

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Alive triangles as arrays: ``(ids, vertices, faces)``."""
        face = np.array(self.tri_face, dtype=np.int64)
        alive = np.flatnonzero(face >= 0)
        tri = np.array(self.tri, dtype=np.int64).reshape(-1, 3)
        return alive, tri[alive], face[alive]

    def vertex_index(self) -> np.ndarray:
        """Point indices of the extreme vertices (on >= 3 faces), sorted."""
        _, tri, face = self._arrays()
        m = self.capacity
        code = np.unique(tri.reshape(-1) * m + np.repeat(face, 3))
        counts = np.bincount(code // m, minlength=self.count)
        return np.flatnonzero(counts >= 3)

    def polyhedron(self) -> Polyhedron:
        """The hull as a :class:`Polyhedron`, facets in face-id order."""
        ids = self.face_ids()
        return Polyhedron.with_volume(
            self.normals[ids],
            self.offsets[ids],
            self.xyz[self.vertex_index()],
            self.volume,
        )

    # -- update ---------------------------------------------------------------

    def add(self, index: int, point: np.ndarray) -> HullChange | None:
        """Add support point ``index`` at ``point`` [m] (beneath-beyond).

        Args:
            index: Index of the point (the next one, ``count``).
            point: Its coordinates [m], shape ``(3,)``.

        Returns:
            The faces removed and changed, or ``None`` when the point is
            within ``tol`` of the hull (not added; nothing changed).

        Raises:
            DegenerateUpdate: The configuration is nearly degenerate (the
                hull is unchanged; rebuild it from scratch).
        """
        if index != self.count:
            raise GeometryError(f"points must be added in order ({index})")
        if index >= self.xyz.shape[0]:
            self._store(index + 1)
        self.xyz[index] = point
        p = tuple(point.tolist())
        self.coords.append(p)  # type: ignore[arg-type]
        self.count = index + 1
        tol = self.tol
        homogeneous = self._homogeneous
        homogeneous[:3] = point
        heights = self.planes[: len(self.face_tris)] @ homogeneous
        seen = np.flatnonzero(heights > tol).tolist()
        if not seen:
            return None
        tri, nbr, tri_face, face_tris = (
            self.tri,
            self.nbr,
            self.tri_face,
            self.face_tris,
        )
        visible = set(seen)
        for _ in range(_MAX_EXPANSIONS + 1):
            inside: set[int] = set()
            for f in visible:
                inside.update(face_tris[f])  # type: ignore[arg-type]
            horizon = [
                (t, e, g)
                for t in inside
                for e, g in enumerate(nbr[t])
                if g not in inside
            ]
            face = [tri_face[g] for _, _, g in horizon]
            lift = heights[face].tolist()
            # A face the point is just above but that cannot take it in
            # (its slab would exceed tol) is seen too.
            stuck = {
                f
                for f, h in zip(face, lift, strict=True)
                if h > 0.0 and h - self.planes[f, 3] - self.lows[f] > tol
            }
            if not stuck:
                break
            visible |= stuck
        else:
            raise DegenerateUpdate("the visible region keeps growing")
        k = len(horizon)
        first = [tri[t][e] for t, e, _ in horizon]
        second = [tri[t][e + 1 if e < 2 else 0] for t, e, _ in horizon]
        # Order the horizon edges into one cycle (the visible region must
        # be a disc).
        start = {vertex: i for i, vertex in enumerate(first)}
        if len(start) != k:
            raise DegenerateUpdate("the visible region is not a disc")
        try:
            nxt = [start[vertex] for vertex in second]
        except KeyError as exn:
            raise DegenerateUpdate("the horizon is not closed") from exn
        i, steps = nxt[0], 1
        while i != 0 and steps <= k:
            i, steps = nxt[i], steps + 1
        if steps != k:
            raise DegenerateUpdate("the horizon is not one cycle")
        prv = [0] * k
        for i, j in enumerate(nxt):
            prv[j] = i
        # New triangles (a, b, p): twice-area normals and unit normals.
        coords = self.coords
        px, py, pz = p
        cross: list[tuple[float, float, float]] = []
        unit: list[tuple[float, float, float]] = []
        for i in range(k):
            ax, ay, az = coords[first[i]]
            bx, by, bz = coords[second[i]]
            ux, uy, uz = bx - ax, by - ay, bz - az
            vx, vy, vz = px - ax, py - ay, pz - az
            cx = uy * vz - uz * vy
            cy = uz * vx - ux * vz
            cz = ux * vy - uy * vx
            norm = math.sqrt(cx * cx + cy * cy + cz * cz)
            if not norm > 0.0:
                raise DegenerateUpdate("a new triangle is degenerate")
            cross.append((cx, cy, cz))
            unit.append((cx / norm, cy / norm, cz / norm))
        join = [abs(h) <= tol for h in lift]

        def dot(n: tuple[float, float, float], v: int) -> float:
            x, y, z = coords[v]
            return n[0] * x + n[1] * y + n[2] * z

        # Consecutive new triangles (i, next) are coplanar when each one's
        # free vertex is within tol of the other's plane.
        lead = [n[0] * px + n[1] * py + n[2] * pz for n in unit]
        coplanar = [False] * k
        for i in range(k):
            j = nxt[i]
            if join[i] or join[j]:
                continue
            ni, nj = unit[i], unit[j]
            coplanar[i] = (
                abs(dot(ni, second[j]) - lead[i]) <= tol
                and abs(dot(nj, first[i]) - lead[j]) <= tol
                and ni[0] * nj[0] + ni[1] * nj[1] + ni[2] * nj[2] > 0.0
            )
        breaks = [i for i in range(k) if not coplanar[prv[i]]]
        if not breaks:
            raise DegenerateUpdate("the new cone is flat")
        run = [-1] * k
        members: list[list[int]] = []
        position = breaks[0]
        for _ in range(k):
            if not join[position]:
                if not coplanar[prv[position]]:
                    members.append([])
                run[position] = len(members) - 1
                members[-1].append(position)
            position = nxt[position]
        # One face per run, its normal from the summed cross products (the
        # area-weighted normal); a run whose vertices leave the slab of
        # width tol is split into its triangles.
        faces: list[tuple[tuple[float, float, float], float, float]] = []
        groups: list[list[int]] = []

        def slab(
            part: list[int], n: tuple[float, float, float]
        ) -> tuple[tuple[float, float, float], float, float]:
            high = low = n[0] * px + n[1] * py + n[2] * pz
            for i in part:
                for v in (first[i], second[i]):
                    h = dot(n, v)
                    high = max(high, h)
                    low = min(low, h)
            return n, high, low

        for group in members:
            if len(group) > 1:
                sx = sum(cross[i][0] for i in group)
                sy = sum(cross[i][1] for i in group)
                sz = sum(cross[i][2] for i in group)
                norm = math.sqrt(sx * sx + sy * sy + sz * sz)
                merged = slab(group, (sx / norm, sy / norm, sz / norm))
                if merged[1] - merged[2] <= tol:
                    faces.append(merged)
                    groups.append(group)
                    continue
            for i in group:
                faces.append(slab([i], unit[i]))
                groups.append([i])
        owner = [-1] * k
        for f, part in enumerate(groups):
            for i in part:
                owner[i] = f
        # Local convexity of the new faces: the far vertex of the old
        # triangle across each horizon edge, and the free vertices of the
        # neighbouring new triangles of other faces, are beneath.
        slot = [nbr[g].index(t) for t, _, g in horizon]
        worst = -math.inf
        for i in range(k):
            f = owner[i]
            if f < 0:
                continue
            n, high, _ = faces[f]
            t, _, g = horizon[i]
            far = tri[g][slot[i] + 2 - 3 * (slot[i] > 0)]
            worst = max(worst, dot(n, far) - high)
            if owner[nxt[i]] != f:
                worst = max(worst, dot(n, second[nxt[i]]) - high)
            if owner[prv[i]] != f:
                worst = max(worst, dot(n, first[prv[i]]) - high)
        if worst > tol:
            raise DegenerateUpdate(
                f"a new face does not support its neighbours (by "
                f"{worst:.3g} m)"
            )
        # -- commit -----------------------------------------------------------
        tri_volume = self.tri_volume
        removed_volume = 0.0
        for f in visible:
            old = face_tris[f]
            assert old is not None
            for t in old:
                removed_volume += tri_volume[t]
                tri_face[t] = -1
            self._tri_free.extend(old)
            face_tris[f] = None
            self.anchor[f] = -1
        removed = sorted(visible)
        self.planes[removed] = _FREE_PLANE
        self.lows[removed] = np.inf
        self._face_free.extend(removed)
        new = [self._new_triangle() for _ in range(k)]
        cx, cy, cz = self.center
        added_volume = 0.0
        for i in range(k):
            t, _, g = horizon[i]
            a, b = first[i], second[i]
            ax, ay, az = coords[a]
            bx, by, bz = coords[b]
            ax, ay, az = ax - cx, ay - cy, az - cz
            bx, by, bz = bx - cx, by - cy, bz - cz
            qx, qy, qz = px - cx, py - cy, pz - cz
            volume = (
                ax * (by * qz - bz * qy)
                - ay * (bx * qz - bz * qx)
                + az * (bx * qy - by * qx)
            ) / 6.0
            slot_new = new[i]
            tri[slot_new] = (a, b, index)
            nbr[slot_new] = [g, new[nxt[i]], new[prv[i]]]
            nbr[g][slot[i]] = slot_new
            tri_volume[slot_new] = volume
            added_volume += volume
        self.volume += added_volume - removed_volume
        ids = [self._new_face() for _ in faces]
        if ids:
            rows: list[float] = []
            for n, high, _ in faces:
                rows.extend((n[0], n[1], n[2], -high))
            self.planes[ids] = np.array(rows).reshape(-1, 4)
            self.lows[ids] = [low for _, _, low in faces]
        anchor = self.anchor
        for f, part in zip(ids, groups, strict=True):
            members_new = [new[i] for i in part]
            face_tris[f] = members_new
            anchor[f] = members_new[0]
            for t in members_new:
                tri_face[t] = f
        grown = []
        joined = set()
        for i in range(k):
            if owner[i] >= 0:
                continue
            g = horizon[i][2]
            f = tri_face[g]
            members_f = face_tris[f]
            assert members_f is not None
            members_f.append(new[i])
            tri_face[new[i]] = f
            joined.add(f)
            height = float(self.planes[f, :3] @ point)
            if height > -self.planes[f, 3]:
                self.planes[f, 3] = -height
                grown.append(f)
            if height < self.lows[f]:
                self.lows[f] = height
        moved = set(grown)
        return HullChange(
            removed=np.array(removed, dtype=np.int64),
            changed=np.array(ids + sorted(moved), dtype=np.int64),
            extended=np.array(sorted(joined - moved), dtype=np.int64),
        )

    # -- checks ---------------------------------------------------------------

    def check(self, tol: float) -> None:
        """Check the whole surface (linear in its size).

        Every triangle is in a face whose slab holds its vertices, the
        neighbour relation is symmetric, the surface is locally convex
        (the far vertex of each neighbour is beneath the face plane) and
        the volume agrees with qhull's.

        Args:
            tol: Allowed error [m].

        Raises:
            GeometryError: On the first failed check.
        """
        alive, tri, face = self._arrays()
        nbr = np.array(self.nbr, dtype=np.int64).reshape(-1, 3)
        tri_face = np.array(self.tri_face, dtype=np.int64)
        points = self.xyz[tri]  # (t, 3, 3)
        normals = self.planes[face, :3]
        offsets = -self.planes[face, 3]
        heights = np.einsum("tvx,tx->tv", points, normals)
        if not (
            (heights <= offsets[:, None] + tol).all()
            and (heights >= self.lows[face, None] - tol).all()
        ):
            raise GeometryError("an inner triangle leaves its face's slab")
        near = nbr[alive]
        if not (tri_face[near] >= 0).all():
            raise GeometryError("an inner triangle has a removed neighbour")
        if not (nbr[near] == alive[:, None, None]).any(axis=2).all():
            raise GeometryError(
                "the inner neighbour relation is not symmetric"
            )
        all_tri = np.array(self.tri, dtype=np.int64).reshape(-1, 3)
        far = self.xyz[all_tri[near]]  # (t, 3, 3, 3)
        excess = (
            np.einsum("tevx,tx->tev", far, normals) - offsets[:, None, None]
        )
        if excess.max() > tol:
            raise GeometryError(
                f"the inner hull is not convex (by {excess.max():.3g} m)"
            )
        center = np.array(self.center)
        truth = float(ConvexHull(self.xyz[: self.count] - center).volume)
        allowed = 1e-9 * truth + tol * 6.0 * truth ** (2.0 / 3.0)
        if not abs(truth - self.volume) <= allowed:
            raise GeometryError(
                f"inner volume {self.volume:.12g} m^3, qhull {truth:.12g} m^3"
            )


class PlanarHull:
    """Convex hull in 2D, rebuilt from scratch at each point.

    Same interface as :class:`IncrementalHull` (faces are edges); every
    update removes all faces and creates new ones.

    Args:
        points: Points [m], shape ``(n, 2)``.
        tol: Collinearity tolerance [m].
    """

    def __init__(self, points: np.ndarray, tol: float) -> None:
        self.tol = float(tol)
        self.count = points.shape[0]
        self.xyz = points.copy()
        self._build()

    @classmethod
    def from_points(cls, points: np.ndarray, tol: float) -> PlanarHull:
        """Hull of ``points`` (see the class)."""
        return cls(points, tol)

    def _build(self) -> None:
        poly = polyhedron_from_vertices(self.xyz[: self.count], tol=self.tol)
        self._poly = poly
        self.planes = np.column_stack([poly.A, -poly.b])
        self.volume = poly.volume

    @property
    def capacity(self) -> int:
        """Number of face slots (ids are below it)."""
        return int(self.planes.shape[0])

    @property
    def face_end(self) -> int:
        """One past the last used face slot."""
        return self.capacity

    @property
    def normals(self) -> np.ndarray:
        """Unit outward normal of each edge, ``(capacity, 2)``."""
        return self.planes[:, :2]

    @property
    def offsets(self) -> np.ndarray:
        """Offset [m] of each edge."""
        return -self.planes[:, 2]

    def face_ids(self) -> np.ndarray:
        """Ids of the faces, ascending."""
        return np.arange(self.capacity)

    def anchors(self, faces: np.ndarray) -> np.ndarray:
        """A point of each face's line [m], on the hull."""
        poly = self._poly
        incidence = (
            np.abs(poly.vertices @ poly.A[faces].T - poly.b[faces]) <= self.tol
        )
        first = np.argmax(incidence, axis=0)
        return self._poly.vertices[first]

    def polyhedron(self) -> Polyhedron:
        """The hull, facets in face-id order."""
        return self._poly

    def add(self, index: int, point: np.ndarray) -> HullChange | None:
        """Add a point; every face is replaced (see the class)."""
        self.xyz = np.vstack([self.xyz[: self.count], point])
        self.count = index + 1
        if self._poly.contains(point, tol=self.tol)[0]:
            return None
        removed = self.face_ids()
        self._build()
        return HullChange(removed=removed, changed=self.face_ids())

    def check(self, tol: float) -> None:
        """Nothing to check: rebuilt by qhull at every point."""
