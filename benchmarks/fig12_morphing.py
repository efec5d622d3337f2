"""Fig. 12: morphing between keypoint polyhedra versus direct computation.

G is the lozenge of Fig. 4 (``acc.lozenge(gm)``: g + (+-gm, 0, 0),
g + (0, +-gm, 0)) on the paper's stance, with the scale gm playing the
role of the residual radius r in [0.55, 3.55] m/s^2. Keypoint polyhedra
are computed at ``linspace(0.55, 3.55, n + 1)`` for n = 1, 2, 3 intervals
(the paper's curves "One", "Two", "Three"), and P at 10 intermediate
scales is approximated by

* the paper's morph (common spherical topology around the volume
  centroids, :func:`robust_region.morphing.morph_polyhedra`);
* the Minkowski combination
  (:func:`robust_region.morphing.minkowski_combination`);

between the two bracketing keypoints, and compared with the exactly
computed P (recursive projection, tol 1e-2, inner approximations) by
eq. (31). Optimism is measured as the volume of the morph outside the
exact outer approximation, and certified on random points of that set
with :func:`robust_region.feasibility.is_in_equilibrium` at the exact
scale. The upper keypoint :math:`P(s_{i+1}) \\subseteq P(s)` is the
provably conservative reference.

Writes fig12_morphing.png and fig12_morphing.json (about 1 min; ``--quick``
uses 4 scales). Run:
``.venv/bin/python benchmarks/fig12_morphing.py [--quick]``.
"""

from __future__ import annotations

import time
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from common import (
    delta,
    intersection_measure,
    print_rows,
    quick_flag,
    row,
    save_figure,
    write_json,
)

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.feasibility import is_in_equilibrium
from robust_region.morphing import interpolate_keypoints
from robust_region.polyhedron import Polyhedron
from robust_region.region import robust_polyhedron

RANGE = (0.55, 3.55)  # [m/s^2]
INTERVALS = (1, 2, 3)  # keypoint intervals ("One", "Two", "Three")
METHODS = ("paper", "minkowski")
CERTIFY_POINTS = 20  # random points of (morph minus exact outer) per case
SEED = 20180201
TOL = 1e-2  # relative volume gap of every computed P [-]
VOLUME_TOL = 1e-6  # volume below which a difference is numerical [m^3]
NAMES = {1: "one", 2: "two", 3: "three"}


def _outside_volume(morph: Polyhedron, outer: Polyhedron) -> float:
    """V(M) - V(M ∩ P_outer) [m^3]: volume certified not robust."""
    common = intersection_measure(
        np.vstack([morph.A, outer.A]), np.concatenate([morph.b, outer.b])
    )
    return max(0.0, morph.volume - common)


def _certify(
    stance: Any,
    morph: Polyhedron,
    outer: Polyhedron,
    G: Any,
    rng: np.random.Generator,
) -> tuple[int, int]:
    """Sample points of M outside P_outer; count the non-robust ones."""
    lower, upper = morph.vertices.min(axis=0), morph.vertices.max(axis=0)
    found = np.zeros((0, 3))
    for _ in range(20):
        X = rng.uniform(lower, upper, size=(4000, 3))
        keep = morph.contains(X) & ~outer.contains(X, 1e-6)
        found = np.vstack([found, X[keep]])
        if len(found) >= CERTIFY_POINTS:
            break
    found = found[:CERTIFY_POINTS]
    robust = sum(is_in_equilibrium(stance, x, G) for x in found)
    return len(found), len(found) - int(robust)


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    g = stance.gravity
    scales = np.linspace(*RANGE, 4 if quick else 10)
    keypoints = {n: np.linspace(*RANGE, n + 1) for n in INTERVALS}
    start = time.perf_counter()
    needed = sorted(
        {float(s) for s in scales}
        | {float(s) for ks in keypoints.values() for s in ks}
    )
    regions = {
        s: robust_polyhedron(stance, acc.lozenge(s, g), tol=TOL)
        for s in needed
    }
    rng = np.random.default_rng(SEED)
    entries = []
    for s in scales:
        exact = regions[float(s)]
        G = acc.lozenge(s, g)
        for n in INTERVALS:
            ks = keypoints[n]
            polyhedra = [regions[float(k)].inner for k in ks]
            upper = polyhedra[
                int(np.clip(np.searchsorted(ks, s, side="left"), 0, n))
            ]
            for method in METHODS:
                tic = time.perf_counter()
                morph = interpolate_keypoints(ks, polyhedra, s, method=method)
                morph_time = time.perf_counter() - tic
                outside = _outside_volume(morph, exact.outer)
                tested, not_robust = (0, 0)
                if outside > VOLUME_TOL:
                    tested, not_robust = _certify(
                        stance, morph, exact.outer, G, rng
                    )
                entries.append(
                    {
                        "scale": float(s),
                        "intervals": n,
                        "method": method,
                        "delta": delta(morph, exact.inner),
                        "volume_m3": morph.volume,
                        "volume_exact_inner_m3": exact.inner.volume,
                        "volume_exact_outer_m3": exact.outer.volume,
                        "volume_outside_exact_outer_m3": outside,
                        "certified_points": tested,
                        "certified_not_robust": not_robust,
                        "delta_upper_keypoint": delta(upper, exact.inner),
                        "morph_time_s": morph_time,
                    }
                )
                e = entries[-1]
                print(
                    f"s = {s:4.2f}  {NAMES[n]:5s}  {method:9s}  "
                    f"delta = {e['delta']:.4f}  V = {e['volume_m3']:.4f} "
                    f"(exact {e['volume_exact_inner_m3']:.4f})  outside "
                    f"{outside:.4f} m^3, non-robust {not_robust}/{tested}",
                    flush=True,
                )
    elapsed = time.perf_counter() - start

    figure, (ax_v, ax_d) = plt.subplots(2, 1, figsize=(6.5, 7.0), sharex=True)
    ax_v.plot(
        scales,
        [regions[float(s)].inner.volume for s in scales],
        "k-o",
        label="real",
    )
    styles = {"paper": "-", "minkowski": "--"}
    colors = {1: "C0", 2: "C1", 3: "C2"}
    for n in INTERVALS:
        for method in METHODS:
            sel = [
                e
                for e in entries
                if e["intervals"] == n and e["method"] == method
            ]
            x = [e["scale"] for e in sel]
            label = f"{NAMES[n]} ({method})"
            ax_v.plot(
                x,
                [e["volume_m3"] for e in sel],
                styles[method],
                color=colors[n],
                label=label,
            )
            ax_d.plot(
                x,
                [e["delta"] for e in sel],
                styles[method],
                marker="o",
                color=colors[n],
                label=label,
            )
    ax_v.set_ylabel("volume [m^3]")
    ax_v.legend(fontsize=7)
    ax_v.set_title("Fig. 12: morphing vs direct computation (lozenge G)")
    ax_d.set_xlabel("scale gm (robust radius) [m s^-2]")
    ax_d.set_ylabel("δ (eq. 31)")
    for ax in (ax_v, ax_d):
        ax.grid(True, alpha=0.3)
    save_figure(figure, "fig12_morphing")

    rows = []
    for n in INTERVALS:
        for method in METHODS:
            sel = [
                e
                for e in entries
                if e["intervals"] == n and e["method"] == method
            ]
            outside = [e["volume_outside_exact_outer_m3"] for e in sel]
            optimistic = sum(v > VOLUME_TOL for v in outside)
            rows.append(
                row(
                    f"Fig. 12 max δ, {NAMES[n]} interval(s), {method}",
                    float(max(e["delta"] for e in sel)),
                    "-",
                    paper="< 0.12 if spacing < 2 m/s^2"
                    if method == "paper"
                    else None,
                    note=(
                        f"optimistic at {optimistic}/{len(sel)} scales; "
                        f"max V outside exact {max(outside):.4f} m^3"
                    ),
                )
            )
    result = {
        "script": "fig12_morphing",
        "quick": quick,
        "g_convention": "acc.lozenge(gm): g + (+-gm, 0, 0), g + (0, +-gm, 0)",
        "tol": TOL,
        "scales": scales,
        "keypoints": keypoints,
        "center": "volume centroid",
        "time_s": elapsed,
        "entries": entries,
        "rows": rows,
    }
    write_json("fig12_morphing", result)
    print_rows("Fig. 12: morphing", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
