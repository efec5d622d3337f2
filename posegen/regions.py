r"""CoM regions and robustness margins for posture generation.

Thin adapters over :mod:`robust_region`:

- :func:`static_com_region`: the static stability polygon, as a vertical
  prism :math:`H c \le b` on the 3D CoM (the polygon rows padded with a
  zero z column);
- :func:`robust_com_region`: the inner approximation of the robust
  polyhedron :math:`P` of a set :math:`G`. It calls
  ``robust_region.region.robust_polyhedron`` when that exists, and
  otherwise runs the same recursive projection
  (:class:`robust_region.projection3d.RecursiveProjection3D` over the
  robust support SOCP) itself;
- :func:`robustness_margin`: the largest scale :math:`s` of
  :math:`G = g + s d_k` at which a CoM is robust, through
  ``robust_region.margin.robustness_margin`` when it exists, else by
  bisection on :func:`robust_region.feasibility.is_in_equilibrium`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robust_region.accelerations import AccelerationSet
from robust_region.feasibility import is_in_equilibrium
from robust_region.region import Region, static_polygon
from robust_region.stance import Stance

logger = logging.getLogger(__name__)

#: Default relative gap of the static polygon [-].
STATIC_TOL: float = 1e-3

#: Default relative volume gap of the robust polyhedron [-].
ROBUST_TOL: float = 1e-2

#: Largest scale searched by the margin bisection [m/s^2].
MARGIN_MAX: float = 50.0

#: Resolution of the margin bisection [m/s^2].
MARGIN_RESOLUTION: float = 1e-3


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


def _fallback_robust_polyhedron(
    stance: Stance, accelerations: np.ndarray, tol: float
) -> Region:
    """Recursive 3D projection of the robust region (eq. 19), locally.

    Used only until ``robust_region.region.robust_polyhedron`` exists.

    Args:
        stance: The stance.
        accelerations: Vertices (K, 3) of G [m/s^2].
        tol: Relative volume gap [-].

    Returns:
        A 3D :class:`Region` with inner and outer polyhedra.
    """
    from robust_region.projection3d import RecursiveProjection3D
    from robust_region.socp import build_support_problem
    from robust_region.solver import SupportOracle

    start = time.perf_counter()
    problem = build_support_problem(stance, accelerations)
    oracle = SupportOracle(problem)
    engine = RecursiveProjection3D(oracle)
    engine.run(tol=tol)
    elapsed = time.perf_counter() - start
    return Region(
        dimension=3,
        method="recursive",
        inner=engine.inner,
        outer=engine.outer,
        iterations=engine.iterations,
        solver_calls=oracle.calls,
        time_s=elapsed,
        timings={"socp": oracle.time, "geometry": elapsed - oracle.time},
        accelerations=np.asarray(accelerations, dtype=float),
    )


def robust_com_region(
    stance: Stance, accelerations: AccelerationSet, *, tol: float = ROBUST_TOL
) -> ComRegion:
    """Inner approximation of the robust polyhedron :math:`P` of ``G``.

    Args:
        stance: Contacts, mass and gravity.
        accelerations: The set G (its vertices :math:`g_k`).
        tol: Relative volume gap of the recursive projection [-].

    Returns:
        The polyhedron ``H c <= b`` (conservative).
    """
    vertices = np.asarray(accelerations.accelerations, dtype=float)
    try:
        from robust_region.region import (  # type: ignore[attr-defined]
            robust_polyhedron,
        )
    except ImportError:
        logger.debug("robust_polyhedron not available: local projection")
        region = _fallback_robust_polyhedron(stance, vertices, tol)
    else:
        region = robust_polyhedron(stance, accelerations, tol=tol)
    inner = region.inner
    H, b = _normalized(
        np.asarray(inner.A, dtype=float), np.asarray(inner.b, dtype=float)
    )
    return ComRegion(H=H, b=b, region=region, kind="robust")


def robustness_margin(
    stance: Stance,
    com: npt.ArrayLike,
    shape: AccelerationSet,
    *,
    max_scale: float = MARGIN_MAX,
    resolution: float = MARGIN_RESOLUTION,
    **solver_options: Any,
) -> float:
    r"""Largest :math:`s` such that ``com`` is robust to :math:`g + s d_k`.

    Args:
        stance: Contacts, mass and gravity.
        com: CoM position (3,) [m].
        shape: An acceleration set whose ``center`` and ``directions()``
            give :math:`g` and :math:`d_k`.
        max_scale: Upper end of the search [m/s^2].
        resolution: Bisection resolution [m/s^2].
        **solver_options: Clarabel settings.

    Returns:
        The margin in [m/s^2]; ``-inf`` if ``com`` is not even in static
        equilibrium, ``max_scale`` if robust up to it.
    """
    c = np.asarray(com, dtype=float).reshape(3)
    try:
        from robust_region.margin import (  # type: ignore[import-not-found]
            robustness_margin as _margin,
        )
    except ImportError:
        _margin = None
    if _margin is not None:
        return float(_margin(stance, c, shape))
    if not is_in_equilibrium(stance, c, **solver_options):
        return -np.inf
    center = (
        np.asarray(stance.gravity) if shape.center is None else shape.center
    )
    directions = (np.asarray(shape.accelerations) - center) / shape.scale

    def robust(scale: float) -> bool:
        vectors = center + scale * directions
        return is_in_equilibrium(stance, c, vectors, **solver_options)

    low, high = 0.0, min(1.0, max_scale)
    while robust(high):
        low = high
        if high >= max_scale:
            return float(max_scale)
        high = min(2.0 * high, max_scale)
    while high - low > resolution:
        middle = 0.5 * (low + high)
        if robust(middle):
            low = middle
        else:
            high = middle
    return float(low)
