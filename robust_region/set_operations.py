"""Set operations on polytopes and the normalised symmetric difference.

* :func:`intersection`: :math:`P_1 \\cap P_2` by vertex enumeration of the
  stacked H-representations;
* :func:`symmetric_difference`: eq. (31) of the paper, the measure used to
  compare regions (e.g. the prisms of section V-B with Algorithm 1);
* :func:`volume`: :math:`V(P)`.
"""

from __future__ import annotations

import logging

import numpy as np

from .conversions import chebyshev_center, polyhedron_from_halfspaces
from .exceptions import EmptyRegionError, GeometryError, InvalidInputError
from .polytope import DEFAULT_TOL, HALFSPACE_TOL, Polyhedron

__all__ = [
    "intersection",
    "merge_coincident",
    "symmetric_difference",
    "volume",
]

logger = logging.getLogger(__name__)


def volume(P: Polyhedron) -> float:
    """Volume of a polytope [m^3] (area [m^2] in 2D)."""
    return P.volume


def intersection(
    P1: Polyhedron, P2: Polyhedron, *, tol: float = HALFSPACE_TOL
) -> Polyhedron:
    """Intersection :math:`P_1 \\cap P_2` of two polytopes.

    Args:
        P1: First polytope.
        P2: Second polytope, same dimension.
        tol: Incidence tolerance [m].

    Returns:
        The intersection.

    Raises:
        InvalidInputError: If the dimensions differ.
        EmptyRegionError: If the intersection has no interior.
    """
    if P1.dimension != P2.dimension:
        raise InvalidInputError(
            "P2", P2.dimension, f"dimension must be {P1.dimension}"
        )
    return polyhedron_from_halfspaces(
        np.vstack([P1.A, P2.A]), np.concatenate([P1.b, P2.b]), tol=tol
    )


def symmetric_difference(
    P1: Polyhedron,
    P2: Polyhedron,
    *,
    tol: float = HALFSPACE_TOL,
    interior_tol: float = DEFAULT_TOL,
) -> float:
    """Normalised symmetric difference, eq. (31) of the paper.

    .. math::

        \\delta(P_1, P_2) = \\frac{V(P_1) + V(P_2) - 2 V(P_1 \\cap P_2)}
                                  {V(P_1) + V(P_2)} \\in [0, 1]

    Args:
        P1: First polytope.
        P2: Second polytope, same dimension.
        tol: Incidence tolerance [m].
        interior_tol: Chebyshev radius [m] of the intersection at or below
            which it has no interior (then :math:`\\delta = 1`).

    Returns:
        0 for identical polytopes, 1 for an intersection without interior.

    Raises:
        InvalidInputError: If the dimensions differ.
        GeometryError: If the intersection cannot be computed reliably
            (never reported as an empty intersection).
    """
    if P1.dimension != P2.dimension:
        raise InvalidInputError(
            "P2", P2.dimension, f"dimension must be {P1.dimension}"
        )
    total = P1.volume + P2.volume
    A = np.vstack([P1.A, P2.A])
    b = np.concatenate([P1.b, P2.b])
    try:
        center, radius = chebyshev_center(A, b)
    except EmptyRegionError:  # the LP is infeasible: disjoint polytopes
        return 1.0
    if radius <= interior_tol:
        return 1.0
    try:
        common = polyhedron_from_halfspaces(
            A, b, interior_point=center, tol=tol
        ).volume
    except GeometryError as exn:
        # Two approximations of the same curved boundary stack nearly
        # coincident planes, on which both H->V routes can drop vertices:
        # keep the tighter of each such pair and retry once, looser.
        logger.info("intersection failed (%s); merging coincident planes", exn)
        A_kept, b_kept = merge_coincident(A, b, COINCIDENT_TOL)
        common = polyhedron_from_halfspaces(
            A_kept, b_kept, interior_point=center, tol=10.0 * tol
        ).volume
    return float(np.clip((total - 2.0 * common) / total, 0.0, 1.0))


#: Planes closer than this in unit normal [-] and offset [m] count as one
#: in :func:`merge_coincident`.
COINCIDENT_TOL = 1e-6


def merge_coincident(
    A: np.ndarray, b: np.ndarray, tol: float = COINCIDENT_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """Keep one of each group of nearly coincident half-spaces.

    Rows are normalised; two rows whose unit normals and offsets both
    differ by at most ``tol`` are one plane, and the tighter (smaller
    offset) is kept, so the set can only shrink by about ``tol`` [m].

    Args:
        A: Normals, shape (m, d).
        b: Offsets, shape (m,) [m].
        tol: Closeness of two planes [-] and [m].

    Returns:
        ``(A, b)`` without the merged rows, normalised.
    """
    norms = np.linalg.norm(A, axis=1)
    normals, offsets = A / norms[:, None], b / norms
    order = np.argsort(offsets)
    keep: list[int] = []
    for i in order:  # tightest first
        if keep:
            kept = np.asarray(keep)
            close = (np.abs(normals[kept] - normals[i]).max(axis=1) <= tol) & (
                np.abs(offsets[kept] - offsets[i]) <= tol
            )
            if close.any():
                continue
        keep.append(int(i))
    index = np.sort(np.asarray(keep))
    return normals[index], offsets[index]
