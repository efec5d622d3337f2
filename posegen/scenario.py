"""Posture scenarios: robot, contact placements, G and options, as JSON.

A scenario document::

    {"robot": "talos", "reference_posture": "half_sitting",
     "contacts": [
       {"surface": "left_foot", "position": [0.0, 0.1, 0.0],
        "rpy": [0, 0, 0], "friction": 0.7}, ...],
     "robust": {"lozenge": 1.5},
     "collisions": true}

``"robot"`` is a catalog name or the path of a robot description file
(:func:`robots.load_robot_description`), relative to the scenario file.
``position`` [m] and ``rpy`` [rad] (roll, pitch, yaw as in
``pinocchio.rpy.rpyToMatrix``) place the surface frame in the world; its
z axis is the contact normal into the robot. ``robust`` takes exactly one
of ``{"lozenge": gm}``, ``{"square": gm}`` [m/s^2],
``{"ball": r, "vertices": k}`` or ``{"accelerations": [[gx, gy, gz], ...]}``
(absolute vectors). Optional keys: ``"name"``, ``"collision_margin"``
[m], and the section II-B safeguards of the CoM regions, ``"com_ball":
{"center": [x, y, z], "radius": r}`` [m] and ``"force_limit"`` [N] per
force component, which bilateral contacts (e.g. both hands squeezing an
object) need to bound their regions.

A contact's ``"kind"`` is ``"fixed"`` (6D placement, the default for
planar surfaces), ``"normal"`` (the surface normal along the target's z
axis, free yaw about it) or ``"point"`` (position only, the default for
point surfaces). Its ``"surface"`` is a catalog name or an inline
surface ``{"name", "frame", "offset": {"position": [x, y, z], "rpy":
[r, p, y]}, "points": [[x, y, 0], ...]}`` [m, rad] (see
:func:`robots.custom_surface`).

A grasp of a bar is a contact on a grasp surface (talos's catalog
``"left_grasp"`` and ``"right_grasp"``, see
:func:`robots.surfaces.grasp_surface`, or an inline surface with
``"kind": "grasp"`` and one ``"normals"`` entry per point, the bar's
outward radial direction there): its ``position`` is a point of the bar
axis and its ``rpy`` turns the surface x axis along the bar and its z
axis towards the palm. It is always ``"fixed"``. Its points have their
own normals, on opposite sides of the bar: the stance is bilateral, so
give ``"com_ball"`` and ``"force_limit"`` (the region is unbounded
otherwise) and the bar in ``"environment"`` (the default environment
has a 0.6 m bar per grasp).

``"environment"`` lists the obstacles every link avoids (see
:func:`posegen.environment.obstacle_from_dict`): ``{"type": "plane",
"name", "point", "normal"}``, ``{"type": "box", "name", "center", "rpy",
"size"}``, ``{"type": "bar", "name", "a", "b", "radius"}``. Without it,
the environment is built from the contacts: a floor under the lowest
contact point (unless ``"ground": false``) and a support patch under each
contact.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from robots import (
    ContactSurface,
    RobotModel,
    RobotsError,
    custom_surface,
    list_robots,
    load_robot,
    load_robot_description,
)
from robust_region import accelerations as acc
from robust_region.accelerations import AccelerationSet
from robust_region.exceptions import FormatError
from robust_region.files import read_json
from robust_region.stance import ComBall

from .environment import Environment, environment_from_list
from .exceptions import InvalidInputError, ScenarioError
from .problem import (
    CONTACT_KINDS,
    DEFAULT_COLLISION_MARGIN,
    ContactTarget,
    Formulation,
    PostureProblem,
    build_posture_problem,
)
from .scenarios import scenario_file

_KEYS = {
    "name",
    "robot",
    "reference_posture",
    "contacts",
    "robust",
    "collisions",
    "ground",
    "collision_margin",
    "com_ball",
    "force_limit",
    "environment",
}
_CONTACT_KEYS = {"surface", "position", "rpy", "friction", "kind"}
_SURFACE_KEYS = {"name", "frame", "offset", "points", "kind", "normals"}
_ROBUST_KINDS = ("lozenge", "square", "ball", "accelerations")


@dataclass(frozen=True)
class ContactSpec:
    """One contact of a scenario.

    Attributes:
        surface: Robot surface name.
        position: Surface frame position in the world (3,) [m].
        rpy: Surface frame roll, pitch, yaw (3,) [rad].
        friction: Friction coefficient [-].
        kind: ``"fixed"``, ``"normal"``, ``"point"`` or None (the
            surface's default).
        inline: The inline surface object (validated JSON) when the
            surface is defined in the scenario, else None.
    """

    surface: str
    position: tuple[float, float, float]
    rpy: tuple[float, float, float]
    friction: float
    kind: str | None = None
    inline: Mapping[str, Any] | None = None

    @property
    def placement(self) -> pin.SE3:
        """World placement of the surface frame."""
        rotation = pin.rpy.rpyToMatrix(np.array(self.rpy, dtype=float))
        return pin.SE3(rotation, np.array(self.position, dtype=float))


@dataclass(frozen=True)
class Scenario:
    """A posture scenario.

    Attributes:
        name: Label.
        robot: Robot catalog name, or the absolute path of a robot
            description file.
        reference_posture: Name of the reference posture.
        contacts: The contacts.
        robust: The parsed ``robust`` object (None if absent).
        collisions: Whether self-collisions are constrained.
        ground: Whether non-contact links stay above the ground.
        collision_margin: Minimum capsule distance [m].
        com_ball: Optional CoM bounding ball of the regions (section II-B
            safeguard, e.g. for bilateral grasps).
        force_limit: Optional per-component force bound of the regions
            [N].
        environment: The obstacles, or None to build them from the
            contacts.
    """

    name: str
    robot: str
    reference_posture: str
    contacts: tuple[ContactSpec, ...]
    robust: Mapping[str, Any] | None
    collisions: bool
    ground: bool
    collision_margin: float
    com_ball: ComBall | None = None
    force_limit: float | None = None
    environment: Environment | None = None

    def load_robot(self) -> RobotModel:
        """The scenario's robot (cached by :func:`robots.load_robot`)."""
        return load_robot(self.robot)

    def accelerations(self) -> AccelerationSet | None:
        """The set G of the ``robust`` key (None if absent)."""
        return None if self.robust is None else _accelerations(self.robust)

    def targets(self, robot: RobotModel | None = None) -> list[ContactTarget]:
        """Contact targets on the robot.

        Raises:
            ScenarioError: If a surface is unknown to the robot.
        """
        robot = self.load_robot() if robot is None else robot
        targets = []
        for index, spec in enumerate(self.contacts):
            key = f"contacts[{index}].surface"
            if spec.inline is not None:
                surface = _inline_surface(robot, spec.inline, key)
            elif spec.surface in robot.surfaces:
                surface = robot.surfaces[spec.surface]
            else:
                raise ScenarioError(
                    key,
                    f"unknown surface {spec.surface!r} of {robot.name}; "
                    f"valid: {', '.join(sorted(robot.surfaces))}",
                )
            try:
                target = ContactTarget(
                    surface, spec.placement, spec.friction, spec.kind
                )
            except InvalidInputError as exn:
                raise ScenarioError(
                    f"contacts[{index}].{exn.field}",
                    f"{exn.reason}, got {exn.value!r}",
                ) from exn
            targets.append(target)
        return targets

    def build(
        self,
        *,
        robust: bool,
        formulation: Formulation = "region",
        **options: Any,
    ) -> PostureProblem:
        """Build the static or robust posture problem of the scenario.

        Args:
            robust: Use the scenario's G (robust posture) or not (static).
            formulation: ``"region"`` or ``"direct"``.
            **options: More :func:`~posegen.problem.build_posture_problem`
                arguments (override the scenario's).

        Returns:
            The problem.

        Raises:
            ScenarioError: If ``robust`` is requested without a ``robust``
                key, the robot has no posture ``reference_posture`` or a
                surface is unknown to it.
        """
        G = self.accelerations()
        if robust and G is None:
            raise ScenarioError(
                "robust", "missing: needed for a robust posture"
            )
        robot = self.load_robot()
        if self.reference_posture not in robot.postures:
            # The postures come from the robot's SRDF and description:
            # known only once it is loaded.
            raise ScenarioError(
                "reference_posture",
                f"unknown posture {self.reference_posture!r} of "
                f"{robot.name}; valid: {', '.join(sorted(robot.postures))}",
            )
        kwargs: dict[str, Any] = {
            "accelerations": G if robust else None,
            "formulation": formulation,
            "reference": self.reference_posture,
            "collisions": self.collisions,
            "ground": self.ground,
            "collision_margin": self.collision_margin,
            "com_ball": self.com_ball,
            "force_limit": self.force_limit,
            "environment": self.environment,
        }
        kwargs.update(options)
        return build_posture_problem(robot, self.targets(robot), **kwargs)


def _number(
    value: Any,
    key: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> float:
    """A finite JSON number (bools rejected), optionally > 0 or >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(key, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioError(key, f"expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(key, f"expected a number > 0, got {value!r}")
    if nonnegative and value < 0:
        raise ScenarioError(key, f"expected a number >= 0, got {value!r}")
    return float(value)


def _vector3(value: Any, key: str) -> tuple[float, float, float]:
    """A list of 3 finite numbers."""
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(
            key, f"expected a list of 3 numbers, got {value!r}"
        )
    x, y, z = (_number(v, f"{key}[{i}]") for i, v in enumerate(value))
    return (x, y, z)


def _bool(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(key, f"expected true or false, got {value!r}")
    return value


def _accelerations(robust: Mapping[str, Any]) -> AccelerationSet:
    """The acceleration set of a validated ``robust`` object."""
    if "lozenge" in robust:
        return acc.lozenge(float(robust["lozenge"]))
    if "square" in robust:
        return acc.square(float(robust["square"]))
    if "ball" in robust:
        return acc.ball(float(robust["ball"]), int(robust.get("vertices", 8)))
    return acc.explicit(np.array(robust["accelerations"], dtype=float))


def _parse_robust(value: Any) -> dict[str, Any]:
    """Validate the ``robust`` object."""
    if not isinstance(value, dict):
        raise ScenarioError("robust", f"expected an object, got {value!r}")
    kinds = [k for k in _ROBUST_KINDS if k in value]
    extra = set(value) - set(_ROBUST_KINDS) - {"vertices"}
    if extra:
        raise ScenarioError(
            f"robust.{sorted(extra)[0]}",
            f"unknown key; expected one of {', '.join(_ROBUST_KINDS)}",
        )
    if len(kinds) != 1:
        raise ScenarioError(
            "robust",
            f"expected exactly one of {', '.join(_ROBUST_KINDS)}, "
            f"got {sorted(value)}",
        )
    kind = kinds[0]
    if "vertices" in value and kind != "ball":
        raise ScenarioError("robust.vertices", "only valid with 'ball'")
    if kind == "accelerations":
        vectors = value[kind]
        if not isinstance(vectors, list) or not vectors:
            raise ScenarioError(
                "robust.accelerations", "expected a non-empty list of vectors"
            )
        rows = [
            list(_vector3(v, f"robust.accelerations[{i}]"))
            for i, v in enumerate(vectors)
        ]
        return {"accelerations": rows}
    parsed: dict[str, Any] = {
        kind: _number(value[kind], f"robust.{kind}", positive=True)
    }
    if kind == "ball":
        k = value.get("vertices", 8)
        if isinstance(k, bool) or not isinstance(k, int) or k < 4:
            raise ScenarioError(
                "robust.vertices", f"expected an integer >= 4, got {k!r}"
            )
        parsed["vertices"] = k
    return parsed


def _parse_contact(value: Any, index: int) -> ContactSpec:
    """Validate one contact object."""
    key = f"contacts[{index}]"
    if not isinstance(value, dict):
        raise ScenarioError(key, f"expected an object, got {value!r}")
    for name in sorted(_CONTACT_KEYS - {"rpy", "kind"}):
        if name not in value:
            raise ScenarioError(f"{key}.{name}", "missing")
    extra = set(value) - _CONTACT_KEYS
    if extra:
        raise ScenarioError(f"{key}.{sorted(extra)[0]}", "unknown key")
    surface = value["surface"]
    inline = None
    if isinstance(surface, dict):
        inline = _parse_inline_surface(surface, f"{key}.surface")
        surface = inline["name"]
    elif not isinstance(surface, str):
        raise ScenarioError(
            f"{key}.surface", "expected a surface name or an object"
        )
    kind = value.get("kind")
    if kind is not None and kind not in CONTACT_KINDS:
        raise ScenarioError(
            f"{key}.kind",
            f"expected one of {', '.join(CONTACT_KINDS)}, got {kind!r}",
        )
    return ContactSpec(
        surface=surface,
        position=_vector3(value["position"], f"{key}.position"),
        rpy=_vector3(value.get("rpy", [0.0, 0.0, 0.0]), f"{key}.rpy"),
        friction=_number(value["friction"], f"{key}.friction", positive=True),
        kind=kind,
        inline=inline,
    )


def _parse_inline_surface(value: dict[str, Any], key: str) -> dict[str, Any]:
    """Validate an inline surface object (the robot is not loaded)."""
    extra = set(value) - _SURFACE_KEYS
    if extra:
        raise ScenarioError(f"{key}.{sorted(extra)[0]}", "unknown key")
    for name in ("name", "frame", "points"):
        if name not in value:
            raise ScenarioError(f"{key}.{name}", "missing")
    for name in ("name", "frame"):
        if not isinstance(value[name], str) or not value[name]:
            raise ScenarioError(f"{key}.{name}", "expected a string")
    offset = value.get("offset", {})
    if not isinstance(offset, dict) or set(offset) - {"position", "rpy"}:
        raise ScenarioError(
            f"{key}.offset", 'expected {"position": [..], "rpy": [..]}'
        )
    points = value["points"]
    if not isinstance(points, list) or not points:
        raise ScenarioError(f"{key}.points", "expected a non-empty list")
    kind = value.get("kind", "surface" if len(points) > 1 else "point")
    if kind not in ("surface", "point", "grasp"):
        raise ScenarioError(
            f"{key}.kind", "expected 'surface', 'point' or 'grasp'"
        )
    normals = value.get("normals")
    if (normals is None) != (kind != "grasp"):
        raise ScenarioError(
            f"{key}.normals",
            "expected one normal per point for a grasp, none otherwise",
        )
    if normals is not None and (
        not isinstance(normals, list) or len(normals) != len(points)
    ):
        raise ScenarioError(
            f"{key}.normals", f"expected a list of {len(points)} normals"
        )
    return {
        "name": value["name"],
        "frame": value["frame"],
        "position": _vector3(
            offset.get("position", [0.0, 0.0, 0.0]), f"{key}.offset.position"
        ),
        "rpy": _vector3(
            offset.get("rpy", [0.0, 0.0, 0.0]), f"{key}.offset.rpy"
        ),
        "points": [
            _vector3(p, f"{key}.points[{i}]") for i, p in enumerate(points)
        ],
        "kind": kind,
        "normals": None
        if normals is None
        else [
            _vector3(n, f"{key}.normals[{i}]") for i, n in enumerate(normals)
        ],
    }


def _inline_surface(
    robot: RobotModel, spec: Mapping[str, Any], key: str
) -> ContactSurface:
    """Build an inline surface on the robot (our errors as ScenarioError)."""
    try:
        return custom_surface(
            robot,
            spec["name"],
            spec["frame"],
            spec["position"],
            spec["rpy"],
            spec["points"],
            kind=spec["kind"],
            normals=spec.get("normals"),
        )
    except (RobotsError, ValueError) as exn:
        raise ScenarioError(key, str(exn)) from exn


def parse_scenario(
    data: Any, *, name: str = "scenario", base_directory: str | Path = "."
) -> Scenario:
    """Validate a scenario document.

    Args:
        data: The decoded JSON object.
        name: Default label when the document has no ``"name"``.
        base_directory: Directory a robot description path is relative to.

    Returns:
        The scenario (the robot is not loaded).

    Raises:
        ScenarioError: Naming the first offending key.
    """
    if not isinstance(data, dict):
        raise ScenarioError("<root>", f"expected an object, got {data!r}")
    extra = set(data) - _KEYS
    if extra:
        raise ScenarioError(sorted(extra)[0], "unknown key")
    for key in ("robot", "contacts"):
        if key not in data:
            raise ScenarioError(key, "missing")
    robot = _parse_robot(data["robot"], Path(base_directory))
    reference = data.get("reference_posture", "half_sitting")
    if not isinstance(reference, str):
        raise ScenarioError("reference_posture", "expected a string")
    contacts = data["contacts"]
    if not isinstance(contacts, list) or not contacts:
        raise ScenarioError("contacts", "expected a non-empty list")
    specs = tuple(_parse_contact(c, i) for i, c in enumerate(contacts))
    surfaces = [spec.surface for spec in specs]
    for index, surface in enumerate(surfaces):
        if surfaces.index(surface) != index:
            raise ScenarioError(
                f"contacts[{index}].surface",
                f"surface {surface!r} is used twice",
            )
    robust = (
        None if data.get("robust") is None else _parse_robust(data["robust"])
    )
    label = data.get("name", name)
    if not isinstance(label, str):
        raise ScenarioError("name", "expected a string")
    return Scenario(
        name=label,
        robot=robot,
        reference_posture=reference,
        contacts=specs,
        robust=robust,
        collisions=_bool(data.get("collisions", False), "collisions"),
        ground=_bool(data.get("ground", True), "ground"),
        collision_margin=_number(
            data.get("collision_margin", DEFAULT_COLLISION_MARGIN),
            "collision_margin",
            nonnegative=True,
        ),
        com_ball=_parse_com_ball(data.get("com_ball")),
        environment=_parse_environment(data.get("environment")),
        force_limit=(
            None
            if data.get("force_limit") is None
            else _number(data["force_limit"], "force_limit", positive=True)
        ),
    )


def _parse_robot(value: Any, base_directory: Path) -> str:
    """A catalog name, or a description file made absolute and validated."""
    if isinstance(value, str) and value in list_robots():
        return value
    if not isinstance(value, str) or Path(value).suffix not in (
        ".json",
        ".toml",
    ):
        raise ScenarioError(
            "robot",
            f"unknown robot {value!r}; valid: {', '.join(list_robots())}, "
            "or a robot description file (.json, .toml)",
        )
    path = (base_directory / value).resolve()
    try:
        load_robot_description(path)
    except RobotsError as exn:
        raise ScenarioError("robot", str(exn)) from exn
    return str(path)


def _parse_environment(value: Any) -> Environment | None:
    """The ``environment`` list, or None."""
    if value is None:
        return None
    try:
        return environment_from_list(value)
    except InvalidInputError as exn:
        raise ScenarioError(exn.field, exn.reason) from exn


def _parse_com_ball(value: Any) -> ComBall | None:
    """``{"center": [x, y, z], "radius": r}`` [m], or None."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ScenarioError("com_ball", "expected an object")
    extra = set(value) - {"center", "radius"}
    if extra:
        raise ScenarioError(f"com_ball.{sorted(extra)[0]}", "unknown key")
    for key in ("center", "radius"):
        if key not in value:
            raise ScenarioError(f"com_ball.{key}", "missing")
    return ComBall(
        _vector3(value["center"], "com_ball.center"),
        _number(value["radius"], "com_ball.radius", positive=True),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario JSON file.

    Args:
        path: File path.

    Returns:
        The scenario, named after the file stem unless it has a name.

    Raises:
        ScenarioError: If the file cannot be read or decoded (key
            ``"<file>"``, the reason naming the file: missing, a
            directory, not UTF-8, invalid or too deeply nested JSON, NaN
            literals, numbers beyond the double range; see
            :func:`robust_region.files.read_json`), or is malformed.
    """
    path = scenario_file(path)
    try:
        data = read_json(path)
    except FormatError as exn:
        raise ScenarioError("<file>", str(exn)) from exn
    return parse_scenario(data, name=path.stem, base_directory=path.parent)
