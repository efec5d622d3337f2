"""Stances: a robot's mass, gravity and its set of point contacts.

A stance holds everything the static equilibrium of appendix A depends on,
plus the two safeguards of section II-B that keep the projected regions
bounded for bilateral stances (opposite normals): a CoM bounding ball and
a per-component limit on the contact forces.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_point, as_positive, as_vector, frozen
from .contacts import MAX_COORDINATE, Contact
from .exceptions import InvalidInputError, ProblemTooLargeError

#: Gravity vectors shorter than this are rejected [m/s^2].
ZERO_GRAVITY_TOL = 1e-9

#: Largest number of contacts of a stance: the static polygon of 5,000
#: contacts takes about 40 s (105 SOCPs of 0.3-0.4 s), that of 20,000
#: several minutes (SOCPs of 1.4-2.5 s). The SOCPs themselves are bounded
#: by :data:`robust_region.socp.MAX_FORCE_VARIABLES` (3 x contacts x
#: accelerations), which gives the measurements.
MAX_CONTACTS = 5000


@dataclass(frozen=True)
class ComBall:
    """CoM bounding ball :math:`\\|c - c_0\\| \\le R`.

    Attributes:
        center: Ball centre :math:`c_0` in the world frame [m], with
            :math:`|c_{0j}| \\le` ``MAX_COORDINATE``.
        radius: Ball radius :math:`0 < R \\le` ``MAX_COORDINATE`` [m].
    """

    center: np.ndarray
    radius: float

    def __init__(
        self,
        center: npt.ArrayLike,
        radius: float,
        *,
        field_prefix: str = "com_ball",
    ) -> None:
        """Validate and store the ball.

        Raises:
            InvalidInputError: Non-finite centre or radius <= 0, or
                either beyond :data:`~robust_region.contacts.MAX_COORDINATE`.
        """
        object.__setattr__(
            self,
            "center",
            as_point(f"{field_prefix}.center", center, MAX_COORDINATE),
        )
        radius_ = as_positive(f"{field_prefix}.radius", radius)
        if radius_ > MAX_COORDINATE:
            raise InvalidInputError(
                f"{field_prefix}.radius",
                radius,
                f"must be at most {MAX_COORDINATE:g} m (the supported "
                "range); omit the ball for no ball",
            )
        object.__setattr__(self, "radius", radius_)

    def contains(self, points: npt.ArrayLike, tol: float = 0.0) -> np.ndarray:
        """Vectorized :math:`\\|c - c_0\\| \\le R + tol`.

        Args:
            points: CoM positions, shape (N, 3) or (3,) [m].
            tol: Accepted distance outside the ball [m].

        Returns:
            Boolean mask of shape (N,) (0-d for one point).
        """
        pts = np.asarray(points, dtype=float)
        return np.linalg.norm(pts - self.center, axis=-1) <= self.radius + tol

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ComBall):
            return NotImplemented
        return (
            np.array_equal(self.center, other.center)
            and self.radius == other.radius
        )

    def __hash__(self) -> int:
        return hash((self.center.tobytes(), self.radius))


@dataclass(frozen=True)
class Stance:
    """A set of contacts with the robot's mass and the gravity vector.

    Static equilibrium at CoM :math:`c` (appendix A) reads

    .. math::

        A_1 f + A_2(g) c = T(g), \\qquad
        \\|B_i f_i\\| \\le u_i^T f_i,

    where :math:`f` stacks the contact forces [N] applied by the
    environment on the robot.

    Attributes:
        mass: Robot mass :math:`m > 0` [kg].
        gravity: Gravity vector :math:`g` in the world frame [m/s^2],
            e.g. ``(0, 0, -9.81)``; must be non-zero.
        contacts: The point contacts (at least one).
        com_ball: Optional CoM bounding ball (section II-B safeguard).
        force_limit: Optional bound [N] on every component of every
            contact force, :math:`|f_{ij}| \\le F_{max}` (section II-B
            safeguard); finite and > 0. Limits above
            :data:`~robust_region.socp.FORCE_LIMIT_RANGE` times the weight
            are checked on the solutions rather than imposed (huge limits
            act as no limit).
    """

    mass: float
    gravity: np.ndarray
    contacts: tuple[Contact, ...]
    com_ball: ComBall | None = None
    force_limit: float | None = None

    def __init__(
        self,
        mass: float,
        gravity: npt.ArrayLike,
        contacts: Iterable[Contact],
        com_ball: ComBall | None = None,
        force_limit: float | None = None,
    ) -> None:
        """Validate and store the stance.

        Raises:
            InvalidInputError: Mass <= 0 or not finite, zero or non-finite
                gravity, a weight :math:`m\\|g\\|` outside the range of
                doubles, no contacts, a non-:class:`Contact` entry, or a
                force limit <= 0 or not finite.
            ProblemTooLargeError: More than :data:`MAX_CONTACTS` contacts.
        """
        mass_ = as_positive("mass", mass)
        gravity_ = as_vector("gravity", gravity, 3)
        with np.errstate(over="ignore"):
            g_norm = float(np.linalg.norm(gravity_))
        if not g_norm >= ZERO_GRAVITY_TOL:
            raise InvalidInputError("gravity", gravity_, "zero gravity")
        if not np.isfinite(g_norm):
            raise InvalidInputError(
                "gravity", gravity_, "|g| is beyond the range of doubles"
            )
        weight = mass_ * g_norm
        # The SOCPs divide forces by the weight: it must be a normal
        # double (neither overflowing nor subnormal).
        if not np.finfo(float).tiny <= weight < np.inf:
            raise InvalidInputError(
                "mass",
                mass,
                f"the weight m|g| = {weight:g} N is outside the range of "
                "doubles",
            )
        contacts_ = tuple(contacts)
        if not contacts_:
            raise InvalidInputError(
                "contacts", [], "at least one contact is needed"
            )
        if len(contacts_) > MAX_CONTACTS:
            raise ProblemTooLargeError(
                "contacts",
                len(contacts_),
                MAX_CONTACTS,
                f"{len(contacts_)} contacts, more than the supported "
                f"{MAX_CONTACTS}: keep only the corners of each contact "
                "surface (the region of a polygonal contact area is that "
                "of its vertices) or merge nearby contact points",
            )
        for index, contact in enumerate(contacts_):
            if not isinstance(contact, Contact):
                raise InvalidInputError(
                    f"contacts[{index}]", contact, "expected a Contact"
                )
        if com_ball is not None and not isinstance(com_ball, ComBall):
            raise InvalidInputError("com_ball", com_ball, "expected a ComBall")
        limit = None
        if force_limit is not None:
            limit = as_positive("force_limit", force_limit, allow_inf=True)
            if np.isinf(limit):
                raise InvalidInputError(
                    "force_limit",
                    force_limit,
                    "must be finite: omit it (None) for no limit; any "
                    "finite limit above 1e6 times the weight acts as no "
                    "limit",
                )
        object.__setattr__(self, "mass", mass_)
        object.__setattr__(self, "gravity", gravity_)
        object.__setattr__(self, "contacts", contacts_)
        object.__setattr__(self, "com_ball", com_ball)
        object.__setattr__(self, "force_limit", limit)

    @classmethod
    def from_arrays(
        cls,
        mass: float,
        gravity: npt.ArrayLike,
        positions: npt.ArrayLike,
        normals: npt.ArrayLike,
        frictions: float | Sequence[float],
        *,
        com_ball: tuple[npt.ArrayLike, float] | ComBall | None = None,
        force_limit: float | None = None,
    ) -> Stance:
        """Build a stance from stacked arrays.

        Args:
            mass: Robot mass [kg].
            gravity: Gravity vector [m/s^2].
            positions: Contact points, shape (n, 3) [m].
            normals: Contact normals, shape (n, 3).
            frictions: One coefficient for all contacts or one per contact.
            com_ball: ``(center, radius)`` or a :class:`ComBall`.
            force_limit: Per-component force bound [N].

        Returns:
            The validated stance.
        """
        positions_ = np.atleast_2d(np.asarray(positions, dtype=float))
        normals_ = np.atleast_2d(np.asarray(normals, dtype=float))
        if positions_.shape != normals_.shape:
            raise InvalidInputError(
                "normals",
                normals_.shape,
                f"must match positions' shape {positions_.shape}",
            )
        mus = np.broadcast_to(
            np.asarray(frictions, dtype=float), (positions_.shape[0],)
        )
        contacts = [
            Contact(p, n, float(mu), field_prefix=f"contacts[{i}]")
            for i, (p, n, mu) in enumerate(zip(positions_, normals_, mus))
        ]
        ball = com_ball
        if ball is not None and not isinstance(ball, ComBall):
            ball = ComBall(*ball)
        return cls(mass, gravity, contacts, ball, force_limit)

    @property
    def positions(self) -> np.ndarray:
        """Contact positions stacked in an (n, 3) array [m]."""
        return frozen(np.array([c.position for c in self.contacts]))

    @property
    def normals(self) -> np.ndarray:
        """Unit contact normals stacked in an (n, 3) array."""
        return frozen(np.array([c.normal for c in self.contacts]))

    @property
    def frictions(self) -> np.ndarray:
        """Friction coefficients, shape (n,)."""
        return frozen(np.array([c.friction for c in self.contacts]))

    @property
    def weight(self) -> float:
        """Robot weight :math:`m \\|g\\|` [N] (a finite, normal double)."""
        return self.mass * float(np.linalg.norm(self.gravity))

    def in_com_ball(
        self, points: npt.ArrayLike, tol: float = 0.0
    ) -> np.ndarray:
        """Which CoMs lie in the CoM ball (all of them without a ball).

        Args:
            points: CoM positions, shape (N, 3) [m].
            tol: Accepted distance outside the ball [m].

        Returns:
            Boolean mask of shape (N,).
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if self.com_ball is None:
            return np.ones(len(pts), dtype=bool)
        return self.com_ball.contains(pts, tol)

    @property
    def is_bounded_by_safeguards(self) -> bool:
        """True when a CoM ball or a force limit is set."""
        return self.com_ball is not None or self.force_limit is not None

    def replace(self, **changes: Any) -> Stance:
        """Return a copy with some fields replaced (validated again)."""
        fields: dict[str, Any] = {
            "mass": self.mass,
            "gravity": self.gravity,
            "contacts": self.contacts,
            "com_ball": self.com_ball,
            "force_limit": self.force_limit,
        }
        fields.update(changes)
        return Stance(**fields)

    def with_contact_moved(self, index: int, delta: npt.ArrayLike) -> Stance:
        """The stance with contact ``index`` translated by ``delta`` [m].

        Its normal, friction and name are kept (a contact shift, as in
        :func:`robust_region.update.update_polyhedron`).

        Raises:
            InvalidInputError: No contact ``index``, or ``delta`` is not a
                finite (3,) vector.
        """
        n = len(self.contacts)
        if (
            isinstance(index, bool)
            or not isinstance(index, int | np.integer)
            or not 0 <= index < n
        ):
            raise InvalidInputError(
                "index", index, f"expected an integer 0 <= index < {n}"
            )
        shift = as_vector("delta", delta, 3)
        contacts = list(self.contacts)
        c = contacts[index]
        contacts[index] = Contact(
            c.position + shift, c.normal, c.friction, c.name
        )
        return self.replace(contacts=contacts)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Stance):
            return NotImplemented
        return (
            self.mass == other.mass
            and np.array_equal(self.gravity, other.gravity)
            and self.contacts == other.contacts
            and self.com_ball == other.com_ball
            and self.force_limit == other.force_limit
        )

    def __hash__(self) -> int:
        return hash(
            (
                self.mass,
                self.gravity.tobytes(),
                self.contacts,
                self.com_ball,
                self.force_limit,
            )
        )
