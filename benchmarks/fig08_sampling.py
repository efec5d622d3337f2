"""Fig. 8: computed P versus the convex hull of robust samples.

For ball polytopes G with |G| = 4, 8, 10, 18 vertices (``acc.ball(r, k)``,
vertices on the sphere of radius r around gravity) and residual radii r in
[0.55, 3.55] m/s^2, P is computed by recursive projection (tol 1e-2) on
the paper's stance; CoMs drawn uniformly in the bounding box of
:math:`P_{outer}` are tested for robustness against the 18-vertex ball
``acc.ball(r, 18)`` (one SOCP per point), and the hull H of the robust
samples is compared with :math:`P_{inner}` by eq. (31).

Sizes: the paper uses 20 radii and 10^5 samples per polyhedron
(``--full``, about 2 h here); the default is 8 radii x 2000 samples
(~2 min) and ``--quick`` 3 radii x 300 samples (for ``run_all --quick``).
With few samples the hull of the robust samples is noticeably smaller
than P, so δ is dominated by the sampling density, not by P.

Writes fig08_sampling.png and fig08_sampling.json. Run:
``.venv/bin/python benchmarks/fig08_sampling.py [--quick | --full]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from common import delta, print_rows, row, save_figure, write_json

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.region import robust_polyhedron
from robust_region.sampling import sample_validation

VERTEX_COUNTS = (4, 8, 10, 18)  # |G| of the computed P
TEST_VERTICES = 18  # |G| of the naive test (paper)
RADII = (0.55, 3.55)  # [m/s^2]
SIZES = {  # (number of radii, samples per polyhedron)
    "quick": (3, 300),
    "default": (8, 2000),
    "full": (20, 100_000),
}
SEED = 20180201


def main(quick: bool = False, full: bool = False) -> dict[str, Any]:
    mode = "full" if full else "quick" if quick else "default"
    n_radii, n_samples = SIZES[mode]
    radii = np.linspace(*RADII, n_radii)
    stance = paper_stance()
    rng = np.random.default_rng(SEED)
    entries = []
    start = time.perf_counter()
    for k in VERTEX_COUNTS:
        for r in radii:
            region = robust_polyhedron(stance, acc.ball(r, k, stance.gravity))
            result = sample_validation(
                stance,
                region,
                acc.ball(r, TEST_VERTICES, stance.gravity),
                n_samples,
                rng=rng,
                progress=full,
            )
            entry = {
                "vertices": k,
                "radius": float(r),
                "delta": delta(result.hull, region.inner),
                "delta_outer": delta(result.hull, region.outer),
                "delta_library": result.delta,
                "volume_inner_m3": region.inner.volume,
                "volume_outer_m3": region.outer.volume,
                "volume_hull_m3": result.hull.volume,
                "n_samples": result.n_samples,
                "n_robust": result.n_robust,
                "n_robust_outside_outer": result.n_robust_outside_outer,
                "n_inner_not_robust": result.n_inner_not_robust,
                "region_time_s": region.time_s,
                "sampling_time_s": result.time_s,
            }
            entries.append(entry)
            print(
                f"|G| = {k:2d}  r = {r:4.2f}  delta = {entry['delta']:.4f}"
                f"  robust {result.n_robust}/{result.n_samples}"
                f"  ({result.time_s:.1f} s)",
                flush=True,
            )
    elapsed = time.perf_counter() - start

    figure, ax = plt.subplots(figsize=(6.0, 4.0))
    for k in VERTEX_COUNTS:
        points = [
            (e["radius"], e["delta"]) for e in entries if e["vertices"] == k
        ]
        x, y = np.array(points).T
        ax.plot(x, y, marker="o", label=f"|G| = {k}")
    ax.set_xlabel("margin r [m s^-2]")
    ax.set_ylabel("error δ (eq. 31)")
    ax.set_title(
        f"Fig. 8: hull of robust samples vs P_inner\n"
        f"{n_samples} samples per P, tested with |G| = {TEST_VERTICES}"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    save_figure(figure, "fig08_sampling")

    rows = []
    for k in VERTEX_COUNTS:
        values = [e["delta"] for e in entries if e["vertices"] == k]
        rows.append(
            row(
                f"Fig. 8 max δ over r, |G| = {k}",
                float(max(values)),
                "-",
                paper="< 0.15 (10^5 samples)",
                note=(
                    f"mean {np.mean(values):.3f}; {n_samples} samples, "
                    f"{n_radii} radii"
                ),
            )
        )
    wrong = sum(
        e["n_robust_outside_outer"]
        for e in entries
        if e["vertices"] == TEST_VERTICES
    )
    rows.append(
        row(
            "Fig. 8 robust samples outside P_outer (|G| = 18)",
            float(wrong),
            "points",
            target=0.0,
            note="same G for P and the test: must be 0",
        )
    )
    result = {
        "script": "fig08_sampling",
        "mode": mode,
        "quick": quick,
        "n_radii": n_radii,
        "n_samples": n_samples,
        "test_vertices": TEST_VERTICES,
        "g_convention": "acc.ball(r, k): k vertices on the sphere of "
        "radius r around gravity (regular tetrahedron for 4, Fibonacci "
        "lattice otherwise)",
        "seed": SEED,
        "time_s": elapsed,
        "entries": entries,
        "rows": rows,
    }
    write_json("fig08_sampling", result)
    print_rows("Fig. 8: P versus sampling", rows)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--quick", action="store_true", help="3 radii x 300 samples"
    )
    group.add_argument(
        "--full",
        action="store_true",
        help="the paper's 20 radii x 10^5 samples",
    )
    arguments = parser.parse_args()
    main(quick=arguments.quick, full=arguments.full)
