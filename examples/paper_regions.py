# /// script
# requires-python = ">=3.10"
# dependencies = ["robust-posegen"]
# ///
"""The paper's 3-contact case: static polygon, robust polyhedron, margin."""

from pathlib import Path

import numpy as np

import robust_region as rr
from robust_region.examples import paper_stance
from robust_region.plotting import save_region_plot


def main(out: Path = Path("out/examples")) -> None:
    """Compute and plot the regions of section VI, print their numbers."""
    out.mkdir(parents=True, exist_ok=True)
    stance = paper_stance()
    polygon = rr.static_polygon(stance, tol=1e-3)
    print(
        f"static polygon: {polygon.measure_inner:.5f} m^2 "
        f"({polygon.solver_calls} SOCPs, {1e3 * polygon.time_s:.1f} ms)"
    )
    G = rr.lozenge(0.55, stance.gravity)
    for method in ("recursive", "prisms"):
        P = rr.robust_polyhedron(stance, G, method=method, tol=1e-2)
        print(
            f"robust polyhedron ({method}): inner {P.measure_inner:.4f} m^3, "
            f"outer {P.measure_outer:.4f} m^3, {P.solver_calls} SOCPs, "
            f"{1e3 * P.time_s:.0f} ms"
        )
    com = np.zeros(3)
    margin = rr.robustness_margin(stance, com, G)
    print(f"robustness margin of the CoM at the origin: {margin:.3f} m/s^2")
    save_region_plot(polygon, out / "paper_static.png", stance=stance)
    save_region_plot(P, out / "paper_robust.png", stance=stance)
    rr.save_region(P, out / "paper_robust.json")
    print(f"plots and region written to {out}/")


if __name__ == "__main__":
    main()
