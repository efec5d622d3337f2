"""The reduced benchmark run: every script writes its JSON and REPORT.md.

Runs ``benchmarks/run_all.py --quick`` into a temporary folder (the
committed ``benchmarks/REPORT.md`` is untouched) without the scripts of
the other modules, which have their own tests.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

EXTERNAL = ("fig12_morphing", "bench_kinematics")

#: Dotted paths that must hold finite numbers in each script's JSON.
EXPECTED = {
    "bench_static": [
        "time.median_s",
        "time.cpu_median_s",
        "area_inner_m2",
        "area_outer_m2",
        "solver_calls",
        "split_s.socp",
        "split_s.geometry",
    ],
    "bench_robust": [
        "a_fig07.time.median_s",
        "a_fig07.gap_m3",
        "a_fig07.breakdown_s.init",
        "a_fig07.breakdown_s.hull",
        "b_one_percent.time.median_s",
        "c_table1.table.bounds.time_s",
        "c_table1.table.18.time_s",
        "d_prisms.delta",
        "d_prisms.chosen_tol",
        "d_prisms.time.median_s",
        "e_fig09.slope",
        "e_fig09.final_gap_m3",
    ],
    "fig04_05_06_regions": [
        "fig06_static.area_inner_m2",
    ],
    "bench_testing": [
        "largest.median_time_s",
        "largest.mean_solver_calls",
        "margin.median_s",
        "margin.value",
        "scale.peak_mb",
        "scale.wall_s",
        "scale.extra_bytes_per_point",
    ],
    "fig13_14_robust2d": [
        "max_area_error",
        "max_volume_error",
        "max_volume_error_clipped",
    ],
    "sec9_postures": ["ok"],
    "sec9_suite": [
        "counts.scenarios_with_g",
        "claims.region.all.compared",
        "claims.region.all.farther.confirmed",
        "claims.region.all.lower.ties",
        "formulations.region.all.success_rate",
        "formulations.direct.all.success_rate",
        "formulations.direct.all.iterations_median",
        "wall_time_s",
    ],
    "fig08_sampling": [
        "trends.max_delta_18",
        "trends.decreasing_in_vertices",
        "sweep_time_s",
    ],
    "bench_geometry": [
        f"{case}.{gap}.{key}"
        for case in ("paper", "grasp", "stairs")
        for gap in ("gap_1pct", "gap_01pct")
        for key in ("ratio_wall", "ratio_cpu", "wall_s", "socp_wall_s")
    ],
    "bench_batch": [
        "throughput_per_s.plain",
        "throughput_per_s.dask_2",
        "scaling_efficiency",
        "batch_overhead_per_task_s",
        "dask_2.worker_peak_memory_bytes",
        "sizes.region_file_mean_bytes",
    ],
    "bench_update": [
        "one_cm.median_s",
        "one_cm.scratch_median_s",
        "one_cm.speedup",
        "track.median_s",
        "max_relative_gap",
    ],
}

FIGURES = (
    "fig08_sampling",
    "fig04_lozenge",
    "fig05_bounds",
    "fig06_static",
    "fig07_breakdown",
    "fig09_sphere",
    "fig10_testing",
    "fig13_prisms",
    "fig14_robust2d",
)


def _get(data: dict, dotted: str):
    for key in dotted.split("."):
        data = data[key]
    return data


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    import common
    import run_all

    mp = pytest.MonkeyPatch()
    mp.setenv(common.OUT_ENV, str(out / "out"))  # restored afterwards
    try:
        code = run_all.main(
            [
                "--quick",
                "--out",
                str(out),
                "--skip",
                *EXTERNAL,
                "bench_posture",
                "bench_framework",
                "bench_viewer",
            ]
        )
    finally:
        mp.undo()
    return code, out


def test_run_all_succeeds_and_writes_report(quick_run):
    code, out = quick_run
    assert code == 0
    report = (out / "REPORT.md").read_text()
    assert "## Summary: ours vs paper vs authors' code vs target" in report
    assert "| experiment | ours (wall) |" in report
    for figure in FIGURES:
        assert f"(out/{figure}.png)" in report
    assert "failed" not in report.split("## Scripts of the other")[0]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_json_has_finite_numbers(quick_run, name):
    _, out = quick_run
    data = json.loads((out / "out" / f"{name}.json").read_text())
    assert data["quick"] is True
    assert data["machine"]["cores"] >= 1
    for dotted in EXPECTED[name]:
        value = _get(data, dotted)
        assert isinstance(value, (int, float)), dotted
        assert math.isfinite(value), dotted
    for row in data["rows"]:
        assert set(row) >= {"experiment", "ours", "unit", "target", "paper"}
        assert row["ours"] is None or math.isfinite(row["ours"])


def test_figures_are_small_pngs(quick_run):
    _, out = quick_run
    for figure in FIGURES:
        path = out / "out" / f"{figure}.png"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size < 400_000


def test_quick_results_are_sane(quick_run):
    _, out = quick_run
    static = json.loads((out / "out" / "bench_static.json").read_text())
    assert static["area_inner_m2"] <= static["area_outer_m2"]
    assert abs(static["area_inner_m2"] - 0.29078) < 2e-3
    robust = json.loads((out / "out" / "bench_robust.json").read_text())
    fig07 = robust["a_fig07"]
    assert fig07["volume_inner_m3"] <= fig07["volume_outer_m3"]
    assert fig07["iterations"] == 50
    assert robust["e_fig09"]["slope"] < 0
    robust2d = json.loads((out / "out" / "fig13_14_robust2d.json").read_text())
    assert robust2d["max_area_error"] < 0.05
