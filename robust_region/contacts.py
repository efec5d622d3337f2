"""Point contacts: position, inward unit normal and Coulomb friction."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_positive, as_vector, frozen
from .exceptions import InvalidInputError

#: Normals shorter than this are rejected as zero normals [-].
ZERO_NORMAL_TOL = 1e-9


def frame_from_normal(normal: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix whose third column is the unit vector of ``normal``.

    Args:
        normal: Non-zero vector, shape (3,).

    Returns:
        ``[t1 t2 n]``, shape (3, 3): a right-handed orthonormal basis with
        :math:`n = normal / \\|normal\\|` (the first two columns span the
        tangent plane).
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = np.cross(helper, n)
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, np.cross(n, t1), n])


@dataclass(frozen=True)
class Contact:
    """A frictional point contact between the robot and its environment.

    The contact force :math:`f` applied by the environment on the robot must
    stay in the circular friction cone

    .. math::

        \\| (I - n n^T) f \\| \\le \\mu \\, n^T f.

    Attributes:
        position: Contact point in the world frame [m], shape (3,).
        normal: Unit normal pointing from the environment into the robot
            [-], shape (3,). Non-unit normals are normalized on
            construction; zero normals are rejected.
        friction: Coulomb friction coefficient :math:`\\mu > 0` [-].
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
            friction: Friction coefficient, > 0.
            name: Optional label.
            field_prefix: Prefix of field names in error messages, e.g.
                ``"contacts[2]"``.

        Raises:
            InvalidInputError: Non-finite or wrongly shaped vectors, a zero
                normal, or a friction coefficient <= 0.
        """
        position_ = as_vector(f"{field_prefix}.position", position, 3)
        normal_ = np.array(as_vector(f"{field_prefix}.normal", normal, 3))
        norm = float(np.linalg.norm(normal_))
        if norm < ZERO_NORMAL_TOL:
            raise InvalidInputError(
                f"{field_prefix}.normal", normal_, "zero normal"
            )
        friction_ = as_positive(f"{field_prefix}.friction", friction)
        if not isinstance(name, str):
            raise InvalidInputError(
                f"{field_prefix}.name", name, "expected a string"
            )
        object.__setattr__(self, "position", position_)
        object.__setattr__(self, "normal", frozen(normal_ / norm))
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
