"""Figs. 4-6: robust polyhedra P and the static polygon of the paper's case.

* Fig. 4: P for the lozenge G with gm in {0.55, 1.05, 1.55} m/s^2
  (recursive projection of the stacked SOCP 19);
* Fig. 5: P of the bounds formulation (eq. 8 as SOCP 18) for a ball of
  radius r in {0.05, 0.125, 0.3} m/s^2: it shrinks much faster, since
  eq. (8) is isotropic and uses maximum singular values;
* Fig. 6: the static stability polygon.

Writes fig04_lozenge.png, fig05_bounds.png, fig06_static.png and
fig04_05_06_regions.json (volumes and areas). Run:
``.venv/bin/python benchmarks/fig04_05_06_regions.py [--quick]``.
"""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
from common import print_rows, quick_flag, row, save_figure, write_json

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.region import (
    DEFAULT_MAX_ITER_3D,
    bounds_polyhedron,
    robust_polyhedron,
    static_polygon,
)

GMS = (0.55, 1.05, 1.55)  # Fig. 4 [m/s^2]
RADII = (0.05, 0.125, 0.3)  # Fig. 5 [m/s^2]
STATIC_AREA = 0.29078  # [m^2], the authors' code


def _plot_row(regions: list, labels: list[str], stance: Any, name: str):
    from robust_region.plotting import plot_region

    figure = plt.figure(figsize=(12.0, 4.0))
    for index, (region, label) in enumerate(zip(regions, labels, strict=True)):
        ax = figure.add_subplot(1, len(regions), index + 1, projection="3d")
        plot_region(
            region,
            stance,
            ax=ax,
            title=f"{label}\nV_in {region.measure_inner:.4f} m^3",
        )
        for axis in "xyz":
            getattr(ax, f"set_{axis}lim")(-1.0, 1.0)
    save_figure(figure, name)


def _entry(region: Any, **extra: float) -> dict[str, Any]:
    return {
        **extra,
        "volume_inner_m3": region.measure_inner,
        "volume_outer_m3": region.measure_outer,
        "relative_gap": region.relative_gap,
        "iterations": region.iterations,
        "time_s": region.time_s,
    }


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    # The library's default budget: the bounds regions at r >= 0.125
    # m/s^2 are curved and need 416-579 iterations for 1 %.
    tol, max_iter = (0.05, 60) if quick else (0.01, DEFAULT_MAX_ITER_3D)
    lozenges = [
        robust_polyhedron(
            stance,
            acc.lozenge(gm, stance.gravity),
            tol=tol,
            max_iter=max_iter,
        )
        for gm in GMS
    ]
    bounds = [
        bounds_polyhedron(stance, r, tol=tol, max_iter=max_iter) for r in RADII
    ]
    static = static_polygon(stance, tol=1e-3)
    _plot_row(
        lozenges,
        [f"lozenge gm = {gm} m/s^2" for gm in GMS],
        stance,
        "fig04_lozenge",
    )
    _plot_row(
        bounds,
        [f"bounds r = {r} m/s^2" for r in RADII],
        stance,
        "fig05_bounds",
    )
    from robust_region.plotting import plot_region

    figure = plot_region(static, stance, title="Fig. 6: static polygon")
    save_figure(figure, "fig06_static")
    result = {
        "script": "fig04_05_06_regions",
        "quick": quick,
        "tol": tol,
        "fig04_lozenge": [
            _entry(P, gm=gm) for gm, P in zip(GMS, lozenges, strict=True)
        ],
        "fig05_bounds": [
            _entry(P, radius=r) for r, P in zip(RADII, bounds, strict=True)
        ],
        "fig06_static": {
            "area_inner_m2": static.measure_inner,
            "area_outer_m2": static.measure_outer,
        },
    }
    rows = [
        row(
            f"Fig. 4 V(P), lozenge gm = {gm}",
            P.measure_inner,
            "m^3",
            note=f"gap {P.relative_gap:.1%}, {P.iterations} it.",
        )
        for gm, P in zip(GMS, lozenges, strict=True)
    ]
    rows += [
        row(
            f"Fig. 5 V(P), bounds r = {r}",
            P.measure_inner,
            "m^3",
            note=f"gap {P.relative_gap:.1%}, {P.iterations} it.",
        )
        for r, P in zip(RADII, bounds, strict=True)
    ]
    rows.append(
        row(
            "Fig. 6 static polygon area",
            static.measure_inner,
            "m^2",
            authors=STATIC_AREA,
        )
    )
    result["rows"] = rows
    write_json("fig04_05_06_regions", result)
    print_rows("Figs. 4-6: regions of the paper's case", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
