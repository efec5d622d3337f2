"""Example stances: the paper's case and a few classic multi-contact ones.

The example files shipped in the package (:data:`DATA_FILES`) are found
by :func:`data_path`; the command line accepts their bare names wherever
it takes a stance file (e.g. ``robust-region static paper_stance``).

All stances use SI units (m, kg, m/s^2, N) and a gravity of
``(0, 0, -9.81)`` unless given.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .accelerations import STANDARD_GRAVITY
from .contacts import Contact
from .exceptions import InvalidInputError
from .stance import ComBall, Stance

#: Gravity of the paper's experiments [m/s^2].
PAPER_GRAVITY = tuple(float(g) for g in STANDARD_GRAVITY)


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


def _rotation_about_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def stairs_stance(
    mass: float = 60.0, gravity: npt.ArrayLike = PAPER_GRAVITY
) -> Stance:
    """One foot on the ground, the other on a 0.15 m step (4 corners each)."""
    contacts = []
    for name, (x0, y0, z0) in (
        ("low", (0.0, 0.1, 0.0)),
        ("high", (0.3, -0.1, 0.15)),
    ):
        for dx in (-0.1, 0.1):
            for dy in (-0.05, 0.05):
                contacts.append(
                    Contact((x0 + dx, y0 + dy, z0), (0, 0, 1), 0.6, name)
                )
    g = np.asarray(gravity, dtype=float)
    return Stance(mass, g, contacts, ComBall((0.15, 0.0, 0.9), 0.6))


def wall_stance(
    mass: float = 60.0, gravity: npt.ArrayLike = PAPER_GRAVITY
) -> Stance:
    """Two feet on the ground and a hand pushing on a wall at x = 0.5 m."""
    contacts = [
        Contact((x, y, 0.0), (0, 0, 1), 0.5, "feet")
        for x in (-0.1, 0.1)
        for y in (-0.15, -0.05, 0.05, 0.15)
    ]
    contacts.append(Contact((0.5, -0.2, 1.2), (-1.0, 0.0, 0.0), 0.6, "hand"))
    g = np.asarray(gravity, dtype=float)
    return Stance(
        mass,
        g,
        contacts,
        ComBall((0.1, 0.0, 0.9), 0.6),
        force_limit=mass * float(np.linalg.norm(g)),
    )


def grasp_stance(
    mass: float = 40.0, gravity: npt.ArrayLike = PAPER_GRAVITY
) -> Stance:
    """Bilateral grasp: two hands squeezing a vertical bar, one foot down.

    The opposite hand normals make the region unbounded without the force
    limit (section II-B), which is set to the weight.
    """
    g = np.asarray(gravity, dtype=float)
    contacts = [
        Contact((0.4, 0.05, 1.0), (0, -1, 0), 0.8, "left_hand"),
        Contact((0.4, -0.05, 1.0), (0, 1, 0), 0.8, "right_hand"),
        Contact((0.4, 0.05, 1.2), (0, -1, 0), 0.8, "left_hand_top"),
        Contact((0.4, -0.05, 1.2), (0, 1, 0), 0.8, "right_hand_top"),
    ]
    contacts += [
        Contact((x, y, 0.0), (0, 0, 1), 0.6, "foot")
        for x in (-0.05, 0.15)
        for y in (-0.04, 0.04)
    ]
    return Stance(
        mass,
        g,
        contacts,
        ComBall((0.2, 0.0, 0.8), 0.7),
        force_limit=mass * float(np.linalg.norm(g)),
    )


def quadruped_stance(
    slope: float = 0.25,
    mass: float = 30.0,
    gravity: npt.ArrayLike = PAPER_GRAVITY,
) -> Stance:
    """Four point feet on a slope of ``slope`` rad about the y axis."""
    R = _rotation_about_y(slope)
    normal = R @ np.array([0.0, 0.0, 1.0])
    contacts = [
        Contact(R @ np.array([x, y, 0.0]), normal, 0.7, "foot")
        for x in (-0.35, 0.35)
        for y in (-0.2, 0.2)
    ]
    g = np.asarray(gravity, dtype=float)
    return Stance(mass, g, contacts, ComBall((0.0, 0.0, 0.4), 0.5))


def random_stance(
    rng: np.random.Generator,
    *,
    contacts: tuple[int, int] = (3, 6),
    mass: float = 50.0,
    gravity: npt.ArrayLike = PAPER_GRAVITY,
) -> Stance:
    """A random multi-contact stance, for batches and benchmarks.

    Contacts lie in a box of 0.8 m x 0.8 m x 0.3 m with normals tilted
    up to about 22 degrees from vertical and one friction coefficient in
    [0.4, 1.0]; the CoM ball (radius 1 m around (0, 0, 0.5) m) and a
    force limit of the weight per component keep the region bounded. Many
    such stances have a robust region for a lozenge of 0.5 m/s^2; some
    have none (a legitimate outcome).

    Args:
        rng: Random generator (the stance is a function of its state).
        contacts: Inclusive range of the number of contacts.
        mass: Robot mass [kg].
        gravity: Gravity [m/s^2].
    """
    n = int(rng.integers(contacts[0], contacts[1] + 1))
    positions = np.column_stack(
        [
            rng.uniform(-0.4, 0.4, size=(n, 2)),
            rng.uniform(0.0, 0.3, size=n),
        ]
    )
    normals = np.column_stack(
        [rng.uniform(-0.4, 0.4, size=(n, 2)), np.ones(n)]
    )
    friction = float(rng.uniform(0.4, 1.0))
    g = np.asarray(gravity, dtype=float)
    return Stance.from_arrays(
        mass,
        g,
        positions,
        normals,
        friction,
        com_ball=((0.0, 0.0, 0.5), 1.0),
        force_limit=mass * float(np.linalg.norm(g)),
    )


def random_grasp_stance(
    rng: np.random.Generator,
    *,
    mass: float = 40.0,
    gravity: npt.ArrayLike = PAPER_GRAVITY,
) -> Stance:
    """A random bilateral grasp bounded by its CoM ball (and a limit).

    Two hands squeeze a vertical bar (0.2-0.5 m ahead, 0.8-1.5 m high,
    0.06-0.2 m thick, friction 0.5-1), four foot corners on the ground;
    CoM ball of radius 0.4-0.9 m, force limit of 0.5-2 weights. The ball
    binds on most of the region's boundary (see
    :mod:`robust_region.curved`).

    Args:
        rng: Random generator (the stance is a function of its state).
        mass: Robot mass [kg].
        gravity: Gravity [m/s^2].
    """
    x, z = rng.uniform(0.2, 0.5), rng.uniform(0.8, 1.3)
    w, mu = rng.uniform(0.03, 0.1), rng.uniform(0.5, 1.0)
    contacts = [
        Contact((x, s * w, z + dz), (0, -s, 0), mu)
        for s in (1, -1)
        for dz in (0.0, 0.2)
    ]
    fx = rng.uniform(-0.2, 0.1)
    contacts += [
        Contact((fx + dx, dy, 0.0), (0, 0, 1), 0.6)
        for dx in (0.0, 0.2)
        for dy in (-0.05, 0.05)
    ]
    centre = (rng.uniform(0.0, 0.3), 0.0, rng.uniform(0.6, 1.0))
    g = np.asarray(gravity, dtype=float)
    ball = ComBall(centre, rng.uniform(0.4, 0.9))
    weight = mass * float(np.linalg.norm(g))
    return Stance(
        mass, g, contacts, ball, force_limit=weight * rng.uniform(0.5, 2.0)
    )


#: Example files shipped in the package (``robust_region/data/``).
DATA_FILES: tuple[str, ...] = ("paper_stance.json", "stances.jsonl")


def data_path(name: str) -> Path:
    """Path of an example file shipped with the package.

    Args:
        name: ``"paper_stance"`` (the paper's stance, a stance file) or
            ``"stances"`` (24 stances for ``robust-region batch``, the
            last without equilibrium), with or without the extension.

    Raises:
        InvalidInputError: Unknown name (the message lists the names).
    """
    for file in DATA_FILES:
        if name in (file, file.rsplit(".", 1)[0]):
            return Path(str(resources.files("robust_region") / "data" / file))
    raise InvalidInputError(
        "example", name, f"unknown example file; shipped: {DATA_FILES}"
    )


def example_file(path: str | os.PathLike[str]) -> Path:
    """A file path as given, or the shipped example of that name.

    ``path`` is returned unchanged when it exists or names a folder;
    a bare name of :data:`DATA_FILES` (e.g. ``paper_stance``) that is not
    a file of the current folder is the shipped file.
    """
    given = Path(path)
    if given.exists() or given.parent != Path("."):
        return given
    try:
        return data_path(given.name)
    except InvalidInputError:
        return given
