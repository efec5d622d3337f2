"""Robot descriptions from JSON or TOML files: any URDF humanoid.

A description file names the robot's URDF (and SRDF) and the frames of its
contact surfaces, the fields of :class:`robots.catalog.RobotDescription`::

    {
      "name": "icub",
      "urdf": "package://example-robot-data/robots/icub_description/robots/icub_reduced.urdf",
      "srdf": "package://example-robot-data/robots/icub_description/srdf/icub.srdf",
      "ignore_up_axis": ["r_shoulder_1"],
      "feet": {"left": {"frame": "l_sole"}, "right": {"frame": "r_sole"}},
      "hands": {
        "left": {"frame": "l_hand", "distal_axis": [1, 0, 0]},
        "right": {"frame": "r_hand", "distal_axis": [1, 0, 0]}
      },
      "knees": {
        "left": {"frame": "l_lower_leg", "outward_axis": [0, 1, 0],
                 "length_axis": [-1, 0, 0]},
        "right": {"frame": "r_lower_leg", "outward_axis": [0, 1, 0],
                  "length_axis": [-1, 0, 0]}
      },
      "standing_joints": {"l_knee": -0.1745, "r_knee": -0.1745},
      "postures": {"crouching": {"l_knee": -0.6, "r_knee": -0.6}}
    }

(an excerpt of ``robots/descriptions/icub.json``).

Keys (unknown keys are errors; ``"comment"`` takes any text):

* ``name`` (required): ``[A-Za-z0-9][A-Za-z0-9_.-]*``, used in cache file
  names.
* ``urdf`` (required unless ``robot_descriptions``) and ``srdf``
  (optional): an absolute path, a ``package://<package>/<path>`` URI
  (looked up in ``package_dirs``, else in example-robot-data's ``share``
  directory, so files of example-robot-data are portable across
  machines), or a path relative to the description file.
* ``package_dirs`` (optional): directories ``package://`` URIs of the URDF
  (meshes) are looked up in, relative to the description file; default:
  the URDF's parent directories, then example-robot-data's ``share``.
* ``robot_descriptions`` (optional, instead of ``urdf``): a module of the
  optional ``robot_descriptions`` package, e.g. ``"icub_description"``,
  providing the URDF and package directories.
* ``feet`` and ``hands`` (required), ``palms``, ``forearms`` and ``knees``
  (optional): objects with a ``left`` and a ``right`` entry, each with a
  ``frame`` and an optional ``name`` (default ``left_foot``,
  ``right_hand``, ...). Hands also take ``distal_axis``, the signed frame
  axis from the wrist to the fingers (:class:`~robots.catalog.HandSpec`);
  faces take ``outward_axis`` and ``length_axis`` (3 numbers each), and
  optionally ``size`` ([length, width] in [m], default the catalog's size
  for the kind), ``descendants`` (bool) and ``region`` ([lower, upper] in
  [m] or null; knees default to the catalog's band below the knee), as
  :class:`~robots.catalog.FaceSpec`.
* ``grasps`` (optional): bar grasps of the hands, an object with a
  ``left`` and a ``right`` entry, each with a ``frame`` (the hand),
  ``center`` (a point of the bar axis in the frame [m]), ``axis`` (the
  bar direction), ``approach`` (from the bar towards the palm, not
  parallel to ``axis``), ``radius`` (the bar radius [m] > 0) and an
  optional ``name`` (default ``left_grasp``, ``right_grasp``), as
  :class:`~robots.catalog.GraspSpec`; the contact points are measured on
  the hand's hulls at the reference posture
  (:func:`robots.surfaces.grasp_surface`), and a bar no hull comes near
  is an error when the robot is loaded.
* ``standing_joints`` (optional): joint angles [rad] of the reference
  posture ``half_sitting`` when the SRDF has none.
* ``postures`` (optional): more named postures, each an object of joint
  angles [rad]; the base is placed so both soles are flat on z = 0.
* ``ignore_up_axis`` (optional): links whose COLLADA meshes are used as
  loaded, their ``up_axis`` ignored (:mod:`robots.collada`), for URDF
  origins that already compensate it.

Frame and joint names are checked when the robot is loaded
(:class:`~robots.exceptions.UnknownFrameError`,
:class:`~robots.exceptions.UnknownJointError`); everything else is checked
here and raises :class:`~robots.exceptions.InvalidRobotDescriptionError`
naming the key and the value.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .catalog import (
    FACE_DEFAULTS,
    FaceSpec,
    FootSpec,
    GraspSpec,
    HandSpec,
    RobotDescription,
)
from .exceptions import (
    InvalidRobotDescriptionError,
    InvalidSurfaceError,
    MissingDependencyError,
)
from .surfaces import face_rotation

#: Directory of the description files shipped with the package.
DESCRIPTIONS_DIRECTORY = Path(__file__).parent / "descriptions"

#: File suffixes :func:`load_robot_description` reads.
DESCRIPTION_SUFFIXES = (".json", ".toml")

_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

_KEYS = {
    "name",
    "urdf",
    "srdf",
    "package_dirs",
    "robot_descriptions",
    "feet",
    "hands",
    "palms",
    "forearms",
    "knees",
    "grasps",
    "standing_joints",
    "postures",
    "ignore_up_axis",
    "comment",
}
_SIDES = ("left", "right")
_FOOT_KEYS = {"name", "frame"}
_HAND_KEYS = {"name", "frame", "distal_axis"}
_FACE_KEYS = {
    "name",
    "frame",
    "outward_axis",
    "length_axis",
    "size",
    "descendants",
    "region",
}
_FACE_KINDS = {"palms": "palm", "forearms": "forearm", "knees": "knee"}
_GRASP_KEYS = {"name", "frame", "center", "axis", "approach", "radius"}


class _Parser:
    """Validation helpers that know the description file (for errors)."""

    def __init__(self, source: str | None) -> None:
        self.source = source

    def error(
        self, key: str, value: object, expected: str
    ) -> InvalidRobotDescriptionError:
        """Build the exception for an invalid value."""
        return InvalidRobotDescriptionError(key, value, expected, self.source)

    def object(
        self,
        value: Any,
        key: str,
        allowed: set[str],
        required: tuple[str, ...] = (),
    ) -> Mapping[str, Any]:
        """A JSON object with only allowed keys and all required ones."""
        if not isinstance(value, Mapping):
            raise self.error(key, value, "an object")
        for name in value:
            if name not in allowed:
                raise self.error(
                    _join(key, str(name)),
                    value[name],
                    "no such key; valid keys are "
                    + ", ".join(repr(k) for k in sorted(allowed)),
                )
        for name in required:
            if name not in value:
                raise self.error(_join(key, name), None, "a value (missing)")
        return value

    def string(self, value: Any, key: str) -> str:
        """A non-empty string."""
        if not isinstance(value, str) or not value:
            raise self.error(key, value, "a non-empty string")
        return value

    def number(self, value: Any, key: str, positive: bool = False) -> float:
        """A finite number (booleans rejected), optionally > 0."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, value, "a number")
        if not math.isfinite(value):
            raise self.error(key, value, "a finite number")
        if positive and value <= 0:
            raise self.error(key, value, "a number > 0")
        return float(value)

    def numbers(
        self, value: Any, key: str, count: int, positive: bool = False
    ) -> tuple[float, ...]:
        """A list of ``count`` finite numbers."""
        if not isinstance(value, (list, tuple)) or len(value) != count:
            raise self.error(key, value, f"a list of {count} numbers")
        return tuple(
            self.number(v, f"{key}[{i}]", positive)
            for i, v in enumerate(value)
        )

    def boolean(self, value: Any, key: str) -> bool:
        """A JSON boolean."""
        if not isinstance(value, bool):
            raise self.error(key, value, "true or false")
        return value

    def joints(self, value: Any, key: str) -> Mapping[str, float]:
        """An object of joint angles [rad]."""
        if not isinstance(value, Mapping):
            raise self.error(key, value, "an object of joint angles [rad]")
        return MappingProxyType(
            {
                self.string(joint, f"{key} (joint name)"): self.number(
                    angle, _join(key, str(joint))
                )
                for joint, angle in value.items()
            }
        )

    def pair(self, value: Any, key: str) -> tuple[Any, ...]:
        """The entries of a ``{"left": ..., "right": ...}`` object."""
        sides = self.object(value, key, set(_SIDES), _SIDES)
        return tuple(sides[side] for side in _SIDES)

    def foot(self, value: Any, key: str, side: str) -> FootSpec:
        """A foot entry."""
        value = self.object(value, key, _FOOT_KEYS, ("frame",))
        return FootSpec(
            name=self.string(value.get("name", f"{side}_foot"), f"{key}.name"),
            frame=self.string(value["frame"], f"{key}.frame"),
        )

    def hand(self, value: Any, key: str, side: str) -> HandSpec:
        """A hand entry, with a signed unit distal axis."""
        value = self.object(value, key, _HAND_KEYS, ("frame", "distal_axis"))
        axis_key = f"{key}.distal_axis"
        axis = self.numbers(value["distal_axis"], axis_key, 3)
        nonzero = [a for a in axis if a != 0.0]
        if len(nonzero) != 1 or abs(nonzero[0]) != 1.0:
            raise self.error(
                axis_key,
                value["distal_axis"],
                "a signed unit axis of the frame: [+-1, 0, 0], [0, +-1, 0] "
                "or [0, 0, +-1]",
            )
        x, y, z = axis
        return HandSpec(
            name=self.string(value.get("name", f"{side}_hand"), f"{key}.name"),
            frame=self.string(value["frame"], f"{key}.frame"),
            distal_axis=(x, y, z),
        )

    def face(self, value: Any, key: str, side: str, kind: str) -> FaceSpec:
        """A palm, forearm or knee entry."""
        value = self.object(
            value, key, _FACE_KEYS, ("frame", "outward_axis", "length_axis")
        )
        name = self.string(value.get("name", f"{side}_{kind}"), f"{key}.name")
        outward = self.numbers(value["outward_axis"], f"{key}.outward_axis", 3)
        length = self.numbers(value["length_axis"], f"{key}.length_axis", 3)
        try:
            face_rotation(outward, length, name)
        except InvalidSurfaceError as exn:
            field = exn.field
            raise self.error(
                f"{key}.{field}", value[field], exn.expected
            ) from exn
        default_size, default_region = FACE_DEFAULTS[kind]
        size = (
            self.numbers(value["size"], f"{key}.size", 2, positive=True)
            if "size" in value
            else default_size
        )
        region = value.get("region", default_region)
        if region is not None:
            region = self.numbers(region, f"{key}.region", 2)
            if not region[0] < region[1]:
                raise self.error(
                    f"{key}.region", value["region"], "[lower, upper] [m]"
                )
        return FaceSpec(
            name=name,
            frame=self.string(value["frame"], f"{key}.frame"),
            outward_axis=_vector3(outward),
            length_axis=_vector3(length),
            size=(size[0], size[1]),
            descendants=self.boolean(
                value.get("descendants", False), f"{key}.descendants"
            ),
            region=None if region is None else (region[0], region[1]),
        )

    def grasp(self, value: Any, key: str, side: str) -> GraspSpec:
        """A bar grasp entry: a bar axis and radius in a hand frame."""
        value = self.object(
            value,
            key,
            _GRASP_KEYS,
            ("frame", "center", "axis", "approach", "radius"),
        )
        center = self.numbers(value["center"], f"{key}.center", 3)
        axis = self.numbers(value["axis"], f"{key}.axis", 3)
        approach = self.numbers(value["approach"], f"{key}.approach", 3)
        for field, vector in (("axis", axis), ("approach", approach)):
            if math.hypot(*vector) < 1e-12:
                raise self.error(
                    f"{key}.{field}", value[field], "a non-zero direction"
                )
        unit_axis = [a / math.hypot(*axis) for a in axis]
        along = sum(a * b for a, b in zip(unit_axis, approach, strict=True))
        if (
            math.hypot(*approach) ** 2 - along**2
            < 1e-12 * math.hypot(*approach) ** 2
        ):
            raise self.error(
                f"{key}.approach",
                value["approach"],
                f"a direction not parallel to axis {list(axis)}",
            )
        return GraspSpec(
            name=self.string(
                value.get("name", f"{side}_grasp"), f"{key}.name"
            ),
            frame=self.string(value["frame"], f"{key}.frame"),
            center=_vector3(center),
            axis=_vector3(axis),
            approach=_vector3(approach),
            radius=self.number(value["radius"], f"{key}.radius", True),
        )


def _join(key: str, name: str) -> str:
    """Dotted key path."""
    return f"{key}.{name}" if key else name


def _vector3(values: tuple[float, ...]) -> tuple[float, float, float]:
    """A 3-tuple (for the type checker)."""
    x, y, z = values
    return (x, y, z)


def parse_robot_description(
    data: Any,
    *,
    base_directory: str | Path | None = None,
    source: str | None = None,
) -> RobotDescription:
    """Validate a decoded description document.

    Args:
        data: The decoded JSON (or TOML) object.
        base_directory: Directory relative paths start from; None for the
            current working directory.
        source: The file the document comes from, for error messages.

    Returns:
        The description; its frames and joints are checked when loaded.

    Raises:
        InvalidRobotDescriptionError: Naming the first offending key.
    """
    parser = _Parser(source)
    if not isinstance(data, Mapping):
        raise parser.error("<root>", data, "an object")
    document = parser.object(data, "", _KEYS, ("name", "feet", "hands"))
    name = parser.string(document["name"], "name")
    if not _NAME_PATTERN.fullmatch(name):
        raise parser.error("name", name, "letters, digits, '_', '.', '-'")
    if "comment" in document:
        parser.string(document["comment"], "comment")
    module = document.get("robot_descriptions")
    if module is not None:
        module = parser.string(module, "robot_descriptions")
        if "urdf" in document:
            raise parser.error(
                "urdf",
                document["urdf"],
                "no value: the URDF comes from robot_descriptions "
                f"module {module!r}",
            )
        urdf = None
    elif "urdf" not in document:
        raise parser.error(
            "urdf", None, "a value (missing; or give robot_descriptions)"
        )
    else:
        urdf = parser.string(document["urdf"], "urdf")
    srdf = document.get("srdf")
    if srdf is not None:
        srdf = parser.string(srdf, "srdf")
    package_dirs = document.get("package_dirs", [])
    if not isinstance(package_dirs, list):
        raise parser.error(
            "package_dirs", package_dirs, "a list of directories"
        )
    directories = tuple(
        parser.string(d, f"package_dirs[{i}]")
        for i, d in enumerate(package_dirs)
    )

    feet = tuple(
        parser.foot(entry, f"feet.{side}", side)
        for side, entry in zip(
            _SIDES, parser.pair(document["feet"], "feet"), strict=True
        )
    )
    hands = tuple(
        parser.hand(entry, f"hands.{side}", side)
        for side, entry in zip(
            _SIDES, parser.pair(document["hands"], "hands"), strict=True
        )
    )
    faces: dict[str, tuple[FaceSpec, ...]] = {}
    for group, kind in _FACE_KINDS.items():
        if group not in document:
            faces[group] = ()
            continue
        faces[group] = tuple(
            parser.face(entry, f"{group}.{side}", side, kind)
            for side, entry in zip(
                _SIDES, parser.pair(document[group], group), strict=True
            )
        )
    grasps: tuple[GraspSpec, ...] = ()
    if "grasps" in document:
        grasps = tuple(
            parser.grasp(entry, f"grasps.{side}", side)
            for side, entry in zip(
                _SIDES, parser.pair(document["grasps"], "grasps"), strict=True
            )
        )
    standing = parser.joints(
        document.get("standing_joints", {}), "standing_joints"
    )
    postures_value = document.get("postures", {})
    if not isinstance(postures_value, Mapping):
        raise parser.error(
            "postures", postures_value, "an object of named postures"
        )
    postures = {}
    for posture, joints in postures_value.items():
        key = _join("postures", str(posture))
        if posture == "half_sitting":
            raise parser.error(
                key,
                joints,
                "another name: the reference posture half_sitting comes "
                "from the SRDF or standing_joints",
            )
        postures[parser.string(posture, key)] = parser.joints(joints, key)

    ignored = document.get("ignore_up_axis", [])
    if not isinstance(ignored, list):
        raise parser.error("ignore_up_axis", ignored, "a list of link names")
    ignore_up_axis = tuple(
        parser.string(link, f"ignore_up_axis[{i}]")
        for i, link in enumerate(ignored)
    )
    base = Path.cwd() if base_directory is None else Path(base_directory)
    description = RobotDescription(
        name=name,
        urdf=urdf,
        srdf=srdf,
        feet=(feet[0], feet[1]),
        hands=(hands[0], hands[1]),
        palms=faces["palms"],
        forearms=faces["forearms"],
        knees=faces["knees"],
        grasps=grasps,
        standing_joints=standing,
        postures=MappingProxyType(postures),
        package_dirs=directories,
        base_directory=str(base.resolve()),
        robot_descriptions=module,
        ignore_up_axis=ignore_up_axis,
        source=source,
    )
    seen: dict[str, str] = {}
    for key, spec in description.keyed_specs():
        if spec.name in seen:
            raise parser.error(
                f"{key}.name",
                spec.name,
                f"a surface name not already used by {seen[spec.name]}",
            )
        seen[spec.name] = key
    return description


def _decode(path: Path) -> Any:
    """Read and decode a JSON or TOML file (errors under key ``<file>``)."""
    source = str(path)
    if path.suffix.lower() not in DESCRIPTION_SUFFIXES:
        raise InvalidRobotDescriptionError(
            "<file>",
            source,
            "a file name ending in " + " or ".join(DESCRIPTION_SUFFIXES),
            source,
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exn:
        raise InvalidRobotDescriptionError(
            "<file>", source, f"a readable file ({exn.strerror})", source
        ) from exn
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exn:
            raise InvalidRobotDescriptionError(
                "<file>", source, f"valid JSON ({exn})", source
            ) from exn
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError as exn:
            raise MissingDependencyError(
                "tomli", f"Reading {source} on Python 3.10"
            ) from exn
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exn:
        raise InvalidRobotDescriptionError(
            "<file>", source, f"valid TOML ({exn})", source
        ) from exn


def load_robot_description(
    path: str | os.PathLike[str],
) -> RobotDescription:
    """Read and validate a robot description file.

    Args:
        path: A ``.json`` or ``.toml`` file (see the module docstring).

    Returns:
        The description, with paths relative to the file's directory.

    Raises:
        InvalidRobotDescriptionError: If the file cannot be read or decoded
            (key ``"<file>"``) or has an invalid value.
        MissingDependencyError: For a TOML file on Python 3.10 without
            ``tomli``.
    """
    path = Path(path).expanduser()
    data = _decode(path)
    return parse_robot_description(
        data, base_directory=path.resolve().parent, source=str(path)
    )


def shipped_descriptions() -> Mapping[str, Path]:
    """List the description files shipped in :data:`DESCRIPTIONS_DIRECTORY`.

    Returns:
        Description file by robot name (the file stem), sorted by name.
    """
    files = sorted(
        p
        for p in DESCRIPTIONS_DIRECTORY.glob("*")
        if p.suffix in DESCRIPTION_SUFFIXES
    )
    return MappingProxyType({p.stem: p for p in files})
