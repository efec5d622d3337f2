r"""Section VIII-C, Figs. 13-14: robust 2D polygons versus the 3D P.

For the paper's case and G = lozenge(gm), gm in [0.55, 3.55] m/s^2 (the
paper: 20 margins; here 8, quick 3), and heights h in {-0.2, ..., 0.2} m:

* **area error** (solid lines of Fig. 14): eq. (31) with areas between
  the slice :math:`P \cap \{c_z = h\}` of the 3D inner approximation and
  the robust polygon at height h (eq. 35-36, ``robust_polygon``). Both
  describe the same set, so this only measures the two approximation
  gaps; it should stay below a few percent.
* **volume error** (dashed lines): eq. (31) between P and the *right
  prism* over the robust polygon. Construction: as in the paper, the
  prism spans the CoM ball's height, :math:`c_z \in [z_0 - R, z_0 + R]`
  (the ball's diameter), without further clipping ("delta_paper").
  Because P itself lies in the CoM ball while the prism's corners stick
  out of it, we also report the prism clipped to the 3D *static* region
  (the static polygon's prism intersected with the ball, computed by the
  same recursive projection with G = {g}): "delta_clipped". Clipping
  removes the error that only comes from the ball; what remains is the
  error of the 2D approach itself.

eq. (31) is evaluated with :func:`common.delta` (plain qhull on the
stacked H-reps): ``robust_region.polyhedron.symmetric_difference`` fails
on these intersections (the prism's top and bottom planes are nearly
coplanar with facets of P) and then reports 1.

Fig. 13: the static prism, P and the robust prism at h = 0.1 m for
gm = 2.6 m/s^2. Writes fig13_prisms.png, fig14_robust2d.png and
fig13_14_robust2d.json. Run:
``.venv/bin/python benchmarks/fig13_14_robust2d.py [--quick]``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from common import (
    delta,
    print_rows,
    quick_flag,
    row,
    save_figure,
    write_json,
)
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial import ConvexHull

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.exceptions import RobustRegionError
from robust_region.polyhedron import polyhedron_from_halfspaces
from robust_region.region import (
    robust_polygon,
    robust_polyhedron,
    static_polygon,
)


class HRep(NamedTuple):
    """A polytope :math:`\\{x \\mid A x \\le b\\}` (b in [m])."""

    A: np.ndarray
    b: np.ndarray


HEIGHTS = (-0.2, -0.1, 0.0, 0.1, 0.2)  # [m]
MARGIN_RANGE = (0.55, 3.55)  # [m/s^2]
FIG13_GM = 2.6  # [m/s^2]
FIG13_HEIGHT = 0.1  # [m]
PAPER_AREA_ERROR = 0.03  # "less than 3 %"


def polygon_slice(P: Any, height: float) -> HRep:
    """2D H-rep :math:`\\{(x, y) \\mid A (x, y, h) \\le b\\}`."""
    A = np.asarray(P.A)
    return HRep(A[:, :2], np.asarray(P.b) - A[:, 2] * height)


def right_prism(polygon: Any, z_low: float, z_high: float) -> HRep:
    """3D polytope: the polygon's H-rep extruded over [z_low, z_high]."""
    A2 = np.asarray(polygon.A)
    A = np.vstack(
        [np.column_stack([A2, np.zeros(len(A2))]), [0, 0, 1], [0, 0, -1]]
    )
    b = np.concatenate([polygon.b, [z_high, -z_low]])
    return HRep(A, b)


def as_polytope_2d(polygon: Any) -> HRep:
    """The H-rep of a Polygon (``Region.inner`` in 2D)."""
    return HRep(np.asarray(polygon.A), np.asarray(polygon.b))


def clipped(prism: Any, bound: Any) -> HRep:
    """The intersection of two 3D polytopes (a prism and a bound)."""
    return HRep(
        np.vstack([prism.A, bound.A]), np.concatenate([prism.b, bound.b])
    )


def _draw(ax: Any, poly: Any, color: str, alpha: float, label: str) -> None:
    if isinstance(poly, HRep):
        poly = polyhedron_from_halfspaces(poly.A, poly.b)
    V = np.asarray(poly.vertices)
    hull = ConvexHull(V)
    ax.add_collection3d(
        Poly3DCollection(
            [V[s] for s in hull.simplices],
            facecolor=color,
            alpha=alpha,
            edgecolor="none",
        )
    )
    ax.plot([], [], color=color, linewidth=6, alpha=0.6, label=label)


def _errors(
    stance: Any,
    G: Any,
    P: Any,
    height: float,
    static3d: Any,
    z_range: tuple[float, float],
    tol2d: float,
) -> tuple[float | None, float | None, float | None]:
    """Area error, volume error and clipped volume error at one height."""
    if P is None:
        return None, None, None
    try:
        polygon = as_polytope_2d(
            robust_polygon(stance, G, height, tol=tol2d).inner
        )
        prism = right_prism(polygon, *z_range)
        return (
            delta(polygon_slice(P, height), polygon),
            delta(P, prism),
            delta(P, clipped(prism, static3d)),
        )
    except RobustRegionError:
        return None, None, None


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    ball = stance.com_ball
    z_low = float(ball.center[2] - ball.radius)
    z_high = float(ball.center[2] + ball.radius)
    count = 3 if quick else 8
    margins = np.linspace(*MARGIN_RANGE, count)
    tol3d = 0.03 if quick else 0.01
    tol2d = 3e-3 if quick else 1e-3
    static3d = robust_polyhedron(
        stance, acc.static(stance.gravity), tol=tol3d
    ).inner
    area = {h: [] for h in HEIGHTS}
    volume = {h: [] for h in HEIGHTS}
    volume_clipped = {h: [] for h in HEIGHTS}
    volumes = []
    for gm in margins:
        G = acc.lozenge(float(gm), stance.gravity)
        try:
            P = robust_polyhedron(stance, G, tol=tol3d).inner
        except RobustRegionError:
            P = None
        volumes.append(None if P is None else P.volume)
        for h in HEIGHTS:
            errors = _errors(stance, G, P, h, static3d, (z_low, z_high), tol2d)
            area[h].append(errors[0])
            volume[h].append(errors[1])
            volume_clipped[h].append(errors[2])

    figure, ax = plt.subplots(figsize=(6.0, 4.0))
    for index, h in enumerate(HEIGHTS):
        color = f"C{index}"
        ax.plot(margins, area[h], "-", color=color, label=f"h = {h}")
        ax.plot(margins, volume[h], "--", color=color)
        ax.plot(margins, volume_clipped[h], ":", color=color)
    ax.set_xlabel("margin gm (m/s^2)")
    ax.set_ylabel("error delta (eq. 31)")
    ax.set_title(
        "Fig. 14: solid area, dashed volume (prism of the ball's height),"
        "\ndotted volume (prism clipped to the static region)",
        fontsize="small",
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    save_figure(figure, "fig14_robust2d")

    G13 = acc.lozenge(FIG13_GM, stance.gravity)
    P13 = robust_polyhedron(stance, G13, tol=tol3d).inner
    static2d = as_polytope_2d(static_polygon(stance, tol=tol2d).inner)
    robust2d = as_polytope_2d(
        robust_polygon(stance, G13, FIG13_HEIGHT, tol=tol2d).inner
    )
    figure = plt.figure(figsize=(5.5, 5.0))
    ax3 = figure.add_subplot(111, projection="3d")
    _draw(ax3, right_prism(static2d, z_low, z_high), "#9ecae1", 0.15, "Static")
    _draw(ax3, P13, "#d62828", 0.5, "Real (P)")
    _draw(ax3, right_prism(robust2d, z_low, z_high), "#08306b", 0.3, "Prism")
    ax3.set_xlim(-0.6, 0.6)
    ax3.set_ylim(-0.6, 0.6)
    ax3.set_zlim(z_low, z_high)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title(
        f"Fig. 13: gm = {FIG13_GM} m/s^2, robust polygon at h = "
        f"{FIG13_HEIGHT} m",
        fontsize="small",
    )
    ax3.legend(fontsize="small")
    save_figure(figure, "fig13_prisms")

    def worst(values: dict) -> float:
        finite = [v for vs in values.values() for v in vs if v is not None]
        return max(finite) if finite else float("nan")

    last = {h: volume[h][-1] for h in HEIGHTS}
    result = {
        "script": "fig13_14_robust2d",
        "quick": quick,
        "margins": margins.tolist(),
        "heights": list(HEIGHTS),
        "volume_P_m3": volumes,
        "area_error": {str(h): v for h, v in area.items()},
        "volume_error": {str(h): v for h, v in volume.items()},
        "volume_error_clipped": {str(h): v for h, v in volume_clipped.items()},
        "max_area_error": worst(area),
        "max_volume_error": worst(volume),
        "max_volume_error_clipped": worst(volume_clipped),
    }
    rows = [
        row(
            "Fig. 14 max area error (slice vs robust polygon)",
            result["max_area_error"],
            "-",
            target=PAPER_AREA_ERROR,
            paper="< 0.03",
        ),
        row(
            "Fig. 14 volume error at gm = 0.55 (h = 0)",
            volume[0.0][0],
            "-",
            paper="~0.2",
            note="prism of the ball's height",
        ),
        row(
            f"Fig. 14 volume error at gm = {margins[-1]:.2f} (h = 0)",
            last[0.0],
            "-",
            paper="-> 1",
            note="clipped to the static region: "
            f"{volume_clipped[0.0][-1] or float('nan'):.3f}",
        ),
    ]
    result["rows"] = rows
    write_json("fig13_14_robust2d", result)
    print_rows("Figs. 13-14: robust 2D versus 3D", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
