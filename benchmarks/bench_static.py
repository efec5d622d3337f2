"""Static stability polygon of the paper's 3-contact case (section VI).

Recursive projection (section II-A) to a relative area gap of 1e-3:
median wall time, SOCP count and the split between clarabel and the
geometry. Targets: <= 10 ms; the authors' code (stabilipy, CVXOPT) takes
0.17 s here; the area is 0.29078 m^2.

Run: ``.venv/bin/python benchmarks/bench_static.py [--quick]``.
"""

from __future__ import annotations

from typing import Any

from common import measure, print_rows, quick_flag, row, write_json

from robust_region.examples import paper_stance
from robust_region.region import static_polygon

TIME_TARGET = 10e-3  # [s]
AUTHORS_TIME = 0.17  # [s] stabilipy on this machine class
PAPER_AREA = 0.29078  # [m^2] converged area of the authors' code
TOL = 1e-3  # relative area gap [-]


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    timing, region = measure(
        lambda: static_polygon(stance, tol=TOL), runs=5 if quick else 21
    )
    socp = float(region.timings["socp"])
    geometry = float(region.timings["geometry"])
    result = {
        "script": "bench_static",
        "quick": quick,
        "tol": TOL,
        "time": timing.as_dict(),
        "area_inner_m2": region.measure_inner,
        "area_outer_m2": region.measure_outer,
        "relative_gap": region.relative_gap,
        "iterations": region.iterations,
        "solver_calls": region.solver_calls,
        "split_s": {"socp": socp, "geometry": geometry},
        "rows": [
            row(
                "static polygon to gap 1e-3 (median)",
                timing.median * 1e3,
                "ms",
                cpu=timing.cpu_median * 1e3,
                target=TIME_TARGET * 1e3,
                authors=AUTHORS_TIME * 1e3,
                note=f"{region.solver_calls} SOCPs; SOCP "
                f"{socp * 1e3:.1f} ms, geometry {geometry * 1e3:.1f} ms",
            ),
            row(
                "static polygon area (inner)",
                region.measure_inner,
                "m^2",
                paper=PAPER_AREA,
                authors=PAPER_AREA,
                note=f"outer {region.measure_outer:.5f} m^2",
                lower_is_better=False,
            ),
        ],
    }
    write_json("bench_static", result)
    print_rows("static polygon (paper's 3-contact case)", result["rows"])
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
