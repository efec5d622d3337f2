"""Catalog of the humanoids we load from example-robot-data 6.x.

example-robot-data 6 ships URDF, SRDF and meshes but no Python loader, so
this module describes, for each robot, which files to load and which
frames carry its contact surfaces. :mod:`robots.loader` turns a
:class:`RobotDescription` into a :class:`robots.loader.RobotModel`.

Hand contacts (all robots) are *point* contacts at the tip of the hand
(fingers included, at the reference posture) along its distal axis, the
axis pointing from the wrist towards the fingers: the frame and the axis
(expressed in that frame) are listed here and were checked against the
forearm direction (elbow to wrist) at the neutral posture
(``tests/test_robots.py`` checks it again).

Planar faces (all robots, see :func:`robots.surfaces.planar_surface`) are
listed as :class:`FaceSpec`: a link frame, the direction the face looks at
in that frame (*outward*, from the robot to the environment; the surface
z axis is its opposite), the direction of the rectangle's length, and the
largest rectangle. They are built at the reference posture.

* **Palms** (``left_palm``, ``right_palm``): the side the fingers curl
  towards and the thumb (or talos's single finger) is on; with the arms
  hanging it faces the thigh (talos, g1). The supporting plane also
  supports the fingers, so on the three robots it rests on the curled
  fingers or the thumb and the contact rectangle is small (1-2 cm).
* **Forearms** (``left_forearm``, ``right_forearm``): the forearm link's
  face looking the same way as the palm when the wrist joints are at
  zero, i.e. the underside when leaning on the forearms palms down.
* **Knees** (``left_knee``, ``right_knee``): the front (+x) of the shin
  link, restricted to a band just below the knee joint along the shin.

* **Grasps** (``left_grasp``, ``right_grasp``, talos): the hand closed on
  a bar, listed as :class:`GraspSpec` (see
  :func:`robots.surfaces.grasp_surface`): the bar axis through the
  hand, its radius, and the approach direction (bar to palm). talos's
  gripper encloses a bar of 4.5 cm radius between its inner links (on
  top) and its three fingertips (on both sides), open below. g1 and
  romeo have no catalog grasp: g1's rubber hand has no collision
  geometry to measure, and at romeo's reference finger angles a bar
  under the palm touches only the palm (the fingers and thumb stay 15 mm
  or more away), which is no grasp. A scenario can still give an inline
  ``"grasp"`` surface.

Robots outside the catalog are described by a file read by
:func:`robots.load_robot_description`, e.g. ``robots/descriptions/icub.json``
for iCub, whose COLLADA meshes are ``Y_UP`` and load misplaced by 90 degrees
unless corrected (:mod:`robots.collada`, applied to every robot).
"""

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from .exceptions import UnknownRobotError


@dataclass(frozen=True)
class FootSpec:
    """Where a foot contact surface is attached.

    The surface points are measured from the collision geometry attached to
    the frame's parent joint (see :func:`robots.surfaces.foot_surface`).

    Attributes:
        name: Surface name, ``"left_foot"`` or ``"right_foot"``.
        frame: Pinocchio frame whose z axis is the sole normal (pointing
            up when the robot stands on flat ground).
    """

    name: str
    frame: str


@dataclass(frozen=True)
class HandSpec:
    """Where a hand contact point is attached.

    Attributes:
        name: Surface name, ``"left_hand"`` or ``"right_hand"``.
        frame: Pinocchio frame the contact is attached to.
        distal_axis: Unit axis of ``frame`` pointing from the wrist towards
            the fingers, one of the frame's signed axes, e.g. ``(1, 0, 0)``.
    """

    name: str
    frame: str
    distal_axis: tuple[float, float, float]


@dataclass(frozen=True)
class FaceSpec:
    """Where a planar contact face (palm, forearm, knee) is attached.

    See :func:`robots.surfaces.planar_surface` for the construction.

    Attributes:
        name: Surface name, e.g. ``"left_palm"``.
        frame: Pinocchio frame of the link carrying the face.
        outward_axis: Direction the face looks at, from the link towards the
            environment, in ``frame``; the surface z axis is its opposite.
        length_axis: Direction of the contact rectangle's length (surface x
            axis) in ``frame``.
        size: Largest length and width of the contact rectangle [m].
        descendants: Also support the links below ``frame`` (fingers).
        region: Bounds [m] on the coordinate along ``length_axis`` (from
            ``frame``'s origin) of the part of the face the rectangle is
            taken from, or None for the whole face.
    """

    name: str
    frame: str
    outward_axis: tuple[float, float, float]
    length_axis: tuple[float, float, float]
    size: tuple[float, float]
    descendants: bool = False
    region: tuple[float, float] | None = None


@dataclass(frozen=True)
class GraspSpec:
    """Where a hand grasps a bar (see :func:`robots.surfaces.grasp_surface`).

    Attributes:
        name: Surface name, e.g. ``"right_grasp"``.
        frame: Pinocchio frame of the hand.
        center: Point of the bar axis in ``frame`` [m].
        axis: Bar direction in ``frame`` (surface x axis).
        approach: Direction from the bar towards the palm in ``frame``
            (surface z axis).
        radius: Bar radius [m].
    """

    name: str
    frame: str
    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    approach: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class RobotDescription:
    """Files and contact frames of a humanoid.

    Catalog robots are listed in this module; other robots are described
    by a JSON or TOML file (:func:`robots.load_robot_description`) or built
    in code. :mod:`robots.loader` resolves the file locations
    (:func:`robots.loader.resolve_files`):

    * ``urdf`` and ``srdf`` are absolute paths, ``package://<package>/...``
      URIs looked up in ``package_dirs`` (else in example-robot-data's
      ``share`` directory), or paths relative to ``base_directory`` (else to
      example-robot-data's ``robots/`` directory, as in the catalog);
    * with ``robot_descriptions`` set, ``urdf=None`` stands for the module's
      ``URDF_PATH`` (see :mod:`robots.robot_descriptions_`).

    Attributes:
        name: Robot name, e.g. ``"talos"``.
        urdf: URDF location (see above), or None to take it from the
            ``robot_descriptions`` module.
        srdf: SRDF location, or None when the robot has no SRDF (then
            collision pairs are pruned from adjacency and contacts at the
            reference posture, as for an SRDF disabling no pair).
        feet: Left and right foot surfaces.
        hands: Left and right hand contacts.
        palms: Left and right palm faces.
        forearms: Left and right forearm faces.
        knees: Left and right knee faces (front of the shin).
        grasps: Bar grasps of the hands (none by default).
        standing_joints: Joint angles [rad] of a standing posture to build
            when the SRDF has no ``half_sitting``; unlisted joints are at 0
            moved into their limits. The base placement is then computed so
            both soles lie flat on z = 0, the feet pointing along +x.
        postures: More named postures, as joint angles [rad], built like
            ``standing_joints``.
        package_dirs: Directories ``package://`` URIs are looked up in,
            absolute or relative to ``base_directory``; empty for the
            default (the URDF's parent directories, then example-robot-data's
            ``share`` directory).
        base_directory: Directory relative paths start from (the directory
            of the description file), or None for example-robot-data's
            ``robots/`` directory.
        robot_descriptions: Name of a ``robot_descriptions`` module (e.g.
            ``"icub_description"``) providing the URDF and package paths, or
            None.
        ignore_up_axis: Links whose COLLADA meshes are used as loaded, their
            ``up_axis`` ignored (see :mod:`robots.collada`), because their
            URDF origin already compensates it.
        source: The description file, or None (catalog, or built in code).
    """

    name: str
    urdf: str | None
    srdf: str | None
    feet: tuple[FootSpec, FootSpec]
    hands: tuple[HandSpec, HandSpec]
    palms: tuple[FaceSpec, ...] = ()
    forearms: tuple[FaceSpec, ...] = ()
    knees: tuple[FaceSpec, ...] = ()
    grasps: tuple[GraspSpec, ...] = ()
    standing_joints: Mapping[str, float] = field(
        default_factory=lambda: MappingProxyType({})
    )
    postures: Mapping[str, Mapping[str, float]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    package_dirs: tuple[str, ...] = ()
    base_directory: str | None = None
    robot_descriptions: str | None = None
    ignore_up_axis: tuple[str, ...] = ()
    source: str | None = None

    @property
    def faces(self) -> tuple[FaceSpec, ...]:
        """All planar faces: palms, forearms and knees."""
        return self.palms + self.forearms + self.knees

    def keyed_specs(
        self,
    ) -> tuple[tuple[str, FootSpec | HandSpec | FaceSpec | GraspSpec], ...]:
        """Every surface spec with its description-file key.

        Returns:
            ``(key, spec)`` pairs, e.g. ``("feet.left", FootSpec(...))``:
            feet, hands, palms, forearms, knees, then grasps.
        """
        groups: tuple[
            tuple[str, tuple[FootSpec | HandSpec | FaceSpec | GraspSpec, ...]],
            ...,
        ] = (
            ("feet", self.feet),
            ("hands", self.hands),
            ("palms", self.palms),
            ("forearms", self.forearms),
            ("knees", self.knees),
            ("grasps", self.grasps),
        )
        return tuple(
            (f"{group}.{_side(index)}", spec)
            for group, specs in groups
            for index, spec in enumerate(specs)
        )

    @property
    def urdf_relpath(self) -> str | None:
        """The URDF location as written (alias of :attr:`urdf`)."""
        return self.urdf

    @property
    def srdf_relpath(self) -> str | None:
        """The SRDF location as written (alias of :attr:`srdf`)."""
        return self.srdf

    def key(self) -> tuple[object, ...]:
        """Hashable value of the description's content (mappings sorted).

        ``base_directory`` and ``source`` are left out: where relative
        paths lead is told by the resolved files
        (:func:`robots.loader.resolve_files`), which
        :func:`robots.load_robot` caches on together with this key.

        Returns:
            A tuple equal for descriptions of equal content.
        """
        return (
            self.name,
            self.urdf,
            self.srdf,
            self.feet,
            self.hands,
            self.faces,
            self.grasps,
            tuple(sorted(self.standing_joints.items())),
            tuple(
                (name, tuple(sorted(joints.items())))
                for name, joints in sorted(self.postures.items())
            ),
            self.package_dirs,
            self.robot_descriptions,
            self.ignore_up_axis,
        )


def _side(index: int) -> str:
    """Description-file key of the ``index``-th spec of a pair."""
    return ("left", "right")[index] if index < 2 else str(index)


#: Largest contact rectangles (length, width) [m]; the geometry may make
#: them smaller.
_PALM_SIZE = (0.05, 0.04)
_FOREARM_SIZE = (0.08, 0.04)
_KNEE_SIZE = (0.06, 0.04)

#: The knee rectangle is taken from the top of the shin: this band [m]
#: below the knee joint, along the shin.
_KNEE_REGION = (0.0, 0.12)

#: Default (size, region) of each kind of face of a description file.
FACE_DEFAULTS: Mapping[
    str, tuple[tuple[float, float], tuple[float, float] | None]
] = MappingProxyType(
    {
        "palm": (_PALM_SIZE, None),
        "forearm": (_FOREARM_SIZE, None),
        "knee": (_KNEE_SIZE, _KNEE_REGION),
    }
)

#: talos's grasp: the bar axis point in the gripper frame [m] and the
#: radius [m] of the bar the gripper encloses.
_TALOS_GRASP_CENTER = (0.0, 0.0, -0.1375)
_TALOS_GRASP_RADIUS = 0.045

_UP = (0.0, 0.0, 1.0)
_DOWN = (0.0, 0.0, -1.0)
_FORWARD = (1.0, 0.0, 0.0)
_PLUS_Y = (0.0, 1.0, 0.0)
_MINUS_Y = (0.0, -1.0, 0.0)


def _knees(left: str, right: str) -> tuple[FaceSpec, FaceSpec]:
    """Knee faces on shin links whose x axis is forward, z up the shin."""
    return (
        FaceSpec(
            "left_knee", left, _FORWARD, _DOWN, _KNEE_SIZE, region=_KNEE_REGION
        ),
        FaceSpec(
            "right_knee",
            right,
            _FORWARD,
            _DOWN,
            _KNEE_SIZE,
            region=_KNEE_REGION,
        ),
    )


# g1 has no SRDF: a slight knee bend keeps the knees away from their limit
# (hip pitch + knee + ankle pitch = 0 keeps the feet parallel to the
# pelvis), and shoulder roll / elbow flexion keep the hands off the thighs.
_G1_STANDING = MappingProxyType(
    {
        "left_hip_pitch_joint": -0.2,
        "left_knee_joint": 0.4,
        "left_ankle_pitch_joint": -0.2,
        "right_hip_pitch_joint": -0.2,
        "right_knee_joint": 0.4,
        "right_ankle_pitch_joint": -0.2,
        "left_shoulder_roll_joint": 0.25,
        "right_shoulder_roll_joint": -0.25,
        "left_elbow_joint": 0.6,
        "right_elbow_joint": 0.6,
    }
)

_CATALOG: Mapping[str, RobotDescription] = MappingProxyType(
    {
        "g1": RobotDescription(
            name="g1",
            urdf="g1_description/urdf/g1_29dof_rev_1_0.urdf",
            srdf=None,
            # No sole frame: the sole is the plane under the four contact
            # spheres of the ankle roll link.
            feet=(
                FootSpec("left_foot", "left_ankle_roll_link"),
                FootSpec("right_foot", "right_ankle_roll_link"),
            ),
            # The rubber hand frame is the wrist flange; the rubber hand
            # itself only has visual geometry, extending along +x.
            hands=(
                HandSpec("left_hand", "left_rubber_hand", (1.0, 0.0, 0.0)),
                HandSpec("right_hand", "right_rubber_hand", (1.0, 0.0, 0.0)),
            ),
            # The rubber hand (visual geometry only) extends along +x with
            # the thumb on +z; its fingers curl towards -y (left hand) and
            # +y (right hand, mirrored): that is the palm side, facing the
            # thigh with the arm hanging.
            palms=(
                FaceSpec(
                    "left_palm",
                    "left_rubber_hand",
                    _MINUS_Y,
                    _FORWARD,
                    _PALM_SIZE,
                    descendants=True,
                ),
                FaceSpec(
                    "right_palm",
                    "right_rubber_hand",
                    _PLUS_Y,
                    _FORWARD,
                    _PALM_SIZE,
                    descendants=True,
                ),
            ),
            # The elbow link is the forearm, elbow to wrist along +x; the
            # palm's side at zero wrist angles is -y (left), +y (right).
            forearms=(
                FaceSpec(
                    "left_forearm",
                    "left_elbow_link",
                    _MINUS_Y,
                    _FORWARD,
                    _FOREARM_SIZE,
                ),
                FaceSpec(
                    "right_forearm",
                    "right_elbow_link",
                    _PLUS_Y,
                    _FORWARD,
                    _FOREARM_SIZE,
                ),
            ),
            knees=_knees("left_knee_link", "right_knee_link"),
            standing_joints=_G1_STANDING,
        ),
        "romeo": RobotDescription(
            name="romeo",
            urdf="romeo_description/urdf/romeo.urdf",
            srdf="romeo_description/srdf/romeo.srdf",
            feet=(
                FootSpec("left_foot", "l_sole"),
                FootSpec("right_foot", "r_sole"),
            ),
            hands=(
                HandSpec("left_hand", "l_gripper", (1.0, 0.0, 0.0)),
                HandSpec("right_hand", "r_gripper", (1.0, 0.0, 0.0)),
            ),
            # The hand body (l_wrist / r_wrist) is a flat paddle along +x;
            # the fingers curl towards -z and the thumb hangs on -z, on both
            # hands (not mirrored): the palm is the -z side.
            palms=(
                FaceSpec(
                    "left_palm",
                    "l_wrist",
                    _DOWN,
                    _FORWARD,
                    _PALM_SIZE,
                    descendants=True,
                ),
                FaceSpec(
                    "right_palm",
                    "r_wrist",
                    _DOWN,
                    _FORWARD,
                    _PALM_SIZE,
                    descendants=True,
                ),
            ),
            # The elbow yaw link is the forearm, elbow to wrist along +x; the
            # palm's side at zero wrist angles is its -z side.
            forearms=(
                FaceSpec(
                    "left_forearm",
                    "LElbowYawLink",
                    _DOWN,
                    _FORWARD,
                    _FOREARM_SIZE,
                ),
                FaceSpec(
                    "right_forearm",
                    "RElbowYawLink",
                    _DOWN,
                    _FORWARD,
                    _FOREARM_SIZE,
                ),
            ),
            knees=_knees("LKneePitchLink", "RKneePitchLink"),
        ),
        "talos": RobotDescription(
            name="talos",
            urdf="talos_data/robots/talos_reduced.urdf",
            srdf="talos_data/srdf/talos.srdf",
            feet=(
                FootSpec("left_foot", "left_sole_link"),
                FootSpec("right_foot", "right_sole_link"),
            ),
            # The gripper hangs along -z of the last arm link.
            hands=(
                HandSpec(
                    "left_hand", "gripper_left_base_link", (0.0, 0.0, -1.0)
                ),
                HandSpec(
                    "right_hand", "gripper_right_base_link", (0.0, 0.0, -1.0)
                ),
            ),
            # The gripper hangs along -z; its two coupled fingers are on +y
            # and close towards -y, where the single (thumb-like) finger is.
            # The right gripper frame is the left one turned by 180 degrees
            # about z, so on both hands -y is the medial side (towards the
            # thigh with the arm hanging): the palm. The broad flat sides
            # are +-x (front and back of the hand), not used as palms.
            palms=(
                FaceSpec(
                    "left_palm",
                    "gripper_left_base_link",
                    _MINUS_Y,
                    _DOWN,
                    _PALM_SIZE,
                    descendants=True,
                ),
                FaceSpec(
                    "right_palm",
                    "gripper_right_base_link",
                    _MINUS_Y,
                    _DOWN,
                    _PALM_SIZE,
                    descendants=True,
                ),
            ),
            # arm_*_5_link is the forearm: its frame is at the wrist and it
            # extends along +z to the elbow. At zero wrist angles the palm
            # side is -y (left) and +y (right) of this frame.
            forearms=(
                FaceSpec(
                    "left_forearm",
                    "arm_left_5_link",
                    _MINUS_Y,
                    _DOWN,
                    _FOREARM_SIZE,
                ),
                FaceSpec(
                    "right_forearm",
                    "arm_right_5_link",
                    _PLUS_Y,
                    _DOWN,
                    _FOREARM_SIZE,
                ),
            ),
            knees=_knees("leg_left_4_link", "leg_right_4_link"),
            # The bar runs along x (through the broad sides), 13.75 cm
            # down the gripper: the inner links rest on it from above
            # (+z, the approach) and the fingertips hold it on both sides
            # (+-y), 1-3 mm away (measured on the hulls at half_sitting).
            grasps=(
                GraspSpec(
                    "left_grasp",
                    "gripper_left_base_link",
                    _TALOS_GRASP_CENTER,
                    _FORWARD,
                    _UP,
                    _TALOS_GRASP_RADIUS,
                ),
                GraspSpec(
                    "right_grasp",
                    "gripper_right_base_link",
                    _TALOS_GRASP_CENTER,
                    _FORWARD,
                    _UP,
                    _TALOS_GRASP_RADIUS,
                ),
            ),
        ),
    }
)


def list_robots() -> tuple[str, ...]:
    """List the names of the catalog robots.

    Returns:
        Sorted robot names, valid arguments of :func:`robots.load_robot`.
    """
    return tuple(sorted(_CATALOG))


def get_description(name: str) -> RobotDescription:
    """Get the description of a catalog robot.

    Args:
        name: Robot name, one of :func:`list_robots`.

    Returns:
        The robot's description.

    Raises:
        UnknownRobotError: If ``name`` is not in the catalog.
    """
    try:
        return _CATALOG[name]
    except KeyError:
        raise UnknownRobotError(name, _CATALOG) from None
