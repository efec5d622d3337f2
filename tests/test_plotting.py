"""Tests of :mod:`robust_region.plotting` (matplotlib region figures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from robust_region.exceptions import InvalidInputError  # noqa: E402
from robust_region.plotting import (  # noqa: E402
    AXIS_MARGIN,
    MIN_BOX_RATIO,
    plot_region,
    save_region_plot,
)
from robust_region.polyhedron import polyhedron_from_vertices  # noqa: E402
from robust_region.region import static_polygon  # noqa: E402

#: CoMs of two postures, as the demo marks them [m].
COMS = {
    "S (static posture)": [0.05, 0.02, 0.1],
    "R (robust posture)": [-0.03, 0.01, 0.2],
}


def _assert_nontrivial_png(path: Path) -> None:
    """The PNG exists, is not tiny, and is not a blank canvas."""
    import matplotlib.image

    assert path.is_file()
    assert path.stat().st_size > 10_000
    image = matplotlib.image.imread(path)[..., :3]
    assert image.shape[0] > 200 and image.shape[1] > 200
    not_white = (image < 0.95).any(axis=2).mean()
    assert not_white > 0.05, f"only {not_white:.1%} of the pixels drawn"
    assert image.std() > 0.1


def _legend_texts(figure) -> list[str]:
    """Texts of the legend of the figure's (only) axes."""
    legend = figure.axes[0].get_legend()
    assert legend is not None, "no legend"
    return [text.get_text() for text in legend.get_texts()]


@pytest.fixture(scope="module")
def random_region():
    """A 3D region-like dict: inner = hull of a shrunk point cloud."""
    rng = np.random.default_rng(20180201)
    points = rng.normal(size=(60, 3)) * (0.3, 0.2, 0.5)
    outer = polyhedron_from_vertices(points)
    inner = polyhedron_from_vertices(0.9 * outer.vertices)
    return {"dimension": 3, "inner": inner, "outer": outer}


@pytest.fixture(scope="module")
def spindle():
    """A P like the demo's: 0.3 m wide and 2.4 m tall."""
    rng = np.random.default_rng(3)
    theta = rng.uniform(0, 2 * np.pi, 60)
    z = rng.uniform(-1.0, 1.4, 60)
    radius = 0.15 * (1 - np.abs(z - 0.2) / 1.25)
    points = np.column_stack(
        [radius * np.cos(theta), radius * np.sin(theta), z]
    )
    points = np.vstack([points, [[0, 0, -1.0], [0, 0, 1.4]]])
    outer = polyhedron_from_vertices(points)
    inner = polyhedron_from_vertices(0.9 * outer.vertices)
    return {"dimension": 3, "inner": inner, "outer": outer}


def test_polygon_plot_is_written(flat_feet, tmp_path):
    """A static polygon with its contacts makes a PNG, atomically."""
    region = static_polygon(flat_feet)
    path = save_region_plot(
        region, tmp_path / "plots" / "polygon.png", stance=flat_feet
    )
    _assert_nontrivial_png(path)
    assert not list(path.parent.glob("*.partial"))  # written atomically


def test_polyhedron_plot_is_written(paper, random_region, tmp_path):
    """A 3D region with contacts, a static prism and CoMs makes a PNG."""
    prism = static_polygon(paper)
    path = save_region_plot(
        random_region,
        tmp_path / "polyhedron.png",
        stance=paper,
        static_polygon=prism,
        coms=COMS,
    )
    _assert_nontrivial_png(path)


def test_polygon_plot_marks_the_coms_and_explains_the_arrows(paper):
    """S and R are markers at their CoMs; the legend names every element.

    The paper's stance has contacts whose normals lean sideways: their
    horizontal parts are the arrows, which the legend explains.
    """
    region = static_polygon(paper)
    figure = plot_region(region, paper, static_polygon=region, coms=COMS)
    ax = figure.axes[0]
    texts = _legend_texts(figure)
    assert texts[:4] == [
        "inner approximation (certified)",
        "outer approximation",
        "static polygon",
        "contact points",
    ]
    assert any(t.startswith("contact normals projected") for t in texts)
    assert texts[-2:] == ["S (static posture) CoM", "R (robust posture) CoM"]
    markers = {
        c.get_label(): c.get_offsets().data[0]
        for c in ax.collections
        if c.get_label().endswith("CoM")
    }
    for label, com in COMS.items():
        assert markers[f"{label} CoM"] == pytest.approx(com[:2])
    # S (first) is blue and bigger than R, so that equal CoMs both show.
    s, r = (
        next(c for c in ax.collections if c.get_label() == f"{k} CoM")
        for k in COMS
    )
    assert s.get_sizes()[0] > r.get_sizes()[0]
    assert s.get_facecolor()[0][2] > s.get_facecolor()[0][0]  # blue
    assert r.get_facecolor()[0][0] > r.get_facecolor()[0][2]  # orange


def test_polyhedron_plot_has_a_legend(paper, random_region):
    """The 3D legend names P, the blue prism, contacts, cones and CoMs."""
    figure = plot_region(
        random_region, paper, static_polygon=static_polygon(paper), coms=COMS
    )
    texts = _legend_texts(figure)
    assert texts[0] == "P, inner approximation (certified)"
    assert "static polygon, as a prism (blue wireframe)" in texts
    assert any(t.startswith("friction cones") for t in texts)
    assert any(t.startswith("contact points and normals") for t in texts)
    assert texts[-2:] == ["S (static posture) CoM", "R (robust posture) CoM"]


def test_tall_region_fills_its_axes(spindle):
    """A P eight times taller than wide is not drawn as a sliver.

    Each axis spans the region within AXIS_MARGIN (an equal-aspect cube
    would give x and y the 2.4 m of z), the box is at least MIN_BOX_RATIO
    as wide as tall, and the title says the scales differ.
    """
    figure = plot_region(spindle, title="P")
    ax = figure.axes[0]
    V = spindle["outer"].vertices
    for axis, limits in enumerate(
        (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())
    ):
        span = np.ptp(V[:, axis])
        assert limits[0] == pytest.approx(
            V[:, axis].min() - AXIS_MARGIN * span
        )
        assert limits[1] == pytest.approx(
            V[:, axis].max() + AXIS_MARGIN * span
        )
    aspect = np.asarray(ax.get_box_aspect())
    assert aspect[0] / aspect[2] == pytest.approx(MIN_BOX_RATIO, rel=1e-6)
    assert "not to the same scale" in ax.get_title()
    # A round region keeps its proportions, and says nothing.
    rng = np.random.default_rng(1)
    ball = rng.normal(size=(200, 3))
    ball /= np.linalg.norm(ball, axis=1)[:, None]
    round_region = {
        "dimension": 3,
        "inner": polyhedron_from_vertices(0.9 * ball),
        "outer": polyhedron_from_vertices(ball),
    }
    ax = plot_region(round_region, title="ball").axes[0]
    assert np.ptp(ax.get_box_aspect()) < 0.05 * max(ax.get_box_aspect())
    assert ax.get_title() == "ball"


def test_polyhedron_plot_draws_every_facet(random_region):
    """The inner collection holds one polygon per facet of the inner set."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    figure = plot_region(random_region)
    figure.canvas.draw()  # 3D collections project their paths on draw
    ax = figure.axes[0]
    collections = [
        c for c in ax.collections if isinstance(c, Poly3DCollection)
    ]
    assert len(collections) == 1
    facets = random_region["inner"].facets()
    assert len(collections[0].get_paths()) == len(facets)


def test_region_dict_from_json_plots(flat_feet):
    """A region-v1 style dict (lists, no objects) plots like a Region."""
    region = static_polygon(flat_feet)

    def as_dict(polygon):
        return {
            "vertices": polygon.vertices.tolist(),
            "A": polygon.A.tolist(),
            "b": polygon.b.tolist(),
        }

    document = {
        "dimension": 2,
        "inner": as_dict(region.inner),
        "outer": as_dict(region.outer),
    }
    figure = plot_region(document, title="from dict")
    assert figure.axes[0].get_title() == "from dict"


def test_bad_regions_raise(random_region):
    """Bad dimensions, CoMs and 2D axes for a 3D region raise named errors."""
    with pytest.raises(InvalidInputError, match="expected 2 or 3"):
        plot_region({"dimension": 4, "inner": None, "outer": None})
    with pytest.raises(InvalidInputError, match="expected 'inner' and"):
        plot_region({"dimension": 3})
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(111)
    with pytest.raises(InvalidInputError, match="projection='3d'"):
        plot_region(random_region, ax=ax)
    with pytest.raises(
        InvalidInputError, match=r"coms\['S'\]: expected 3 finite numbers"
    ):
        plot_region(random_region, coms={"S": [0.0, 1.0]})
    with pytest.raises(InvalidInputError, match="coms: expected a mapping"):
        plot_region(random_region, coms=[[0.0, 0.0, 0.0]])
