"""Sets G of gravito-inertial accelerations (paper sections III-C, VI).

A robust region is robust to every acceleration of a convex set G given by
its vertices :math:`g_k` [m/s^2]. Each :math:`g_k` is an *absolute*
gravito-inertial vector: it replaces gravity in the equilibrium (eq. 2),
so the static case is :math:`G = \\{g\\}`.

Sets built around a nominal gravity :math:`g` keep it as ``center`` and
their unit-scale offsets as ``directions`` :math:`d_k`, with
:math:`g_k = g + s\\, d_k` for the set's ``scale`` :math:`s`; this is the
form the robustness margin and the morphing use.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.spatial

from ._validation import as_matrix, as_positive, as_vector, frozen
from .exceptions import InvalidInputError, ProblemTooLargeError

#: The one default gravity of the project [m/s^2] (the paper's value);
#: constructors and the posture generator use it when none is given.
STANDARD_GRAVITY = np.array([0.0, 0.0, -9.81])
STANDARD_GRAVITY.setflags(write=False)

#: :math:`|g_{kz}|` below this makes a prism axis undefined [m/s^2].
VERTICAL_TOL = 1e-9

#: Largest number of vertices :math:`g_k` of a set G. Each vertex adds a
#: force set of 3n variables to every SOCP of the stacked formulation
#: (eq. 19): with the paper's 3 contacts, 1,000 vertices are 9,000
#: variables, about 0.2 s per SOCP and minutes per region (see
#: :data:`robust_region.socp.MAX_FORCE_VARIABLES`). The inscribed
#: polytope of a ball reaches 80 % of its radius with 12 or 18 vertices,
#: 93 % with 50 and 96 % with 100.
MAX_ACCELERATIONS = 1000


def _check_count(field: str, count: int) -> None:
    """Refuse more than :data:`MAX_ACCELERATIONS` vertices.

    Raises:
        ProblemTooLargeError: ``count > MAX_ACCELERATIONS``.
    """
    if count > MAX_ACCELERATIONS:
        raise ProblemTooLargeError(
            field,
            count,
            MAX_ACCELERATIONS,
            f"{count} accelerations, more than the supported "
            f"{MAX_ACCELERATIONS}: every vertex of G adds a force set to "
            "each SOCP; approximate the set with fewer vertices (a ball "
            "with 18-100, circumscribed=True for a conservative region)",
        )


@dataclass(frozen=True)
class AccelerationSet:
    """Vertices :math:`g_k` of a polytope of gravito-inertial vectors.

    Attributes:
        accelerations: Absolute vectors :math:`g_k`, shape (K, 3) [m/s^2].
        center: Nominal gravity :math:`g` the set was built around
            [m/s^2], or None for an explicit list.
        scale: Scale :math:`s` such that :math:`g_k = g + s d_k` [m/s^2]
            (``gm`` for lozenges and squares, ``r`` for balls).
        kind: ``"lozenge"``, ``"square"``, ``"ball"`` or ``"explicit"``.
    """

    accelerations: np.ndarray
    center: np.ndarray | None = None
    scale: float = 1.0
    kind: str = "explicit"

    def __init__(
        self,
        accelerations: npt.ArrayLike,
        *,
        center: npt.ArrayLike | None = None,
        scale: float = 1.0,
        kind: str = "explicit",
    ) -> None:
        """Validate and store the vertices.

        Raises:
            InvalidInputError: Empty, wrongly shaped or non-finite input.
            ProblemTooLargeError: More than :data:`MAX_ACCELERATIONS`
                vertices.
        """
        vertices = as_matrix("accelerations", accelerations, 3)
        _check_count("accelerations", len(vertices))
        object.__setattr__(self, "accelerations", vertices)
        object.__setattr__(
            self,
            "center",
            None if center is None else as_vector("center", center, 3),
        )
        if not np.isfinite(scale) or scale < 0:
            raise InvalidInputError("scale", scale, "must be finite and >= 0")
        object.__setattr__(self, "scale", float(scale))
        object.__setattr__(self, "kind", str(kind))

    def __len__(self) -> int:
        return int(self.accelerations.shape[0])

    @property
    def directions(self) -> np.ndarray:
        """Unit-scale offsets :math:`d_k = (g_k - g) / s`, shape (K, 3).

        Raises:
            InvalidInputError: The set has no centre or a zero scale.
        """
        if self.center is None or self.scale <= 0:
            raise InvalidInputError(
                "center", self.center, "the set has no centre and scale"
            )
        return frozen((self.accelerations - self.center) / self.scale)

    def scaled(self, scale: float) -> AccelerationSet:
        """The same shape at another scale: :math:`g + s' d_k`.

        Args:
            scale: New scale :math:`s' \\ge 0` [m/s^2].
        """
        if self.center is None:
            raise InvalidInputError(
                "center", None, "an explicit set cannot be rescaled"
            )
        if not np.isfinite(scale) or scale < 0:
            raise InvalidInputError("scale", scale, "must be finite and >= 0")
        if self.scale == 0:
            raise InvalidInputError(
                "scale", 0.0, "a zero-scale set has no shape"
            )
        return AccelerationSet(
            self.center + scale * self.directions,
            center=self.center,
            scale=scale,
            kind=self.kind,
        )

    def prism_axes(self) -> np.ndarray:
        """Prism axes :math:`\\rho_k = g_k / g_{kz}` of eq. (30), (K, 3).

        Raises:
            InvalidInputError: Some :math:`g_k` is horizontal
                (:math:`|g_{kz}| \\le` ``VERTICAL_TOL``).
        """
        gz = self.accelerations[:, 2]
        bad = np.flatnonzero(np.abs(gz) <= VERTICAL_TOL)
        if bad.size:
            raise InvalidInputError(
                f"accelerations[{int(bad[0])}]",
                self.accelerations[bad[0]],
                "the prism method needs a non-zero vertical component in "
                "every acceleration",
            )
        return frozen(self.accelerations / gz[:, None])


def _center(gravity: npt.ArrayLike | None) -> np.ndarray:
    if gravity is None:
        return STANDARD_GRAVITY.copy()
    return np.array(as_vector("gravity", gravity, 3))


def explicit(
    vectors: npt.ArrayLike | Sequence[Sequence[float]],
) -> AccelerationSet:
    """An explicit list of absolute vectors :math:`g_k` [m/s^2]."""
    return AccelerationSet(vectors)


def static(gravity: npt.ArrayLike) -> AccelerationSet:
    """The static set :math:`G = \\{g\\}`."""
    g = as_vector("gravity", gravity, 3)
    return AccelerationSet(g[None, :], center=g, scale=0.0, kind="static")


def lozenge(
    gm: float, gravity: npt.ArrayLike | None = None
) -> AccelerationSet:
    """Lozenge: :math:`g + (\\pm g_m, 0, 0)`, :math:`g + (0, \\pm g_m, 0)`.

    The 4-vertex convention of the paper's authors' code (section VI).

    Args:
        gm: Lateral amplitude :math:`g_m > 0` [m/s^2].
        gravity: Nominal gravity; defaults to ``STANDARD_GRAVITY``.
    """
    scale = as_positive("gm", gm)
    g = _center(gravity)
    d = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    return AccelerationSet(
        g + scale * d, center=g, scale=scale, kind="lozenge"
    )


def square(gm: float, gravity: npt.ArrayLike | None = None) -> AccelerationSet:
    """Square: :math:`g + (\\pm g_m, \\pm g_m, 0)` (the text's :math:`g_i`).

    Args:
        gm: Lateral amplitude :math:`g_m > 0` [m/s^2].
        gravity: Nominal gravity; defaults to ``STANDARD_GRAVITY``.
    """
    scale = as_positive("gm", gm)
    g = _center(gravity)
    d = np.array([[1.0, 1, 0], [-1.0, 1, 0], [-1.0, -1, 0], [1.0, -1, 0]])
    return AccelerationSet(g + scale * d, center=g, scale=scale, kind="square")


def sphere_points(k: int) -> np.ndarray:
    """``k`` well-spread unit vectors (k >= 4).

    Regular polyhedra where they exist (tetrahedron for 4, octahedron for
    6, icosahedron for 12), a Fibonacci lattice otherwise; every set spans
    3D, so its hull is a polytope containing the origin in its interior.
    """
    if k == 4:
        pts = np.array(
            [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float
        )
    elif k == 6:
        pts = np.vstack([np.eye(3), -np.eye(3)])
    elif k == 12:
        phi = (1 + 5**0.5) / 2
        base = [[0, 1, phi], [0, -1, phi], [0, 1, -phi], [0, -1, -phi]]
        pts = np.array(
            [np.roll(v, s) for s in range(3) for v in base], dtype=float
        )
    else:
        i = np.arange(k) + 0.5
        z = 1 - 2 * i / k
        theta = np.pi * (1 + 5**0.5) * i
        rho = np.sqrt(1 - z**2)
        pts = np.column_stack([rho * np.cos(theta), rho * np.sin(theta), z])
    return pts / np.linalg.norm(pts, axis=1)[:, None]


def ball(
    r: float,
    k: int = 8,
    gravity: npt.ArrayLike | None = None,
    *,
    circumscribed: bool = False,
) -> AccelerationSet:
    """A polytope approximating the ball :math:`\\|g_k - g\\| \\le r`.

    By default the ``k`` vertices lie **on** the sphere: the polytope is
    inscribed in the ball, so a region robust to it is robust to the
    polytope only and is *optimistic* for the ball (it may contain CoMs
    that some acceleration of the ball would topple). With
    ``circumscribed=True`` the vertices are pushed out until the polytope
    contains the ball (its inscribed sphere has radius r), which makes the
    region *conservative* for the ball.

    Args:
        r: Ball radius :math:`r > 0` [m/s^2].
        k: Number of vertices, 4 ... :data:`MAX_ACCELERATIONS` (the
            paper uses 4 ... 18).
        gravity: Ball centre; defaults to ``STANDARD_GRAVITY``.
        circumscribed: Contain the ball instead of being inscribed in it.

    Raises:
        InvalidInputError: ``r <= 0`` or ``k`` not an integer >= 4.
        ProblemTooLargeError: ``k > MAX_ACCELERATIONS``, before any work
            (the hull of a huge point set is itself slow).
    """
    radius = as_positive("r", r)
    integral = isinstance(k, (int, np.integer)) or (
        isinstance(k, float) and k.is_integer()
    )
    if isinstance(k, bool) or not integral or k < 4:
        raise InvalidInputError("k", k, "a ball needs an integer k >= 4")
    _check_count("k", int(k))
    g = _center(gravity)
    d = sphere_points(int(k))
    if circumscribed:
        hull = scipy.spatial.ConvexHull(d)
        inradius = float(np.min(-hull.equations[:, 3]))
        d = d / inradius
    return AccelerationSet(g + radius * d, center=g, scale=radius, kind="ball")
