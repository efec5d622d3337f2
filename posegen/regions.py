r"""CoM regions and robustness margins for posture generation.

Thin adapters over :mod:`robust_region`:

- :func:`static_com_region`: the static stability polygon, as a vertical
  prism :math:`H c \le b` on the 3D CoM (the polygon rows padded with a
  zero z column);
- :func:`robust_com_region`: the inner approximation of the robust
  polyhedron :math:`P` of a set :math:`G`
  (:func:`robust_region.region.robust_polyhedron`);
- :func:`robustness_margin`: the largest scale :math:`s` of
  :math:`G = g + s d_k` at which a CoM is robust
  (:func:`robust_region.margin.robustness_margin`, one SOCP).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robust_region.accelerations import AccelerationSet
from robust_region.margin import robustness_margin as _margin
from robust_region.region import Region, robust_polyhedron, static_polygon
from robust_region.stance import Stance

logger = logging.getLogger(__name__)

#: Default relative gap of the static polygon [-].
STATIC_TOL: float = 1e-3

#: Default relative volume gap of the robust polyhedron [-].
ROBUST_TOL: float = 1e-2


@dataclass(frozen=True)
class ComRegion:
    r"""Linear CoM constraint :math:`H c \le b` and where it comes from.

    Attributes:
        H: Unit-norm rows (m, 3) acting on the CoM [-].
        b: Offsets (m,) [m].
        region: The :class:`robust_region.region.Region` it was taken from
            (2D for the static prism, 3D for the robust polyhedron).
        kind: ``"static"`` or ``"robust"``.
    """

    H: np.ndarray
    b: np.ndarray
    region: Region
    kind: str

    def signed_distance(self, com: npt.ArrayLike) -> float:
        r"""Signed distance proxy to the boundary, :math:`\min_j b_j - H_j c`.

        With unit rows this is the exact distance to the boundary for a
        point inside (positive inside, in [m]); outside it is minus the
        largest violation.

        Args:
            com: CoM position (3,) [m].

        Returns:
            The distance in [m].
        """
        c = np.asarray(com, dtype=float).reshape(3)
        return float(np.min(self.b - self.H @ c))


def _normalized(H: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each row of :math:`H c \\le b` to a unit normal."""
    norms = np.linalg.norm(H, axis=1)
    keep = norms > 1e-12
    H, b, norms = H[keep], b[keep], norms[keep]
    H = H / norms[:, None]
    b = b / norms
    H.setflags(write=False)
    b.setflags(write=False)
    return H, b


def static_com_region(stance: Stance, *, tol: float = STATIC_TOL) -> ComRegion:
    """The static stability polygon as a vertical prism on the CoM.

    Args:
        stance: Contacts, mass and gravity (vertical gravity assumed).
        tol: Relative area gap of the recursive projection [-].

    Returns:
        The prism ``H = [A | 0]``, ``b``.
    """
    region = static_polygon(stance, tol=tol)
    A = np.asarray(region.inner.A, dtype=float)
    H = np.hstack([A, np.zeros((A.shape[0], 1))])
    H, b = _normalized(H, np.asarray(region.inner.b, dtype=float))
    return ComRegion(H=H, b=b, region=region, kind="static")


def robust_com_region(
    stance: Stance,
    accelerations: AccelerationSet,
    *,
    tol: float = ROBUST_TOL,
    directions: npt.ArrayLike | None = None,
) -> ComRegion:
    """Inner approximation of the robust polyhedron :math:`P` of ``G``.

    Args:
        stance: Contacts, mass and gravity.
        accelerations: The set G (its vertices :math:`g_k`).
        tol: Relative volume gap of the recursive projection [-].
        directions: Start directions of the projection (the
            ``directions`` of the region of nearby contacts), or None for
            the axes (see :func:`robust_region.region.robust_polyhedron`).

    Returns:
        The polyhedron ``H c <= b`` (conservative).
    """
    region = robust_polyhedron(
        stance, accelerations, tol=tol, directions=directions
    )
    inner = region.inner
    H, b = _normalized(
        np.asarray(inner.A, dtype=float), np.asarray(inner.b, dtype=float)
    )
    return ComRegion(H=H, b=b, region=region, kind="robust")


def robustness_margin(
    stance: Stance,
    com: npt.ArrayLike,
    shape: AccelerationSet,
    **solver_options: Any,
) -> float:
    r"""Largest :math:`s` such that ``com`` is robust to :math:`g + s d_k`.

    Args:
        stance: Contacts, mass and gravity.
        com: CoM position (3,) [m].
        shape: An acceleration set whose ``center`` and ``directions``
            give :math:`g` and :math:`d_k`.
        **solver_options: Clarabel settings.

    Returns:
        The margin in [m/s^2]; ``-inf`` if ``com`` is not even in static
        equilibrium (see :mod:`robust_region.margin`).
    """
    c = np.asarray(com, dtype=float).reshape(3)
    return float(_margin(stance, c, shape, **solver_options))
