"""Fig. 8 at the paper's scale: computed P versus the hull of robust samples.

As in the paper (section VI-C): for ball polytopes G with |G| = 4, 8, 10,
18 vertices (``acc.ball(r, k)``: vertices on the sphere of radius r around
gravity) and 20 residual radii r linearly spaced in [0.55, 3.55] m/s^2, P
is computed by recursive projection (tol 1e-2) on the paper's stance;
10^5 CoMs drawn uniformly in the bounding box of :math:`P_{outer}` are
tested for robustness against the 18-vertex ball ``acc.ball(r, 18)``, and
the hull H of the robust samples is compared with :math:`P_{inner}` by the
normalized symmetric difference δ of eq. (31).

The samples are decided by the certified incremental tester
(:func:`robust_region.testing.classify_points`): every decision is backed
by a support point (inside) or a supporting plane (outside), a few hundred
SOCPs per 10^5 samples instead of the paper's one SOCP per sample, so the
whole figure takes minutes. Samples the tester left undecided at its
budget are counted (they must be 0 for the decisions to be certified).

Ablation (at r = 1.5 m/s^2): the sample count 10^3, 10^4, 10^5 for
|G| = 4 and 18, and the test ball's polytope inscribed in the ball (the
paper's, vertices on the sphere) versus circumscribed about it.

The paper gives Fig. 8 as a plot only; its text says that "at high number
of vertices, and at any residual radius, the difference between the two
objects is very small" and that it "increases as the residual radius
increases". Both statements are checked on our numbers and the report's
sentences are worded from them.

The full run computes the entries on :data:`WORKERS` processes (one per
core of the 2-core machine of ``make paper``), each entry with its own
random stream (:data:`SEED` and the entry's index), so the numbers do
not depend on the order the processes finish in; quick mode runs in this
process.

Writes fig08_sampling.png and fig08_sampling.json. Run:
``.venv/bin/python benchmarks/fig08_sampling.py [--quick]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from common import delta, print_rows, row, save_figure, write_json

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.region import robust_polyhedron
from robust_region.sampling import sample_validation

VERTEX_COUNTS = (4, 8, 10, 18)  # |G| of the computed P
TEST_VERTICES = 18  # |G| of the test (paper)
RADII = (0.55, 3.55)  # [m/s^2]
SIZES = {  # (number of radii, samples per polyhedron)
    "quick": (3, 2000),
    "paper": (20, 100_000),
}
ABLATION_RADIUS = 1.5  # [m/s^2]
ABLATION_SAMPLES = (1_000, 10_000, 100_000)
SEED = 20180201
#: Worker processes of the full run (quick mode: 0, this process).
WORKERS = 2


def _entry(
    stance: Any,
    k: int,
    r: float,
    n_samples: int,
    rng: np.random.Generator,
    *,
    circumscribed: bool = False,
) -> dict[str, Any]:
    """P for |G| = k at radius r against the samples' hull."""
    region = robust_polyhedron(stance, acc.ball(r, k, stance.gravity))
    test = acc.ball(
        r, TEST_VERTICES, stance.gravity, circumscribed=circumscribed
    )
    result = sample_validation(
        stance, region, test, n_samples, rng=rng, method="incremental"
    )
    return {
        "vertices": k,
        "radius": float(r),
        "n_samples": result.n_samples,
        "circumscribed_test": circumscribed,
        "delta": delta(result.hull, region.inner),
        "delta_outer": delta(result.hull, region.outer),
        "volume_inner_m3": region.inner.volume,
        "volume_outer_m3": region.outer.volume,
        "volume_hull_m3": result.hull.volume,
        "n_robust": result.n_robust,
        "n_undecided": result.n_undecided,
        "n_robust_outside_outer": result.n_robust_outside_outer,
        "n_inner_not_robust": result.n_inner_not_robust,
        "test_socps": result.n_solved,
        "region_time_s": region.time_s,
        "sampling_time_s": result.time_s,
    }


def _entry_task(
    index: int, k: int, r: float, n_samples: int, circumscribed: bool
) -> dict[str, Any]:
    """One entry on the paper's stance, from its own random stream."""
    rng = np.random.default_rng([SEED, index])
    return _entry(
        paper_stance(), k, r, n_samples, rng, circumscribed=circumscribed
    )


def _run_entries(
    tasks: list[tuple[int, float, int, bool]], workers: int
) -> list[dict[str, Any]]:
    """The entries of ``(k, r, n_samples, circumscribed)`` tasks, in order.

    Args:
        tasks: One tuple per entry.
        workers: Processes (spawned: the caller may hold threads); 0
            computes in this process.

    Returns:
        The entries, in the order of ``tasks``.
    """

    def report(entry: dict[str, Any]) -> None:
        print(
            f"|G| = {entry['vertices']:2d}  r = {entry['radius']:4.2f}  "
            f"n = {entry['n_samples']:6d}  δ = {entry['delta']:.4f}  "
            f"robust {entry['n_robust']}  ({entry['test_socps']} SOCPs, "
            f"{entry['sampling_time_s']:.1f} s)",
            flush=True,
        )

    arguments = [(i, *task) for i, task in enumerate(tasks)]
    if workers == 0:
        entries = []
        for args in arguments:
            entries.append(_entry_task(*args))
            report(entries[-1])
        return entries
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = [pool.submit(_entry_task, *args) for args in arguments]
        entries = []
        for future in futures:
            entries.append(future.result())
            report(entries[-1])
    return entries


def _trends(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The paper's two statements, measured on the main sweep."""
    radii = sorted({e["radius"] for e in entries})
    by = {(e["vertices"], e["radius"]): e["delta"] for e in entries}
    # δ at |G| = 18 is "very small"; δ decreases with |G| at each r.
    decreasing = sum(
        all(
            by[(a, r)] >= by[(b, r)] - 1e-3
            for a, b in zip(VERTEX_COUNTS, VERTEX_COUNTS[1:], strict=False)
        )
        for r in radii
    )
    # δ increases with r: Spearman correlation per |G|.
    correlations = {}
    for k in VERTEX_COUNTS:
        values = np.array([by[(k, r)] for r in radii])
        ranks = np.argsort(np.argsort(values))
        reference = np.arange(len(radii))
        correlations[str(k)] = (
            float(np.corrcoef(ranks, reference)[0, 1])
            if len(radii) > 2
            else float("nan")
        )
    return {
        "radii": len(radii),
        "decreasing_in_vertices": decreasing,
        "max_delta_18": max(by[(TEST_VERTICES, r)] for r in radii),
        "rank_correlation_with_radius": correlations,
    }


def _plot(entries: list[dict[str, Any]], n_samples: int) -> None:
    figure, ax = plt.subplots(figsize=(6.4, 4.2))
    for k in VERTEX_COUNTS:
        points = sorted(
            (e["radius"], e["delta"]) for e in entries if e["vertices"] == k
        )
        x, y = np.array(points).T
        ax.plot(x, y, marker="o", markersize=3, label=f"|G| = {k}")
    ax.set_xlabel("residual radius r [m s^-2]")
    ax.set_ylabel("δ(H, P_inner) (eq. 31)")
    ax.set_title(
        "Fig. 8: hull H of robust samples vs computed P\n"
        f"{n_samples:,} samples per P, decided with |G| = {TEST_VERTICES} "
        "(certified tester)"
    )
    ax.grid(True, alpha=0.3)
    ax.legend(title="vertices of G for P")
    save_figure(figure, "fig08_sampling")


def main(quick: bool = False) -> dict[str, Any]:
    """Run the sweep and the ablation; write the JSON and the figure."""
    mode = "quick" if quick else "paper"
    n_radii, n_samples = SIZES[mode]
    radii = np.linspace(*RADII, n_radii)
    start = time.perf_counter()
    workers = 0 if quick else WORKERS
    sweep = [
        (k, float(r), n_samples, False) for k in VERTEX_COUNTS for r in radii
    ]
    entries = _run_entries(sweep, workers)
    sweep_s = time.perf_counter() - start
    counts = ABLATION_SAMPLES[:2] if quick else ABLATION_SAMPLES
    ablation_tasks = [
        (k, ABLATION_RADIUS, n, False)
        for k in (4, TEST_VERTICES)
        for n in counts
    ] + [(k, ABLATION_RADIUS, counts[-1], True) for k in (4, TEST_VERTICES)]
    ablation = _run_entries(ablation_tasks, workers)
    elapsed = time.perf_counter() - start
    _plot(entries, n_samples)
    trends = _trends(entries)
    undecided = sum(e["n_undecided"] for e in entries + ablation)
    wrong = sum(
        e["n_robust_outside_outer"]
        for e in entries
        if e["vertices"] == TEST_VERTICES
    )
    rows = []
    for k in VERTEX_COUNTS:
        values = [e["delta"] for e in entries if e["vertices"] == k]
        rows.append(
            row(
                f"Fig. 8 δ over r, |G| = {k} (max)",
                float(max(values)),
                "-",
                paper="small at high |G| (plot)",
                note=(
                    f"min {min(values):.3f}, mean {np.mean(values):.3f}; "
                    f"{n_samples:,} samples x {n_radii} radii"
                ),
            )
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
    rows.append(
        row(
            "Fig. 8 samples undecided by the certified tester",
            float(undecided),
            "points",
            target=0.0,
            note="every decision backed by a support point or a plane",
        )
    )
    for entry in ablation:
        test = "circumscribed" if entry["circumscribed_test"] else "inscribed"
        rows.append(
            row(
                f"ablation r = {ABLATION_RADIUS}: |G| = {entry['vertices']}, "
                f"{entry['n_samples']:,} samples, {test} test ball",
                entry["delta"],
                "-",
                note=f"{entry['n_robust']} robust, {entry['test_socps']} "
                "SOCPs",
            )
        )
    print_rows("Fig. 8: P versus sampling", rows)
    result = {
        "script": "fig08_sampling",
        "mode": mode,
        "quick": quick,
        "n_radii": n_radii,
        "n_samples": n_samples,
        "test_vertices": TEST_VERTICES,
        "tester": "robust_region.testing.classify_points (incremental)",
        "g_convention": "acc.ball(r, k): k vertices on the sphere of "
        "radius r around gravity (regular tetrahedron for 4, Fibonacci "
        "lattice otherwise)",
        "seed": SEED,
        "workers": workers,
        "time_s": elapsed,
        "sweep_time_s": sweep_s,
        "trends": trends,
        "entries": entries,
        "ablation": ablation,
        "rows": rows,
    }
    write_json("fig08_sampling", result)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="3 radii x 2000 samples"
    )
    main(quick=parser.parse_args().quick)
