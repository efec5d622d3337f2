r"""Matplotlib figures of CoM regions, as in the paper's Figs. 4-6 and 13.

* 2D regions (static or robust polygons): the inner approximation filled,
  the outer one as a dashed outline, contacts as dots with their normals
  projected on the plane (arrows), and optionally the static polygon's
  outline;
* 3D regions (robust polyhedra :math:`P`): the inner approximation as
  translucent facets (:class:`~mpl_toolkits.mplot3d.art3d.Poly3DCollection`),
  the outer one as edges, contacts as dots with small friction cones and
  normal arrows, and optionally the static polygon as a vertical prism
  (blue wireframe). Each axis spans the drawn objects tightly and the box
  keeps their proportions up to :data:`MIN_BOX_RATIO`, so that a tall,
  thin :math:`P` still shows its shape (the axes are then not to the same
  scale, which the figure says);
* both: the CoMs of given postures (e.g. S and R) as markers, and a legend
  of every element, outside the axes.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas
directly, so plotting never touches pyplot's global backend or state and
works headless. matplotlib is imported inside the functions: this module
is optional and :mod:`robust_region` does not import it.

Example:
    >>> from robust_region.plotting import save_region_plot
    >>> save_region_plot(  # doctest: +SKIP
    ...     region, "region.png", stance,
    ...     coms={"S (static posture)": com_s, "R (robust posture)": com_r},
    ... )
"""

from __future__ import annotations

import io
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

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

#: Smallest side of a 3D plot's box relative to its largest [-]: the
#: axes span the drawn objects tightly and the box follows their
#: proportions down to this ratio (a P ten times taller than wide is
#: drawn twice as tall as wide, not as a sliver).
MIN_BOX_RATIO = 0.5

#: Relative margin around the drawn objects on each axis [-].
AXIS_MARGIN = 0.06

_INNER = "#2a9d8f"
_OUTER = "#444444"
_STATIC = "#3a7bd5"
_CONTACT = "#d62828"
_CONE = "#52b788"

#: Colours, markers and marker areas [pt^2] of the CoMs, in the order
#: given (S blue and R orange, as in the posture viewer); each is smaller
#: than the one before, so that equal CoMs (a static posture that is
#: already robust) stay visible, one inside the other.
_COM_STYLES: tuple[tuple[str, str, float], ...] = (
    ("#1f4fd1", "o", 150.0),
    ("#e8740c", "s", 50.0),
    ("#7b2cbf", "^", 30.0),
    ("#2b9348", "D", 20.0),
)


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


def _com_points(
    coms: Mapping[str, npt.ArrayLike] | None,
) -> list[tuple[str, np.ndarray]]:
    """Checked CoMs: (label, 3-vector [m]) in the order given."""
    if coms is None:
        return []
    if not isinstance(coms, Mapping):
        raise InvalidInputError(
            "coms", coms, "expected a mapping of labels to CoM positions"
        )
    checked = []
    for label, value in coms.items():
        c = np.asarray(value, dtype=float).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InvalidInputError(
                f"coms[{label!r}]", value, "expected 3 finite numbers [m]"
            )
        checked.append((str(label), c))
    return checked


def _legend(ax: Any, handles: list[Any]) -> None:
    """A legend of ``handles`` outside the axes, on the right."""
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(
            1.02 if getattr(ax, "name", "") != "3d" else 1.08,
            1.0,
        ),
        fontsize="small",
        borderaxespad=0.0,
        frameon=False,
    )


def _plot_2d(
    ax: Axes,
    inner: Any,
    outer: Any,
    stance: Stance | None,
    static_polygon: Any,
    coms: list[tuple[str, np.ndarray]],
) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon as PolygonPatch

    V_in = _ordered_polygon(_vertices(inner, 2, "inner"))
    V_out = _ordered_polygon(_vertices(outer, 2, "outer"))
    handles: list[Any] = [
        ax.add_patch(
            PolygonPatch(
                V_in,
                closed=True,
                facecolor=_INNER,
                edgecolor=_INNER,
                alpha=0.5,
                label="inner approximation (certified)",
            )
        ),
        ax.add_patch(
            PolygonPatch(
                V_out,
                closed=True,
                fill=False,
                edgecolor=_OUTER,
                linestyle="--",
                label="outer approximation",
            )
        ),
    ]
    points = [V_out]
    if static_polygon is not None:
        _, static_inner, _ = _region_parts(static_polygon)
        V_static = _ordered_polygon(_vertices(static_inner, 2, "static"))
        handles.append(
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
        )
        points.append(V_static)
    if stance is not None:
        P = np.asarray(stance.positions)
        N = np.asarray(stance.normals)
        handles.append(
            ax.scatter(
                P[:, 0], P[:, 1], color=_CONTACT, s=18, label="contact points"
            )
        )
        horizontal = np.linalg.norm(N[:, :2], axis=1) > 1e-6
        if np.any(horizontal):
            ax.quiver(
                P[horizontal, 0],
                P[horizontal, 1],
                N[horizontal, 0],
                N[horizontal, 1],
                color=_CONTACT,
                angles="xy",
                scale_units="xy",
                scale=1.0 / NORMAL_LENGTH,
                width=0.004,
            )
            handles.append(
                Line2D(
                    [],
                    [],
                    color=_CONTACT,
                    marker=r"$\rightarrow$",
                    markersize=14,
                    linestyle="None",
                    label=(
                        "contact normals projected on the plane "
                        f"({NORMAL_LENGTH:g} m if horizontal)"
                    ),
                )
            )
        points.extend([P[:, :2], P[:, :2] + NORMAL_LENGTH * N[:, :2]])
    for k, (label, c) in enumerate(coms):
        color, marker, area = _COM_STYLES[k % len(_COM_STYLES)]
        handles.append(
            ax.scatter(
                [c[0]],
                [c[1]],
                color=color,
                marker=marker,
                s=area,
                edgecolors="black",
                linewidths=0.8,
                zorder=5 + k,
                label=f"{label} CoM",
            )
        )
        points.append(c[None, :2])
    allpoints = np.vstack(points)
    low, high = allpoints.min(axis=0), allpoints.max(axis=0)
    pad = 0.08 * float(np.max(high - low)) + 1e-3
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    _legend(ax, handles)


def _box(
    points: np.ndarray, min_ratio: float = MIN_BOX_RATIO
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tight axis limits around ``points`` and the box aspect to draw.

    Args:
        points: Drawn points [m], shape (n, 3).
        min_ratio: Smallest side of the box relative to its largest.

    Returns:
        ``(low, high, aspect)``: limits [m] per axis, each span padded by
        :data:`AXIS_MARGIN` (and at least 1 cm), and the box side ratios,
        proportional to the spans but none below ``min_ratio`` of the
        largest.
    """
    low, high = points.min(axis=0), points.max(axis=0)
    span = np.maximum(high - low, 1e-2)
    centre = 0.5 * (low + high)
    half = 0.5 * span * (1 + 2 * AXIS_MARGIN)
    aspect = np.maximum(span / span.max(), min_ratio)
    return centre - half, centre + half, aspect


def _plot_3d(
    ax: Any,
    inner: Any,
    outer: Any,
    stance: Stance | None,
    static_polygon: Any,
    coms: list[tuple[str, np.ndarray]],
) -> bool:
    """Draw a 3D region; returns whether the axes are to different scales."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    # Draw in the order of the calls (CoMs last, over P) rather than by
    # depth, which puts the CoMs, inside P, behind its facets.
    ax.computed_zorder = False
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
    handles: list[Any] = [
        Patch(
            facecolor=_INNER,
            edgecolor=_INNER,
            alpha=0.5,
            label="P, inner approximation (certified)",
        ),
        Line2D([], [], color=_OUTER, linewidth=0.8, label="P, outer (edges)"),
    ]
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
        handles.append(
            Line2D(
                [],
                [],
                color=_STATIC,
                linewidth=1.0,
                label="static polygon, as a prism (blue wireframe)",
            )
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
        handles.extend(
            [
                Line2D(
                    [],
                    [],
                    color=_CONTACT,
                    marker="o",
                    markersize=4,
                    linewidth=1.0,
                    label=(
                        "contact points and normals "
                        f"({1.5 * NORMAL_LENGTH:g} m)"
                    ),
                ),
                Patch(
                    facecolor=_CONE,
                    alpha=0.5,
                    label=f"friction cones ({NORMAL_LENGTH:g} m high)",
                ),
            ]
        )
        points.append(P)
    for k, (label, c) in enumerate(coms):
        color, marker, area = _COM_STYLES[k % len(_COM_STYLES)]
        ax.scatter(
            [c[0]],
            [c[1]],
            [c[2]],
            color=color,
            marker=marker,
            s=area,
            edgecolors="black",
            linewidths=0.8,
            depthshade=False,
            zorder=10 + k,
        )
        handles.append(
            Line2D(
                [],
                [],
                color=color,
                marker=marker,
                markersize=float(np.sqrt(area)),
                markeredgecolor="black",
                markeredgewidth=0.8,
                linestyle="None",
                label=f"{label} CoM",
            )
        )
        points.append(c[None, :])
    low, high, aspect = _box(np.vstack(points))
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_zlim(low[2], high[2])
    ax.set_box_aspect(tuple(float(a) for a in aspect))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize="small")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    _legend(ax, handles)
    spans = high - low
    scales = spans / aspect
    return bool(scales.max() > 1.1 * scales.min())


def plot_region(
    region: Any,
    stance: Stance | None = None,
    ax: Any = None,
    *,
    static_polygon: Any = None,
    coms: Mapping[str, npt.ArrayLike] | None = None,
    title: str | None = None,
    elevation: float = 20.0,
    azimuth: float = -60.0,
    size: tuple[float, float] = (8.5, 5.0),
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
        coms: CoM positions to mark, by label [m], e.g. ``{"S (static
            posture)": c_s, "R (robust posture)": c_r}`` (in 2D, their
            horizontal projections); the first is blue, the second orange.
        title: Axes title; defaults to the region's dimension, method and
            measures. A 3D plot whose axes are to different scales says
            so on a last line.
        elevation: 3D view elevation [deg].
        azimuth: 3D view azimuth [deg].
        size: Figure size [in] for a new figure (the legend takes the
            right part).

    Returns:
        The figure (``ax.figure`` when ``ax`` is given).

    Raises:
        InvalidInputError: Malformed region or CoMs, or 2D axes for a 3D
            region.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dimension, inner, outer = _region_parts(region)
    points = _com_points(coms)
    if ax is None:
        figure = Figure(figsize=size, dpi=100)
        FigureCanvasAgg(figure)
        ax = figure.add_subplot(
            111, projection="3d" if dimension == 3 else None
        )
    else:
        figure = ax.figure
    distorted = False
    if dimension == 3:
        if getattr(ax, "name", "") != "3d":
            raise InvalidInputError(
                "ax", ax, "a 3D region needs axes with projection='3d'"
            )
        distorted = _plot_3d(ax, inner, outer, stance, static_polygon, points)
        ax.view_init(elev=elevation, azim=azimuth)
    else:
        _plot_2d(ax, inner, outer, stance, static_polygon, points)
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
    if distorted:
        title += "\n(axes fitted to the region, not to the same scale)"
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

    The file is replaced atomically (:func:`robust_region.files.write_bytes`).

    Args:
        region: Region or region-v1 dict.
        path: Output PNG file (parents created).
        stance: Contacts to draw.
        dpi: Resolution [dots per inch].
        **kwargs: Passed to :func:`plot_region` (``static_polygon``,
            ``coms``, ``title``...).

    Returns:
        The path written.
    """
    from .files import write_bytes

    figure = plot_region(region, stance, **kwargs)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    write_bytes(out, buffer.getvalue())
    logger.info("wrote %s", out)
    return out
