"""Humanoid robot models for robust multi-contact posture generation.

The catalog robots come from example-robot-data 6.x; any other URDF
humanoid is described by a JSON or TOML file naming its URDF and contact
frames (:func:`load_robot_description`, e.g. the shipped
``robots/descriptions/icub.json``). Robots load into Pinocchio with a
free-flyer root joint, joint and effort limits, a reference posture
standing flat on z = 0, named contact surfaces, the collision pairs to
check, capsules fitted to the collision geometry, and collision
validation on the real (convex hull) geometry with coal.

Example:
    >>> from robots import load_robot, shipped_descriptions
    >>> robot = load_robot("talos")
    >>> q = robot.reference_posture()
    >>> robot.surface("left_foot").points.shape
    (4, 3)
    >>> icub = load_robot(shipped_descriptions()["icub"])
    >>> icub.source.endswith("icub.json")
    True
"""

from robust_region import __version__

try:  # the [posegen] extra; say so instead of a bare ModuleNotFoundError
    import coal  # noqa: F401
    import pinocchio  # noqa: F401
except ImportError as _missing:
    raise ImportError(
        f"robots needs the [posegen] extra ({_missing.name} is missing): "
        "pip install 'robust-posegen[posegen]'"
    ) from _missing

from .catalog import (
    FaceSpec,
    FootSpec,
    GraspSpec,
    HandSpec,
    RobotDescription,
    list_robots,
)
from .collision import CollisionReport, PairDistance, check_collisions
from .description import (
    load_robot_description,
    parse_robot_description,
    shipped_descriptions,
)
from .exceptions import (
    InvalidRobotDescriptionError,
    InvalidSurfaceError,
    MissingDependencyError,
    PostureAdjustmentError,
    RobotDataNotFoundError,
    RobotsError,
    UnknownFrameError,
    UnknownGeometryError,
    UnknownJointError,
    UnknownNameError,
    UnknownPostureError,
    UnknownRobotError,
    UnknownSurfaceError,
    UnsupportedGeometryError,
)
from .loader import RobotFiles, RobotModel, load_robot, resolve_files
from .polytopes import Polytope, fit_polytopes
from .primitives import Capsule, capsule_pairs, fit_capsules
from .surfaces import (
    ContactSurface,
    custom_surface,
    grasp_surface,
    planar_surface,
    surface_placement,
)

__all__ = [
    "Capsule",
    "CollisionReport",
    "ContactSurface",
    "FaceSpec",
    "FootSpec",
    "GraspSpec",
    "HandSpec",
    "InvalidRobotDescriptionError",
    "InvalidSurfaceError",
    "MissingDependencyError",
    "PairDistance",
    "Polytope",
    "PostureAdjustmentError",
    "RobotDataNotFoundError",
    "RobotDescription",
    "RobotFiles",
    "RobotModel",
    "RobotsError",
    "UnknownFrameError",
    "UnknownGeometryError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownPostureError",
    "UnknownRobotError",
    "UnknownSurfaceError",
    "UnsupportedGeometryError",
    "__version__",
    "capsule_pairs",
    "check_collisions",
    "custom_surface",
    "fit_capsules",
    "fit_polytopes",
    "grasp_surface",
    "list_robots",
    "load_robot",
    "load_robot_description",
    "parse_robot_description",
    "planar_surface",
    "resolve_files",
    "shipped_descriptions",
    "surface_placement",
]
