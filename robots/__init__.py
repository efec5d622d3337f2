"""Humanoid robot models for robust multi-contact posture generation.

The catalog robots come from example-robot-data 6.x and load into
Pinocchio with a free-flyer root joint, joint and effort limits, a
reference posture standing flat on z = 0, named contact surfaces, the
collision pairs to check, capsules fitted to the collision geometry, and
collision validation on the real (convex hull) geometry with coal.

Example:
    >>> from robots import load_robot
    >>> robot = load_robot("talos")
    >>> q = robot.reference_posture()
    >>> robot.surface("left_foot").points.shape
    (4, 3)
"""

from .catalog import list_robots
from .collision import CollisionReport, PairDistance, check_collisions
from .exceptions import (
    InvalidSurfaceError,
    PostureAdjustmentError,
    RobotDataNotFoundError,
    RobotsError,
    UnknownFrameError,
    UnknownGeometryError,
    UnknownNameError,
    UnknownPostureError,
    UnknownRobotError,
    UnknownSurfaceError,
    UnsupportedGeometryError,
)
from .loader import RobotModel, load_robot
from .polytopes import Polytope, fit_polytopes
from .primitives import Capsule, capsule_pairs, fit_capsules
from .surfaces import (
    ContactSurface,
    custom_surface,
    planar_surface,
    surface_placement,
)

__all__ = [
    "Capsule",
    "CollisionReport",
    "ContactSurface",
    "InvalidSurfaceError",
    "PairDistance",
    "Polytope",
    "PostureAdjustmentError",
    "RobotDataNotFoundError",
    "RobotModel",
    "RobotsError",
    "UnknownFrameError",
    "UnknownGeometryError",
    "UnknownNameError",
    "UnknownPostureError",
    "UnknownRobotError",
    "UnknownSurfaceError",
    "UnsupportedGeometryError",
    "capsule_pairs",
    "check_collisions",
    "custom_surface",
    "fit_capsules",
    "fit_polytopes",
    "list_robots",
    "load_robot",
    "planar_surface",
    "surface_placement",
]
