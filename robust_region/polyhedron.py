"""Bounded convex polytopes with both representations (H and V).

The public face of the polytope code, one paper concept per module:

* :mod:`robust_region.polytope`: the :class:`Polyhedron` value
  (:math:`P = \\{x \\mid Ax \\le b\\} = \\operatorname{conv}\\{v_i\\}`, unit
  rows, frozen arrays), membership and facets;
* :mod:`robust_region.conversions`: V <-> H conversions with qhull
  (:func:`polyhedron_from_vertices`, :func:`polyhedron_from_halfspaces`),
  the merging of coplanar hull triangles, and :func:`chebyshev_center`;
* :mod:`robust_region.cdd_backend`: the cddlib (pycddlib 3) fallback and
  matrix helpers;
* :mod:`robust_region.set_operations`: :func:`intersection`,
  :func:`volume` and the normalised symmetric difference of eq. (31)
  (:func:`symmetric_difference`).

Every name is re-exported here, where the rest of the package and its
users import them from.
"""

from __future__ import annotations

from .cdd_backend import (
    from_cdd_inequalities,
    remove_redundancy,
    to_cdd_generators,
    to_cdd_inequalities,
)
from .conversions import (
    chebyshev_center,
    polyhedron_from_halfspaces,
    polyhedron_from_vertices,
)
from .polytope import DEFAULT_TOL, HALFSPACE_TOL, Polyhedron
from .set_operations import intersection, symmetric_difference, volume

__all__ = [
    "DEFAULT_TOL",
    "HALFSPACE_TOL",
    "Polyhedron",
    "chebyshev_center",
    "from_cdd_inequalities",
    "intersection",
    "polyhedron_from_halfspaces",
    "polyhedron_from_vertices",
    "remove_redundancy",
    "symmetric_difference",
    "to_cdd_generators",
    "to_cdd_inequalities",
    "volume",
]
