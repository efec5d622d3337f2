"""Environment obstacles, the default environment and their NLP rows."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posegen import InvalidInputError
from posegen.distances import (
    capsule_obstacle_distance,
    segment_distances,
)
from posegen.environment import (
    Bar,
    Box,
    Environment,
    HalfSpace,
    box_face_vertices,
    default_environment,
    environment_from_list,
    face_plane,
    obstacle_from_dict,
    obstacle_to_dict,
    support_face,
    support_surface_distance,
    supporting_obstacles,
)

FOOT = np.array(
    [[0.1, 0.05, 0], [-0.1, 0.05, 0], [-0.1, -0.05, 0], [0.1, -0.05, 0]]
)


def test_box_signed_distance_exact_cases():
    box = Box("b", [0, 0, 0], np.eye(3), [2, 2, 2])
    d = box.signed_distance([[0, 0, 3], [2, 2, 1], [0, 0, 0.5]])
    assert d == pytest.approx([2.0, np.sqrt(2), -0.5])


def test_segment_distances_match_brute_force():
    rng = np.random.default_rng(0)
    P0, P1, Q0, Q1 = (rng.normal(size=(100, 3)) for _ in range(4))
    # Degenerate segments (points, as sphere capsules have) too.
    Q1[:20] = Q0[:20]
    P1[20:40] = P0[20:40]
    P1[40:50], Q1[40:50] = P0[40:50], Q0[40:50]
    exact = segment_distances(P0, P1, Q0, Q1)
    s = np.linspace(0, 1, 801)
    for k in range(100):
        a = P0[k] + s[:, None] * (P1[k] - P0[k])
        b = Q0[k] + s[:, None] * (Q1[k] - Q0[k])
        brute = np.linalg.norm(a[:, None] - b[None], axis=2).min()
        assert exact[k] <= brute + 1e-12
        assert brute - exact[k] < 1e-4


@settings(max_examples=30, deadline=None)
@given(
    st.floats(-1, 1), st.floats(-1, 1), st.floats(0.6, 2), st.floats(0.01, 0.2)
)
def test_capsule_box_distance_matches_sampling(x, y, z, radius):
    box = Box("b", [0, 0, 0], pin.rpy.rpyToMatrix(0.3, 0.2, 0.1), [1, 1, 1])
    a = np.array([x, y, z])
    b = a + np.array([0.4, -0.2, 0.3])
    distance, _, _ = capsule_obstacle_distance(a, b, radius, box)
    s = np.linspace(0, 1, 2001)[:, None]
    sampled = box.signed_distance(a + s * (b - a)).min() - radius
    assert distance == pytest.approx(sampled, abs=2e-3)


def test_default_environment_floor_and_patches():
    step = pin.SE3(np.eye(3), np.array([0.2, 0.1, 0.2]))
    floor_foot = pin.SE3(np.eye(3), np.array([0.0, -0.1, 0.0]))
    env = default_environment(
        [("left_foot", step, FOOT), ("right_foot", floor_foot, FOOT)]
    )
    assert env.names() == ("floor", "left_foot_support")
    floor, patch = env.obstacles
    assert floor.offset == pytest.approx(0.0)
    # The patch's top face is the contact plane, 5 cm beyond the polygon.
    top = patch.center[2] + 0.5 * patch.size[2]
    assert top == pytest.approx(0.2)
    assert patch.size == pytest.approx([0.3, 0.2, 0.03])
    # Both feet lie on their support, within the support tolerance.
    assert supporting_obstacles(env, FOOT + step.translation) == (1,)


def test_default_environment_on_a_slope():
    rotation = pin.rpy.rpyToMatrix(0, -0.26, 0)
    placements = [
        pin.SE3(rotation, np.array([0.0, y, 0.0])) for y in (0.1, -0.1)
    ]
    env = default_environment(
        [(f"foot{k}", p, FOOT) for k, p in enumerate(placements)]
    )
    assert env.names() == ("floor", "foot0_support", "foot1_support")
    # The other foot's patch is the same slope: it supports this foot too
    # (coplanar), so the foot link is exempt from both patches.
    points = FOOT @ rotation.T + placements[1].translation
    assert {1, 2} <= set(supporting_obstacles(env, points, rotation[:, 2]))
    # Without the normal, only the patch under the foot is close enough.
    assert 1 not in supporting_obstacles(env, points)


def test_obstacle_json_round_trip():
    items = [
        {
            "type": "plane",
            "name": "f",
            "point": [0, 0, 0.1],
            "normal": [0, 0, 2],
        },
        {
            "type": "box",
            "name": "t",
            "center": [0.5, 0, 0.7],
            "rpy": [0, 0, 0.3],
            "size": [0.6, 1.0, 0.05],
        },
        {
            "type": "cylinder",
            "name": "bar",
            "a": [0, -1, 1.5],
            "b": [0, 1, 1.5],
            "radius": 0.02,
        },
    ]
    env = environment_from_list(items)
    again = environment_from_list([obstacle_to_dict(o) for o in env])
    for one, two in zip(env, again):
        assert type(one) is type(two)
        for point in ([0, 0, 0], [0.5, 0.1, 0.8], [0, 0.3, 1.52]):
            assert one.signed_distance([point]) == pytest.approx(
                two.signed_distance([point])
            )
    assert isinstance(env.obstacles[2], Bar)
    assert env.obstacles[0].normal == pytest.approx([0, 0, 1])


@pytest.mark.parametrize(
    ("item", "field"),
    [
        ({"type": "sphere", "name": "s"}, "type"),
        ({"type": "plane", "name": "f", "point": [0, 0, 0]}, "normal"),
        (
            {
                "type": "plane",
                "name": "f",
                "point": [0, 0],
                "normal": [0, 0, 1],
            },
            "point",
        ),
        (
            {
                "type": "plane",
                "name": "f",
                "point": [0, 0, 0],
                "normal": [0, 0, 0],
            },
            "normal",
        ),
        (
            {
                "type": "box",
                "name": "b",
                "center": [0, 0, 0],
                "size": [1, -1, 1],
            },
            "size",
        ),
        (
            {
                "type": "bar",
                "name": "b",
                "a": [0, 0, 0],
                "b": [1, 0, 0],
                "radius": float("nan"),
            },
            "radius",
        ),
        (
            {
                "type": "box",
                "name": "b",
                "center": [0, 0, 0],
                "size": [1, 1, 1],
                "colour": "red",
            },
            "colour",
        ),
    ],
)
def test_bad_obstacles_raise(item, field):
    with pytest.raises(InvalidInputError, match=field):
        environment_from_list([item])


def test_duplicate_names_raise():
    with pytest.raises(InvalidInputError, match="unique"):
        Environment(
            (
                HalfSpace("x", [0, 0, 0], [0, 0, 1]),
                obstacle_from_dict(
                    {
                        "type": "box",
                        "name": "x",
                        "center": [0, 0, 1],
                        "size": [1, 1, 1],
                    }
                ),
            )
        )


def test_patch_never_reaches_into_another_contact():
    """A patch is cut back towards a nearby contact that is not above it.

    Two feet side by side, one on a 10 degree roll slope: the slope's patch
    would reach 5 cm under the other sole; it stops 2 cm short of it.
    """
    tilted = pin.SE3(pin.rpy.rpyToMatrix(0.17, 0, 0), np.array([0, 0.1, 0]))
    flat = pin.SE3(np.eye(3), np.array([0.0, -0.07, 0.0]))
    env = default_environment(
        [("left", tilted, FOOT), ("right", flat, FOOT)], floor=False
    )
    left, right = env.obstacles
    right_sole = FOOT + flat.translation
    left_sole = FOOT @ tilted.rotation.T + tilted.translation
    assert np.all(left.signed_distance(right_sole) >= 0.02 - 1e-9)
    assert np.all(right.signed_distance(left_sole) >= -1e-9)
    # Away from the other contact, the patch keeps its 5 cm margin.
    far = tilted.act(np.array([0.1 + 0.049, 0.0, -0.001]))
    assert left.signed_distance(far[None])[0] < 0


ROTATED_BOX = Box(
    "b", [0.2, -0.1, 0.5], pin.rpy.rpyToMatrix(0.3, -0.2, 0.7), [0.4, 0.6, 1.0]
)


def test_box_faces_planes_and_corners():
    """Face 2a+s holds the 4 corners with sign 2s-1 on axis a, in its
    plane; the opposite corners are the box's size behind it."""
    vertices = ROTATED_BOX.vertices
    for face in range(6):
        on, off = box_face_vertices(face)
        assert sorted(on + off) == list(range(8))
        normal, offset = face_plane(ROTATED_BOX, face)
        axis, side = divmod(face, 2)
        assert normal == pytest.approx(
            (2 * side - 1) * ROTATED_BOX.rotation[:, axis]
        )
        assert vertices[list(on)] @ normal == pytest.approx([offset] * 4)
        assert vertices[list(off)] @ normal == pytest.approx(
            [offset - ROTATED_BOX.size[axis]] * 4
        )


def test_support_face_of_a_contact():
    """The face a contact lies on: the top, a side, and at an edge the
    one facing the contact normal; a half-space's only face; no face for
    a bar."""
    top = (
        ROTATED_BOX.center
        + 0.5 * ROTATED_BOX.size[2] * ROTATED_BOX.rotation[:, 2]
    )
    side = (
        ROTATED_BOX.center
        - 0.5 * ROTATED_BOX.size[0] * ROTATED_BOX.rotation[:, 0]
    )
    assert support_face(ROTATED_BOX, [top]) == 5
    assert support_face(ROTATED_BOX, [side]) == 0
    on, _ = box_face_vertices(5)
    edge = ROTATED_BOX.vertices[[k for k in on if k & 4]]  # +x edge of top
    assert support_face(ROTATED_BOX, edge, ROTATED_BOX.rotation[:, 2]) == 5
    assert support_face(ROTATED_BOX, edge, ROTATED_BOX.rotation[:, 0]) == 1
    floor = HalfSpace("f", [0, 0, 0], [0, 0, 1])
    assert support_face(floor, [[1.0, 2.0, 0.0]]) == 0
    assert (
        support_face(Bar("bar", [0, 0, 1], [1, 0, 1], 0.02), [[0, 0, 1]])
        is None
    )


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3))
def test_support_planes_contain_their_box(point):
    """A box face's plane has the whole box on its negative side: its
    distance is at most the exact signed distance everywhere, and equal
    to it above the face, within its extent."""
    p = np.array([point])
    for face in range(6):
        surface = support_surface_distance(ROTATED_BOX, face, p)[0]
        assert surface <= ROTATED_BOX.signed_distance(p)[0] + 1e-12
    local = np.array([0.1, -0.2, 0.5 + abs(point[2])])
    above = ROTATED_BOX.center + ROTATED_BOX.rotation @ local
    assert support_surface_distance(ROTATED_BOX, 5, [above])[0] == (
        pytest.approx(ROTATED_BOX.signed_distance([above])[0])
    )
    floor = HalfSpace("f", [0, 0, 0.1], [0, 0, 1])
    assert support_surface_distance(floor, None, p)[0] == pytest.approx(
        point[2] - 0.1
    )
    bar = Bar("bar", [-0.5, 0.1, 0.2], [0.6, -0.3, 0.4], 0.05)
    assert support_surface_distance(bar, None, p) == pytest.approx(
        bar.signed_distance(p)
    )


def test_bad_faces_raise():
    with pytest.raises(InvalidInputError, match="face.*0..5.*6"):
        box_face_vertices(6)
    with pytest.raises(InvalidInputError, match="face.*0..5"):
        face_plane(ROTATED_BOX, -1)
    with pytest.raises(InvalidInputError, match="face.*0..0"):
        face_plane(HalfSpace("f", [0, 0, 0], [0, 0, 1]), 1)
    with pytest.raises(InvalidInputError, match="half-space or a box"):
        face_plane(Bar("bar", [0, 0, 1], [1, 0, 1], 0.02), 0)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="box face"):
        support_surface_distance(ROTATED_BOX, None, [[0, 0, 0]])
