import numpy as np
import pytest

from robust_region.contacts import Contact
from robust_region.exceptions import InvalidInputError
from robust_region.stance import ComBall, Stance


def make(**kw):
    base = dict(
        mass=30.0,
        gravity=(0, 0, -9.81),
        contacts=[Contact((0, 0, 0), (0, 0, 2), 0.5)],
    )
    base.update(kw)
    return Stance(**base)


def test_contact_normalizes_and_freezes():
    c = Contact((1, 2, 3), (0, 0, 5), 0.4, "c")
    np.testing.assert_allclose(c.normal, [0, 0, 1])
    with pytest.raises(ValueError):
        c.position[0] = 3.0
    t = c.tangent_basis()
    np.testing.assert_allclose(t.T @ t, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(t.T @ c.normal, 0, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field, reason",
    [
        (dict(position=(0, 0, np.nan)), "contact.position", "non-finite"),
        (dict(position=(0, 0)), "contact.position", "3 numbers"),
        (dict(normal=(0, 0, 0)), "contact.normal", "zero normal"),
        (dict(normal=(np.inf, 0, 0)), "contact.normal", "non-finite"),
        (dict(friction=0.0), "contact.friction", "must be > 0"),
        (dict(friction=-1.0), "contact.friction", "must be > 0"),
        (dict(friction=np.nan), "contact.friction", "finite"),
        (dict(position="abc"), "contact.position", "numeric"),
    ],
)
def test_contact_validation(kwargs, field, reason):
    args = dict(position=(0, 0, 0), normal=(0, 0, 1), friction=0.5)
    args.update(kwargs)
    with pytest.raises(InvalidInputError) as info:
        Contact(**args)
    assert info.value.field == field
    assert field in str(info.value) and reason in str(info.value)


@pytest.mark.parametrize(
    "kwargs, field, reason",
    [
        (dict(mass=0.0), "mass", "must be > 0"),
        (dict(mass=-2.0), "mass", "must be > 0"),
        (dict(mass=np.inf), "mass", "finite"),
        (dict(gravity=(0, 0, 0)), "gravity", "zero gravity"),
        (dict(gravity=(0, np.nan, 1)), "gravity", "non-finite"),
        (dict(gravity=(0, 1)), "gravity", "3 numbers"),
        (dict(contacts=[]), "contacts", "at least one"),
        (dict(contacts=[(0, 0, 0)]), "contacts[0]", "expected a Contact"),
        (dict(force_limit=0.0), "force_limit", "must be > 0"),
        (dict(com_ball="ball"), "com_ball", "expected a ComBall"),
    ],
)
def test_stance_validation(kwargs, field, reason):
    with pytest.raises(InvalidInputError) as info:
        make(**kwargs)
    assert info.value.field == field
    assert reason in str(info.value)


def test_ball_validation():
    with pytest.raises(InvalidInputError, match="com_ball.radius"):
        ComBall((0, 0, 0), -1.0)
    with pytest.raises(InvalidInputError, match="com_ball.center"):
        ComBall((0, np.nan, 0), 1.0)


def test_from_arrays_and_equality():
    s = Stance.from_arrays(
        10,
        (0, 0, -9.81),
        [(0, 0, 0), (1, 0, 0)],
        [(0, 0, 1)] * 2,
        [0.5, 0.6],
        com_ball=((0, 0, 1), 2.0),
        force_limit=100.0,
    )
    assert s.frictions.tolist() == [0.5, 0.6]
    assert s.positions.shape == (2, 3)
    assert s == s.replace()
    assert s != s.replace(mass=11.0)
    assert hash(s) == hash(s.replace())
    assert s.weight == pytest.approx(98.1)
    with pytest.raises(InvalidInputError, match="contacts\\[1\\].friction"):
        Stance.from_arrays(
            1, (0, 0, -1), [(0, 0, 0)] * 2, [(0, 0, 1)] * 2, [0.5, 0.0]
        )


def test_com_ball_membership():
    s = make(com_ball=ComBall((0, 0, 1), 0.5))
    pts = [(0, 0, 1), (0, 0, 1.5), (0, 0, 1.6), (0.3, 0.4, 1.0)]
    assert s.in_com_ball(pts).tolist() == [True, True, False, True]
    assert s.in_com_ball(pts, tol=0.2).tolist() == [True] * 4
    assert make().in_com_ball(pts).all()  # no ball: no bound


def test_with_contact_moved(paper):
    moved = paper.with_contact_moved(1, [0.01, -0.02, 0.003])
    np.testing.assert_array_equal(
        moved.positions[1], paper.positions[1] + [0.01, -0.02, 0.003]
    )
    np.testing.assert_array_equal(
        moved.positions[[0, 2]], paper.positions[[0, 2]]
    )
    np.testing.assert_array_equal(moved.normals, paper.normals)
    np.testing.assert_array_equal(moved.frictions, paper.frictions)
    assert moved.com_ball == paper.com_ball
    assert moved.force_limit == paper.force_limit
    for index in (3, -1, 1.0, True):
        with pytest.raises(InvalidInputError, match="index"):
            paper.with_contact_moved(index, [0.0, 0.0, 0.0])
    for delta in ([0.0, 0.0], [np.nan, 0.0, 0.0]):
        with pytest.raises(InvalidInputError, match="delta"):
            paper.with_contact_moved(0, delta)
