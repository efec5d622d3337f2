"""Recomputing P after a contact shift (issue 13, item 3; paper sec. IX).

The paper's case (three contacts, lozenge G of 0.55 m/s^2, relative gap
1 %): the region is tracked once (``track_polyhedron``), then contact p1
is moved by 1 mm ... 10 cm in random directions and the region of each
new stance is recomputed by ``update_polyhedron``. Reported: the median
time per shift size (three directions, median of several runs each)
against a computation from scratch of the same stances in the same run
(``robust_polyhedron(method="recursive")``, the baseline), the path
taken (reuse, refine, full), how many old directions were certified
without clarabel, and the agreement with the scratch region (each inner
approximation inside the other's outer one), and the fallback when a
contact is added. Target: <= 10 ms after a 1 cm shift.

The same stances are also computed by the second route, which needs no
safeguard and reuses no certificate: Algorithm 1 started from the
directions of the original stance's region
(``robust_polyhedron(new, G, directions=P.directions)``).

Run: ``.venv/bin/python benchmarks/bench_update.py [--quick]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from common import measure, print_rows, quick_flag, row, write_json

from robust_region import accelerations as acc
from robust_region.contacts import Contact
from robust_region.examples import paper_stance
from robust_region.region import robust_polyhedron
from robust_region.stance import Stance
from robust_region.update import track_polyhedron, update_polyhedron

GM = 0.55  # [m/s^2]
TOL = 1e-2  # relative volume gap [-]
TARGET = 10e-3  # [s] after a 1 cm shift
SHIFTS = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1)  # [m]
QUICK_SHIFTS = (1e-3, 1e-2, 1e-1)  # [m]
CONTACT = 0  # p1
SLACK = 1e-6  # [m] accepted when checking one inner inside another outer


def shifted(stance: Stance, delta: np.ndarray) -> Stance:
    """The stance with contact :data:`CONTACT` moved by ``delta`` [m]."""
    return stance.with_contact_moved(CONTACT, delta)


def nested(inner: Any, outer: Any) -> bool:
    """Whether every vertex of ``inner`` satisfies ``outer`` (+ SLACK)."""
    values = np.asarray(inner.vertices) @ np.asarray(outer.A).T
    return bool(np.all(values <= np.asarray(outer.b) + SLACK))


def agree(a: Any, b: Any) -> bool:
    """Whether two regions bound one set: each inner in the other outer."""
    return nested(a.inner, b.outer) and nested(b.inner, a.outer)


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    G = acc.lozenge(GM, stance.gravity)
    runs = 3 if quick else 7
    shifts = QUICK_SHIFTS if quick else SHIFTS
    directions = 1 if quick else 3
    rng = np.random.default_rng(0)
    track_timing, tracked = measure(
        lambda: track_polyhedron(stance, G, tol=TOL), runs=1 if quick else 3
    )
    # The second route: Algorithm 1 started from P's directions (no
    # certificates reused, any stance).
    reference = robust_polyhedron(stance, G, tol=TOL)
    curve: list[dict[str, Any]] = []
    for size in shifts:
        samples: list[dict[str, Any]] = []
        for _ in range(directions):
            u = rng.normal(size=3)
            new = shifted(stance, size * u / np.linalg.norm(u))

            def update(new: Stance = new) -> Any:
                return update_polyhedron(tracked, new)

            def scratch_run(new: Stance = new) -> Any:
                return robust_polyhedron(new, G, tol=TOL)

            def start_run(new: Stance = new) -> Any:
                return robust_polyhedron(
                    new, G, tol=TOL, directions=reference.directions
                )

            timing, updated = measure(update, runs=runs)
            base, scratch = measure(scratch_run, runs=max(1, runs // 2))
            started_timing, started = measure(start_run, runs=runs)
            report = updated.update
            samples.append(
                {
                    "median_s": timing.median,
                    "cpu_median_s": timing.cpu_median,
                    "scratch_median_s": base.median,
                    "scratch_cpu_median_s": base.cpu_median,
                    "path": report.path,
                    "reused": report.reused,
                    "resolved": report.resolved,
                    "refined": report.refined,
                    "relative_gap": updated.relative_gap,
                    "scratch_relative_gap": scratch.relative_gap,
                    "agrees": agree(updated, scratch),
                    "inner_m3": updated.measure_inner,
                    "scratch_inner_m3": scratch.measure_inner,
                    "start_median_s": started_timing.median,
                    "start_cpu_median_s": started_timing.cpu_median,
                    "start_socps": started.solver_calls,
                    "start_iterations": started.iterations,
                    "start_relative_gap": started.relative_gap,
                    "start_agrees": agree(started, scratch),
                    "scratch_socps": scratch.solver_calls,
                }
            )
        curve.append(
            {
                "shift_m": size,
                "median_s": float(np.median([s["median_s"] for s in samples])),
                "cpu_median_s": float(
                    np.median([s["cpu_median_s"] for s in samples])
                ),
                "scratch_median_s": float(
                    np.median([s["scratch_median_s"] for s in samples])
                ),
                "scratch_cpu_median_s": float(
                    np.median([s["scratch_cpu_median_s"] for s in samples])
                ),
                "start_median_s": float(
                    np.median([s["start_median_s"] for s in samples])
                ),
                "start_cpu_median_s": float(
                    np.median([s["start_cpu_median_s"] for s in samples])
                ),
                "samples": samples,
            }
        )
    # Fallback: a contact added (another structure) is computed afresh.
    more = stance.replace(
        contacts=list(stance.contacts)
        + [Contact((0.1, 0.1, 0.0), (0.0, 0.0, 1.0), 0.5, "extra")]
    )
    fallback_timing, fallback = measure(
        lambda: update_polyhedron(tracked, more), runs=1 if quick else 3
    )
    scratch_more, _ = measure(
        lambda: robust_polyhedron(more, G, tol=TOL), runs=1 if quick else 3
    )
    one_cm = next(c for c in curve if c["shift_m"] == 1e-2)
    one_cm["speedup"] = one_cm["scratch_median_s"] / one_cm["median_s"]
    one_cm["speedup_cpu"] = (
        one_cm["scratch_cpu_median_s"] / one_cm["cpu_median_s"]
    )
    largest = curve[-1]
    all_agree = all(
        s["agrees"] and s["start_agrees"] for c in curve for s in c["samples"]
    )
    gaps = [s["relative_gap"] for c in curve for s in c["samples"]]
    rows = [
        row(
            "update after a 1 cm shift (median)",
            one_cm["median_s"] * 1e3,
            "ms",
            cpu=one_cm["cpu_median_s"] * 1e3,
            target=TARGET * 1e3,
            note=(
                f"{one_cm['speedup']:.1f}x faster than from scratch "
                f"({one_cm['speedup_cpu']:.1f}x CPU); paths "
                + ", ".join(s["path"] for s in one_cm["samples"])
            ),
        ),
        row(
            "from scratch to 1 %, same stances (median)",
            one_cm["scratch_median_s"] * 1e3,
            "ms",
            cpu=one_cm["scratch_cpu_median_s"] * 1e3,
            note="robust_polyhedron(method='recursive'), the baseline",
        ),
        row(
            "start from P's directions after 1 cm (median)",
            one_cm["start_median_s"] * 1e3,
            "ms",
            cpu=one_cm["start_cpu_median_s"] * 1e3,
            note=(
                "robust_polyhedron(..., directions=P.directions), any "
                "stance; SOCPs/iterations "
                + ", ".join(
                    f"{s['start_socps']}/{s['start_iterations']}"
                    for s in one_cm["samples"]
                )
                + " (scratch "
                + ", ".join(str(s["scratch_socps"]) for s in one_cm["samples"])
                + f"); P has {len(reference.directions)} directions"
            ),
        ),
        row(
            "track_polyhedron, once (median)",
            track_timing.median * 1e3,
            "ms",
            cpu=track_timing.cpu_median * 1e3,
            note=f"refines to {tracked.relative_gap:.4f}; "
            f"{len(tracked.record)} directions",
        ),
    ]
    rows.append(
        row(
            "update after a contact is added (fallback)",
            fallback_timing.median * 1e3,
            "ms",
            cpu=fallback_timing.cpu_median * 1e3,
            note=(
                f"path {fallback.update.path}: {fallback.update.reason}; "
                f"scratch {scratch_more.median * 1e3:.0f} ms"
            ),
        )
    )
    for c in curve:
        rows.append(
            row(
                f"update after {c['shift_m'] * 100:g} cm (median)",
                c["median_s"] * 1e3,
                "ms",
                cpu=c["cpu_median_s"] * 1e3,
                note=(
                    "scratch "
                    f"{c['scratch_median_s'] * 1e3:.0f} ms, start from P's "
                    f"directions {c['start_median_s'] * 1e3:.0f} ms; "
                    + "; ".join(
                        f"{s['path']} {s['reused']}/{s['resolved']}"
                        f"/{s['refined']}"
                        for s in c["samples"]
                    )
                    + " (reused/re-solved/new)"
                ),
            )
        )
    result = {
        "script": "bench_update",
        "quick": quick,
        "tol": TOL,
        "gm": GM,
        "track": track_timing.as_dict() | {"directions": len(tracked.record)},
        "curve": curve,
        "one_cm": one_cm,
        "largest_shift": {
            "shift_m": largest["shift_m"],
            "paths": [s["path"] for s in largest["samples"]],
            "median_s": largest["median_s"],
        },
        "fallback": fallback_timing.as_dict()
        | {
            "path": fallback.update.path,
            "reason": fallback.update.reason,
            "scratch_median_s": scratch_more.median,
        },
        "agrees_with_scratch": all_agree,
        "max_relative_gap": max(gaps),
        "rows": rows,
    }
    write_json("bench_update", result)
    print_rows("update after contact shifts (issue 13, item 3)", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
