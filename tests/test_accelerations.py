import numpy as np
import pytest
import scipy.spatial

from robust_region import accelerations as acc
from robust_region.exceptions import InvalidInputError

G0 = np.array([0.0, 0.0, -9.81])


def test_lozenge_and_square():
    loz = acc.lozenge(0.5, G0)
    assert len(loz) == 4
    np.testing.assert_allclose(loz.accelerations.mean(axis=0), G0)
    assert set(np.round(np.abs(loz.accelerations - G0).sum(axis=1), 9)) == {
        0.5
    }
    sq = acc.square(0.5, G0)
    np.testing.assert_allclose(np.abs(sq.accelerations - G0)[:, :2], 0.5)
    np.testing.assert_allclose(
        sq.scaled(1.0).accelerations - G0, 2 * (sq.accelerations - G0)
    )


@pytest.mark.parametrize("k", [4, 6, 8, 10, 12, 14, 18])
def test_ball_inscribed_and_circumscribed(k):
    ball = acc.ball(2.0, k, G0)
    assert len(ball) == k
    np.testing.assert_allclose(
        np.linalg.norm(ball.accelerations - G0, axis=1), 2.0
    )
    hull = scipy.spatial.ConvexHull(ball.accelerations - G0)
    assert np.min(-hull.equations[:, 3]) > 0.3  # well spread: origin inside
    outer = acc.ball(2.0, k, G0, circumscribed=True)
    hull = scipy.spatial.ConvexHull(outer.accelerations - G0)
    assert np.min(-hull.equations[:, 3]) == pytest.approx(2.0)


def test_prism_axes():
    G = acc.lozenge(1.0, G0)
    axes = G.prism_axes()
    np.testing.assert_allclose(axes[:, 2], 1.0)
    np.testing.assert_allclose(axes * G.accelerations[:, 2:3], G.accelerations)


@pytest.mark.parametrize(
    "call, field, reason",
    [
        (lambda: acc.lozenge(0.0), "gm", "> 0"),
        (lambda: acc.square(np.nan), "gm", "finite"),
        (lambda: acc.ball(1.0, 3), "k", "k >= 4"),
        (lambda: acc.ball(1.0, 8.5), "k", "integer k >= 4"),
        (lambda: acc.ball(1.0, True), "k", "integer k >= 4"),
        (lambda: acc.ball(1.0, np.inf), "k", "integer k >= 4"),
        (lambda: acc.ball(1.0, 1001), "k", "more than the supported 1000"),
        (lambda: acc.ball(-1.0, 8), "r", "> 0"),
        (lambda: acc.explicit([]), "accelerations", "shape (n, 3)"),
        (
            lambda: acc.explicit([[0, 0, np.inf]]),
            "accelerations",
            "non-finite",
        ),
        (
            lambda: acc.explicit([[1, 0, 0]]).prism_axes(),
            "accelerations[0]",
            "non-zero vertical",
        ),
        (lambda: acc.explicit([[1, 0, -1]]).scaled(2.0), "center", "explicit"),
    ],
)
def test_validation(call, field, reason):
    with pytest.raises(InvalidInputError) as info:
        call()
    assert info.value.field == field
    assert reason in str(info.value)


def test_ball_accepts_integral_counts():
    """k may be any integral number (a float from JSON, a numpy int)."""
    assert len(acc.ball(1.0, 18.0)) == 18
    assert len(acc.ball(1.0, np.int64(6))) == 6
