"""Point contacts: position, inward unit normal and Coulomb friction."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_point, as_positive, as_vector, frozen
from .exceptions import InvalidInputError

#: Normals shorter than this are rejected as zero normals [-].
ZERO_NORMAL_TOL = 1e-9

#: Largest supported coordinate :math:`|x_j|` of a contact point, a CoM
#: ball centre or a CoM [m]. The SOCPs are solved relative to the
#: contacts' centre (:mod:`robust_region.equilibrium`), so a stance 1e6 m
#: from the origin solves as well as one at the origin; beyond, the
#: positions' own rounding (1e-10 m at 1e6 m) approaches the solver's
#: tolerances, and values like 1e300 are data errors.
MAX_COORDINATE = 1e6

#: Largest supported friction coefficient [-]: a cone of half-angle
#: 89.99994 degrees; larger values only degrade the SOCP's conditioning.
MAX_FRICTION = 1e6


def frame_from_normal(normal: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix whose third column is the unit vector of ``normal``.

    Args:
        normal: Non-zero vector, shape (3,).

    Returns:
        ``[t1 t2 n]``, shape (3, 3): a right-handed orthonormal basis with
        :math:`n = normal / \\|normal\\|` (the first two columns span the
        tangent plane).
    """
    return frames_from_normals(np.asarray(normal, dtype=float)[None, :])[0]


def frames_from_normals(normals: npt.ArrayLike) -> np.ndarray:
    """Vectorized :func:`frame_from_normal` over (N, 3) normals.

    Args:
        normals: Non-zero vectors, shape (N, 3).

    Returns:
        The frames ``[t1 t2 n]``, shape (N, 3, 3).
    """
    n = np.asarray(normals, dtype=float)
    n = n / np.linalg.norm(n, axis=1)[:, None]
    helper = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = cross_rows(helper, n)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return np.stack([t1, cross_rows(n, t1), n], axis=2)


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (N, 3) arrays.

    The same arithmetic as ``np.cross`` (bitwise equal results) without
    its axis handling, which costs ~20 us per call on small arrays.
    """
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


@dataclass(frozen=True)
class Contact:
    """A frictional point contact between the robot and its environment.

    The contact force :math:`f` applied by the environment on the robot must
    stay in the circular friction cone

    .. math::

        \\| (I - n n^T) f \\| \\le \\mu \\, n^T f.

    Attributes:
        position: Contact point in the world frame [m], shape (3,), with
            :math:`|x_j| \\le` :data:`MAX_COORDINATE`.
        normal: Unit normal pointing from the environment into the robot
            [-], shape (3,). Non-unit normals are normalized on
            construction; zero normals are rejected.
        friction: Coulomb friction coefficient
            :math:`0 < \\mu \\le` :data:`MAX_FRICTION` [-].
        name: Optional label (e.g. ``"left_foot_0"``).
    """

    position: np.ndarray
    normal: np.ndarray
    friction: float
    name: str = field(default="")

    def __init__(
        self,
        position: npt.ArrayLike,
        normal: npt.ArrayLike,
        friction: float,
        name: str = "",
        *,
        field_prefix: str = "contact",
    ) -> None:
        """Validate and store a contact.

        Args:
            position: Contact point [m].
            normal: Normal from the environment into the robot (any
                non-zero length; it is normalized).
            friction: Friction coefficient, in (0, :data:`MAX_FRICTION`].
            name: Optional label.
            field_prefix: Prefix of field names in error messages, e.g.
                ``"contacts[2]"``.

        Raises:
            InvalidInputError: Non-finite or wrongly shaped vectors, a
                coordinate beyond :data:`MAX_COORDINATE`, a zero normal,
                or a friction coefficient <= 0 or above
                :data:`MAX_FRICTION`.
        """
        position_ = as_point(
            f"{field_prefix}.position", position, MAX_COORDINATE
        )
        normal_ = np.array(as_vector(f"{field_prefix}.normal", normal, 3))
        # Scaled first so that the norm of (1e300, 1e300, 0) is finite.
        largest = float(np.max(np.abs(normal_)))
        unit = normal_ / largest if largest > 0.0 else normal_
        norm = largest * float(np.linalg.norm(unit))
        if not norm >= ZERO_NORMAL_TOL:
            raise InvalidInputError(
                f"{field_prefix}.normal", normal_, "zero normal"
            )
        friction_ = as_positive(f"{field_prefix}.friction", friction)
        if friction_ > MAX_FRICTION:
            raise InvalidInputError(
                f"{field_prefix}.friction",
                friction,
                f"must be at most {MAX_FRICTION:g} (the supported range)",
            )
        if not isinstance(name, str):
            raise InvalidInputError(
                f"{field_prefix}.name", name, "expected a string"
            )
        object.__setattr__(self, "position", position_)
        object.__setattr__(
            self, "normal", frozen(unit / float(np.linalg.norm(unit)))
        )
        object.__setattr__(self, "friction", friction_)
        object.__setattr__(self, "name", name)

    def tangent_basis(self) -> np.ndarray:
        """Two unit tangent vectors orthogonal to the normal.

        Returns:
            Array of shape (3, 2) whose columns :math:`t_1, t_2` complete
            the normal into a right-handed orthonormal basis
            :math:`(t_1, t_2, n)`, so that
            :math:`\\|(I - n n^T) f\\| = \\|[t_1\\, t_2]^T f\\|`.
        """
        return frame_from_normal(self.normal)[:, :2]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of this contact (stance file format)."""
        out: dict[str, Any] = {
            "position": self.position.tolist(),
            "normal": self.normal.tolist(),
            "friction": self.friction,
        }
        if self.name:
            out["name"] = self.name
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Contact):
            return NotImplemented
        return (
            np.array_equal(self.position, other.position)
            and np.array_equal(self.normal, other.normal)
            and self.friction == other.friction
            and self.name == other.name
        )

    def __hash__(self) -> int:
        return hash(
            (
                self.position.tobytes(),
                self.normal.tobytes(),
                self.friction,
                self.name,
            )
        )
