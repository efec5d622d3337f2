"""Catalog of the humanoids we load from example-robot-data 6.x.

example-robot-data 6 ships URDF, SRDF and meshes but no Python loader, so
this module describes, for each robot, which files to load and which
frames carry its contact surfaces. :mod:`robots.loader` turns a
:class:`RobotDescription` into a :class:`robots.loader.RobotModel`.

Hand contacts (all robots) are *point* contacts at the tip of the rigid
hand along its distal axis, the axis pointing from the wrist towards the
fingers: the frame and the axis (expressed in that frame) are listed here
and were checked against the forearm direction (elbow to wrist) at the
neutral posture (``tests/test_robots.py`` checks it again). Forearms are
not modelled as contacts.

icub is not in the catalog: its collision meshes (``icub_simple_collision_*``
COLLADA files) load misplaced in Pinocchio/coal (thighs horizontal, feet
turned by 90 degrees, lower legs overlapping by 7 cm at ``half_sitting``),
so neither its sole surfaces nor its collision pairs can be trusted.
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
class RobotDescription:
    """Files and contact frames of one catalog robot.

    Attributes:
        name: Catalog name, e.g. ``"talos"``.
        urdf_relpath: URDF path relative to example-robot-data's ``robots/``
            directory.
        srdf_relpath: SRDF path relative to the same directory, or None when
            the robot has no SRDF (then collision pairs are pruned from
            adjacency and contacts at the reference posture).
        feet: Left and right foot surfaces.
        hands: Left and right hand contacts.
        standing_joints: Joint angles [rad] of a standing posture to build
            when the SRDF has no ``half_sitting``; unlisted joints are at 0.
            The base placement is then computed so both soles lie flat on
            z = 0.
    """

    name: str
    urdf_relpath: str
    srdf_relpath: str | None
    feet: tuple[FootSpec, FootSpec]
    hands: tuple[HandSpec, HandSpec]
    standing_joints: Mapping[str, float] = field(
        default_factory=lambda: MappingProxyType({})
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
            urdf_relpath="g1_description/urdf/g1_29dof_rev_1_0.urdf",
            srdf_relpath=None,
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
            standing_joints=_G1_STANDING,
        ),
        "romeo": RobotDescription(
            name="romeo",
            urdf_relpath="romeo_description/urdf/romeo.urdf",
            srdf_relpath="romeo_description/srdf/romeo.srdf",
            feet=(
                FootSpec("left_foot", "l_sole"),
                FootSpec("right_foot", "r_sole"),
            ),
            hands=(
                HandSpec("left_hand", "l_gripper", (1.0, 0.0, 0.0)),
                HandSpec("right_hand", "r_gripper", (1.0, 0.0, 0.0)),
            ),
        ),
        "talos": RobotDescription(
            name="talos",
            urdf_relpath="talos_data/robots/talos_reduced.urdf",
            srdf_relpath="talos_data/srdf/talos.srdf",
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
