"""Tests of :mod:`robust_region.plotting` (matplotlib region figures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from robust_region.exceptions import InvalidInputError  # noqa: E402
from robust_region.plotting import plot_region, save_region_plot  # noqa: E402
from robust_region.polyhedron import polyhedron_from_vertices  # noqa: E402
from robust_region.region import static_polygon  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "out"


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


@pytest.fixture(scope="module")
def random_region():
    """A 3D region-like dict: inner = hull of a shrunk point cloud."""
    rng = np.random.default_rng(20180201)
    points = rng.normal(size=(60, 3)) * (0.3, 0.2, 0.5)
    outer = polyhedron_from_vertices(points)
    inner = polyhedron_from_vertices(0.9 * outer.vertices)
    return {"dimension": 3, "inner": inner, "outer": outer}


def test_polygon_plot_is_written(flat_feet):
    """A static polygon with its contacts makes a non-trivial PNG."""
    region = static_polygon(flat_feet)
    path = save_region_plot(
        region, OUT / "test_plot_polygon.png", stance=flat_feet
    )
    _assert_nontrivial_png(path)


def test_polyhedron_plot_is_written(paper, random_region):
    """A 3D region with contacts and a static prism makes a PNG."""
    prism = static_polygon(paper)
    path = save_region_plot(
        random_region,
        OUT / "test_plot_polyhedron.png",
        stance=paper,
        static_polygon=prism,
    )
    _assert_nontrivial_png(path)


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
    """Bad dimensions and 2D axes for a 3D region raise named errors."""
    with pytest.raises(InvalidInputError, match="expected 2 or 3"):
        plot_region({"dimension": 4, "inner": None, "outer": None})
    with pytest.raises(InvalidInputError, match="expected 'inner' and"):
        plot_region({"dimension": 3})
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(111)
    with pytest.raises(InvalidInputError, match="projection='3d'"):
        plot_region(random_region, ax=ax)
