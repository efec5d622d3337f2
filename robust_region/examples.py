"""Example stances: the paper's case and a few classic multi-contact ones.

All stances use SI units (m, kg, m/s^2, N) and a gravity of
``(0, 0, -9.81)`` unless given.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .contacts import Contact
from .stance import ComBall, Stance

#: Gravity of the paper's experiments [m/s^2].
PAPER_GRAVITY = (0.0, 0.0, -9.81)


def paper_stance(gravity: npt.ArrayLike = PAPER_GRAVITY) -> Stance:
    """The paper's 3-contact case (section VI, Figs. 4-7).

    Friction 0.5, mass 200 kg, CoM ball of radius 1 m at the origin and a
    force limit of :math:`m\\|g\\|` per component.
    """
    s = 0.2873478855663454
    c = 0.9578262852211513
    h = 0.7071067811865475
    contacts = [
        Contact((-0.1, 0.4, 0.0), (0.0, s, c), 0.5, "p1"),
        Contact((0.0, -0.4, 0.1), (0.0, -s, c), 0.5, "p2"),
        Contact((0.5, 0.0, 0.8), (h, 0.0, h), 0.5, "p3"),
    ]
    g = np.asarray(gravity, dtype=float)
    mass = 200.0
    return Stance(
        mass,
        g,
        contacts,
        ComBall((0.0, 0.0, 0.0), 1.0),
        force_limit=mass * float(np.linalg.norm(g)),
    )


def flat_feet_stance(
    friction: float = 0.7,
    mass: float = 38.0,
    gravity: npt.ArrayLike = PAPER_GRAVITY,
) -> Stance:
    """Two flat rectangular feet (8 corner contacts) on the ground z = 0."""
    corners = []
    for y in (0.1, -0.1):
        for dx in (-0.1, 0.12):
            for dy in (-0.04, 0.04):
                corners.append((dx, y + dy, 0.0))
    contacts = [
        Contact(p, (0.0, 0.0, 1.0), friction, f"foot_{i}")
        for i, p in enumerate(corners)
    ]
    return Stance(mass, gravity, contacts)


def sphere_stance(
    mass: float = 100.0, gravity: npt.ArrayLike = PAPER_GRAVITY
) -> Stance:
    """Worst case of Fig. 9: six contacts, one per axis, plus safeguards.

    Contacts sit at :math:`\\pm 1` m on each axis with normals pointing to
    the origin; the CoM ball (radius 0.5 m) and a force limit of the weight
    bound the region, which is then close to a sphere.
    """
    contacts = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            p = np.zeros(3)
            p[axis] = sign
            contacts.append(Contact(p, -p, 1.0, f"axis{axis}{'+-'[sign < 0]}"))
    g = np.asarray(gravity, dtype=float)
    return Stance(
        mass,
        g,
        contacts,
        ComBall((0.0, 0.0, 0.0), 0.5),
        force_limit=mass * float(np.linalg.norm(g)),
    )
