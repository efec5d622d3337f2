"""Exceptions raised by the :mod:`robots` package.

Every exception derives from :class:`RobotsError`, so callers can catch all
of them at once. Lookup errors carry the offending name and the valid
choices, and say both in their message.
"""

from collections.abc import Iterable


class RobotsError(Exception):
    """Root of all exceptions raised by the :mod:`robots` package."""


class RobotDataNotFoundError(RobotsError):
    """The example-robot-data distribution or one of its files is missing.

    Attributes:
        what: Description of what could not be found (a path or a package).
    """

    def __init__(self, what: str) -> None:
        self.what = what
        super().__init__(
            f"Cannot find {what}: is example-robot-data>=6 installed? "
            "Install it with `pip install example-robot-data`."
        )


class UnknownNameError(RobotsError):
    """A name was looked up among a fixed set of valid names.

    Attributes:
        kind: What was looked up ("robot", "posture", "surface", ...).
        name: The name that was not found.
        valid: The valid names, sorted.
        context: Where the name was given, or None.
    """

    kind = "name"

    def __init__(
        self, name: str, valid: Iterable[str], context: str | None = None
    ) -> None:
        """Store the name, the valid names and where the name was given.

        Args:
            name: The name that was not found.
            valid: The valid names.
            context: Where the name was given (e.g. ``"key feet.left.frame
                of icub.json"``), or None.
        """
        self.name = name
        self.valid = tuple(sorted(valid))
        self.context = context
        where = "" if context is None else f" ({context})"
        super().__init__(
            f"Unknown {self.kind} {name!r}{where}; valid {self.kind}s are: "
            + ", ".join(repr(v) for v in self.valid)
        )


class UnknownRobotError(UnknownNameError):
    """The robot name is not in the catalog."""

    kind = "robot"


class UnknownPostureError(UnknownNameError):
    """The posture name is not among the robot's postures."""

    kind = "posture"


class UnknownSurfaceError(UnknownNameError):
    """The contact surface name is not among the robot's surfaces."""

    kind = "surface"


class UnknownFrameError(UnknownNameError):
    """A frame named in a robot description is not in the Pinocchio model."""

    kind = "frame"


class UnknownJointError(UnknownNameError):
    """A joint named in a robot description is not in the Pinocchio model."""

    kind = "joint"


class UnknownGeometryError(UnknownNameError):
    """A geometry object name is not in the robot's collision model."""

    kind = "geometry object"


class UnsupportedGeometryError(RobotsError):
    """A collision geometry has a type we cannot fit or validate.

    Attributes:
        name: Name of the geometry object.
        geometry_type: Name of its coal geometry class.
        supported: Names of the supported coal geometry classes.
    """

    def __init__(
        self, name: str, geometry_type: str, supported: Iterable[str]
    ) -> None:
        self.name = name
        self.geometry_type = geometry_type
        self.supported = tuple(sorted(supported))
        super().__init__(
            f"Geometry object {name!r} has unsupported type "
            f"{geometry_type!r}; supported types are: "
            + ", ".join(self.supported)
        )


class PostureAdjustmentError(RobotsError):
    """A reference posture could not be made to stand flat on z = 0.

    Attributes:
        robot: Name of the robot.
        posture: Name of the posture.
        residual: Norm of the remaining foot placement error [m, rad].
        tolerance: Tolerance that was not met [m, rad].
    """

    def __init__(
        self, robot: str, posture: str, residual: float, tolerance: float
    ) -> None:
        self.robot = robot
        self.posture = posture
        self.residual = residual
        self.tolerance = tolerance
        super().__init__(
            f"Posture {posture!r} of robot {robot!r}: foot placement "
            f"residual {residual:.3e} exceeds tolerance {tolerance:.1e} "
            "after flattening the soles onto z = 0"
        )


class InvalidSurfaceError(RobotsError, ValueError):
    """A contact surface definition has an invalid value.

    It also derives from :class:`ValueError`, which
    :class:`robots.ContactSurface` raised before this exception existed.

    Attributes:
        surface: Name of the surface being defined.
        field: Name of the offending field (``"points"``, ``"rpy"``, ...).
        value: The offending value.
        expected: What a valid value looks like.
    """

    def __init__(
        self, surface: str, field: str, value: object, expected: str
    ) -> None:
        self.surface = surface
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(
            f"Surface {surface!r} has invalid {field} {value!r}: expected "
            f"{expected}"
        )


class InvalidRobotDescriptionError(RobotsError, ValueError):
    """A robot description (file or object) has an invalid value.

    It also derives from :class:`ValueError`.

    Attributes:
        key: Dotted path of the offending key, e.g. ``"hands.left.frame"``
            (``"<file>"`` when the file itself cannot be read or decoded).
        value: The offending value (None for a missing key).
        expected: What a valid value looks like.
        source: The description file, or None for a description built in
            code.
    """

    def __init__(
        self,
        key: str,
        value: object,
        expected: str,
        source: str | None = None,
    ) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        self.source = source
        where = "robot description" if source is None else source
        super().__init__(
            f"{where}: key {key!r} has invalid value {value!r}: expected "
            f"{expected}"
        )


class MissingDependencyError(RobotsError, ImportError):
    """An optional dependency needed for a request is not installed.

    It also derives from :class:`ImportError`.

    Attributes:
        package: Distribution name to install, e.g. ``"robot_descriptions"``.
        needed_for: What the package is needed for.
    """

    def __init__(self, package: str, needed_for: str) -> None:
        self.package = package
        self.needed_for = needed_for
        super().__init__(
            f"{needed_for} needs the optional package {package!r}, which is "
            f"not installed. Install it with `pip install {package}`."
        )
