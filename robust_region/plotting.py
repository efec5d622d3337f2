r"""Matplotlib figures of CoM regions, as in the paper's Figs. 4-6 and 13.

* 2D regions (static or robust polygons): the inner approximation filled,
  the outer one as a dashed outline, contacts as dots with their normals
  projected on the plane;
* 3D regions (robust polyhedra :math:`P`): the inner approximation as
  translucent facets (:class:`~mpl_toolkits.mplot3d.art3d.Poly3DCollection`),
  the outer one as edges, contacts as dots with small friction cones and
  normal arrows, and optionally the static polygon as a vertical prism.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas
directly, so plotting never touches pyplot's global backend or state and
works headless. matplotlib is imported inside the functions: this module
is optional and :mod:`robust_region` does not import it.

Example:
    >>> from robust_region.plotting import save_region_plot
    >>> save_region_plot(region, "region.png", stance)  # doctest: +SKIP
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .contacts import frame_from_normal
from .exceptions import InvalidInputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .stance import Stance

__all__ = [
    "plot_region",
    "save_region_plot",
]

logger = logging.getLogger(__name__)

#: Length of the drawn contact normals and friction cones [m].
NORMAL_LENGTH = 0.15

#: Number of vertical edges drawn for a static polygon prism.
PRISM_VERTICALS = 8

#: Facet tolerance when reading a polyhedron's facets from vertices [m].
FACET_TOL = 1e-6

_INNER = "#2a9d8f"
_OUTER = "#444444"
_STATIC = "#3a7bd5"
_CONTACT = "#d62828"
_CONE = "#52b788"


def _field(region: Any, key: str, default: Any = None) -> Any:
    """``region[key]`` for a dict, ``region.key`` otherwise."""
    if isinstance(region, Mapping):
        return region.get(key, default)
    return getattr(region, key, default)


def _vertices(convex: Any, dimension: int, what: str) -> np.ndarray:
    V = np.asarray(_field(convex, "vertices"), dtype=float)
    if V.ndim != 2 or V.shape[1] != dimension or len(V) < dimension + 1:
        raise InvalidInputError(
            f"{what}.vertices", V.shape, f"expected (n, {dimension})"
        )
    return V


def _ordered_polygon(V: np.ndarray) -> np.ndarray:
    """Vertices of a convex polygon sorted counter-clockwise."""
    center = V.mean(axis=0)
    angle = np.arctan2(V[:, 1] - center[1], V[:, 0] - center[0])
    return V[np.argsort(angle)]


def _facet_polygons(convex: Any) -> list[np.ndarray]:
    """Facets of a 3D convex set as (k, 3) vertex arrays in cyclic order."""
    from .polyhedron import Polyhedron

    V = _vertices(convex, 3, "polyhedron")
    if isinstance(convex, Polyhedron):
        polyhedron = convex
    else:
        polyhedron = Polyhedron(
            np.asarray(_field(convex, "A"), dtype=float),
            np.asarray(_field(convex, "b"), dtype=float),
            V,
        )
    return [
        polyhedron.vertices[index]
        for index in polyhedron.facets(tol=FACET_TOL)
        if len(index) >= 3
    ]


def _region_parts(region: Any) -> tuple[int, Any, Any]:
    dimension = int(_field(region, "dimension", 0))
    if dimension not in (2, 3):
        raise InvalidInputError(
            "region.dimension", dimension, "expected 2 or 3"
        )
    inner, outer = _field(region, "inner"), _field(region, "outer")
    if inner is None or outer is None:
        raise InvalidInputError(
            "region", region, "expected 'inner' and 'outer' sets"
        )
    return dimension, inner, outer


def _cone_polygons(
    apex: np.ndarray, normal: np.ndarray, friction: float, height: float
) -> list[np.ndarray]:
    """Triangles of a friction cone of half-angle atan(mu) [m]."""
    x, y, z = frame_from_normal(normal).T
    radius = height * friction
    theta = np.linspace(0.0, 2.0 * np.pi, 17)
    rim = (
        apex
        + height * z
        + radius * (np.outer(np.cos(theta), x) + np.outer(np.sin(theta), y))
    )
    return [np.array([apex, rim[i], rim[i + 1]]) for i in range(16)]


def _plot_2d(
    ax: Axes,
    inner: Any,
    outer: Any,
    stance: Stance | None,
    static_polygon: Any,
) -> None:
    from matplotlib.patches import Polygon as PolygonPatch

    V_in = _ordered_polygon(_vertices(inner, 2, "inner"))
    V_out = _ordered_polygon(_vertices(outer, 2, "outer"))
    ax.add_patch(
        PolygonPatch(
            V_in,
            closed=True,
            facecolor=_INNER,
            edgecolor=_INNER,
            alpha=0.5,
            label="inner",
        )
    )
    ax.add_patch(
        PolygonPatch(
            V_out,
            closed=True,
            fill=False,
            edgecolor=_OUTER,
            linestyle="--",
            label="outer",
        )
    )
    points = [V_out]
    if static_polygon is not None:
        _, static_inner, _ = _region_parts(static_polygon)
        V_static = _ordered_polygon(_vertices(static_inner, 2, "static"))
        ax.add_patch(
            PolygonPatch(
                V_static,
                closed=True,
                fill=False,
                edgecolor=_STATIC,
                linewidth=1.5,
                label="static polygon",
            )
        )
        points.append(V_static)
    if stance is not None:
        P = np.asarray(stance.positions)
        N = np.asarray(stance.normals)
        ax.scatter(P[:, 0], P[:, 1], color=_CONTACT, s=18, label="contacts")
        ax.quiver(
            P[:, 0],
            P[:, 1],
            N[:, 0],
            N[:, 1],
            color=_CONTACT,
            angles="xy",
            scale_units="xy",
            scale=1.0 / NORMAL_LENGTH,
            width=0.004,
        )
        points.extend([P[:, :2], P[:, :2] + NORMAL_LENGTH * N[:, :2]])
    allpoints = np.vstack(points)
    low, high = allpoints.min(axis=0), allpoints.max(axis=0)
    pad = 0.08 * float(np.max(high - low)) + 1e-3
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def _plot_3d(
    ax: Any,
    inner: Any,
    outer: Any,
    stance: Stance | None,
    static_polygon: Any,
) -> None:
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    inner_facets = _facet_polygons(inner)
    ax.add_collection3d(
        Poly3DCollection(
            inner_facets,
            facecolor=_INNER,
            edgecolor=_INNER,
            linewidths=0.3,
            alpha=0.35,
        )
    )
    edges = []
    for facet in _facet_polygons(outer):
        edges.extend(
            np.stack([facet, np.roll(facet, -1, axis=0)], axis=1).tolist()
        )
    ax.add_collection3d(
        Line3DCollection(edges, colors=_OUTER, linewidths=0.5, alpha=0.8)
    )
    points = [_vertices(outer, 3, "outer")]
    if static_polygon is not None:
        _, static_inner, _ = _region_parts(static_polygon)
        V = _ordered_polygon(_vertices(static_inner, 2, "static"))
        z_low = float(points[0][:, 2].min())
        z_high = float(points[0][:, 2].max())
        bottom = np.column_stack([V, np.full(len(V), z_low)])
        top = np.column_stack([V, np.full(len(V), z_high)])
        prism = []
        for ring in (bottom, top):
            prism.extend(
                np.stack([ring, np.roll(ring, -1, axis=0)], axis=1).tolist()
            )
        # A few vertical edges suffice to read the prism; all of them
        # (one per polygon vertex, often more than 50) hide P.
        step = max(1, len(V) // PRISM_VERTICALS)
        prism.extend(np.stack([bottom, top], axis=1)[::step].tolist())
        ax.add_collection3d(
            Line3DCollection(prism, colors=_STATIC, linewidths=0.8, alpha=0.7)
        )
    if stance is not None:
        P = np.asarray(stance.positions)
        N = np.asarray(stance.normals)
        mu = np.asarray(stance.frictions)
        ax.scatter(
            P[:, 0], P[:, 1], P[:, 2], color=_CONTACT, s=18, depthshade=False
        )
        ax.quiver(
            P[:, 0],
            P[:, 1],
            P[:, 2],
            N[:, 0],
            N[:, 1],
            N[:, 2],
            length=1.5 * NORMAL_LENGTH,
            color=_CONTACT,
            linewidth=1.0,
        )
        cones = []
        for p, n, m in zip(P, N, mu):
            cones.extend(_cone_polygons(p, n, float(m), NORMAL_LENGTH))
        ax.add_collection3d(
            Poly3DCollection(cones, facecolor=_CONE, edgecolor=None, alpha=0.3)
        )
        points.append(P)
    allpoints = np.vstack(points)
    low, high = allpoints.min(axis=0), allpoints.max(axis=0)
    center = 0.5 * (low + high)
    half = 0.55 * float(np.max(high - low)) + 1e-3
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.tick_params(labelsize="small")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def plot_region(
    region: Any,
    stance: Stance | None = None,
    ax: Any = None,
    *,
    static_polygon: Any = None,
    title: str | None = None,
    elevation: float = 20.0,
    azimuth: float = -60.0,
    size: tuple[float, float] = (6.0, 5.0),
) -> Figure:
    """Draw a CoM region with its inner and outer approximations.

    Args:
        region: A :class:`~robust_region.region.Region` or a
            ``robust_region/region-v1`` dict (dimension 2 or 3).
        stance: Contacts to draw (positions, normals and, in 3D, friction
            cones of height :data:`NORMAL_LENGTH`).
        ax: Axes to draw in (3D axes for a 3D region); a new figure is
            made if None.
        static_polygon: Optional 2D region (Region or dict) drawn as an
            outline in 2D or as a vertical prism over the height of the
            region in 3D.
        title: Axes title; defaults to the region's dimension, method and
            measures.
        elevation: 3D view elevation [deg].
        azimuth: 3D view azimuth [deg].
        size: Figure size [in] for a new figure.

    Returns:
        The figure (``ax.figure`` when ``ax`` is given).

    Raises:
        InvalidInputError: Malformed region, or 2D axes for a 3D region.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dimension, inner, outer = _region_parts(region)
    if ax is None:
        figure = Figure(figsize=size, dpi=100)
        FigureCanvasAgg(figure)
        ax = figure.add_subplot(
            111, projection="3d" if dimension == 3 else None
        )
    else:
        figure = ax.figure
    if dimension == 3:
        if getattr(ax, "name", "") != "3d":
            raise InvalidInputError(
                "ax", ax, "a 3D region needs axes with projection='3d'"
            )
        _plot_3d(ax, inner, outer, stance, static_polygon)
        ax.view_init(elev=elevation, azim=azimuth)
    else:
        _plot_2d(ax, inner, outer, stance, static_polygon)
        ax.legend(loc="upper right", fontsize="small")
    if title is None:
        unit = "m^2" if dimension == 2 else "m^3"
        measure_in = _field(region, "measure_inner")
        measure_out = _field(region, "measure_outer")
        title = f"{dimension}D region"
        method = _field(region, "method")
        if method:
            title += f" ({method})"
        if measure_in is not None and measure_out is not None:
            title += (
                f"\ninner {float(measure_in):.4g} {unit}, "
                f"outer {float(measure_out):.4g} {unit}"
            )
    ax.set_title(title, fontsize="medium")
    return figure


def save_region_plot(
    region: Any,
    path: str | Path,
    stance: Stance | None = None,
    *,
    dpi: int = 100,
    **kwargs: Any,
) -> Path:
    """Plot a region (see :func:`plot_region`) and write it as a PNG.

    Args:
        region: Region or region-v1 dict.
        path: Output PNG file (parents created).
        stance: Contacts to draw.
        dpi: Resolution [dots per inch].
        **kwargs: Passed to :func:`plot_region`.

    Returns:
        The path written.
    """
    figure = plot_region(region, stance, **kwargs)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=dpi, bbox_inches="tight")
    logger.info("wrote %s", out)
    return out
