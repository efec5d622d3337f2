"""Run the paper-reproduction scripts and the benchmarks, write REPORT.md.

``make paper`` runs ``python benchmarks/run_all.py``: the scripts that
reproduce the paper (its figures and tables, section IX over the witness
suite, Fig. 8 at its scale, the recomputation its conclusion asks for),
about 15 minutes on the project's 2-core machine. The engineering
benchmarks of the library's own targets (:data:`ENGINEERING`: cold and
warm posture solves, Dask scale-out, Algorithm 1 at 0.1 %, the viewer's
render time; another 20 minutes) are then reported from their last JSON,
with that run's date, and rerun by ``make bench`` (``--all``). Our
scripts are imported and their ``main(quick)`` called; the scripts of
other modules (``fig12_morphing``, ``bench_kinematics``,
``bench_posture``) are run as subprocesses, with ``--quick`` when they
accept it, and reported as "not available" when absent.

Options:
    --all: also run the :data:`ENGINEERING` benchmarks (``make bench``).
    --quick: the reduced run (small point counts, few iterations).
    --out DIR: write ``DIR/REPORT.md`` and the figures and JSON to
        ``DIR/out/`` (default: ``benchmarks/``, the committed report).
    --skip NAME ...: scripts not to run (e.g. in the tests).
    --reuse NAME ...: our scripts reported from their JSON in OUT/out/
        (the last run's numbers, said so in the report) instead of run.
    --external-timeout S: wall-time cap of each external script [s].
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import common  # noqa: E402

#: Our scripts, in run order.
OWN = (
    "bench_static",
    "bench_robust",
    "fig04_05_06_regions",
    "bench_testing",
    "fig13_14_robust2d",
    "sec9_postures",
    "sec9_suite",
    "bench_framework",
    "bench_batch",
    "bench_geometry",
    "fig08_sampling",
    "bench_update",
    "bench_viewer",
)

#: Benchmarks of the library's engineering targets, not of the paper:
#: run with ``--all`` (``make bench``), else reported from their last
#: JSON (issues 12, 13, 14 and 16).
ENGINEERING = (
    "bench_framework",
    "bench_batch",
    "bench_geometry",
    "bench_viewer",
)

#: Scripts written by other modules, run as subprocesses.
EXTERNAL = (
    "fig12_morphing",
    "bench_kinematics",
    "bench_posture",
)

TITLES = {
    "bench_static": "Static stability polygon (section VI, Fig. 6)",
    "bench_robust": "Robust polyhedron: Fig. 7, Table I, prisms, Fig. 9",
    "fig04_05_06_regions": "Figs. 4-6: regions of the paper's case",
    "bench_testing": "Testing points (section VII-D, Fig. 10)",
    "fig13_14_robust2d": "Robust 2D versus 3D (section VIII-C, Figs. 13-14)",
    "sec9_postures": "Posture generation (section IX)",
    "sec9_suite": "Section IX over the witness suite: S vs R, eq. 37 vs 38",
    "bench_framework": "Posture framework: cold solve and warm re-solve",
    "bench_batch": "Scale-out: regions of random stances on Dask",
    "bench_geometry": "Algorithm 1 at 0.1 %: geometry versus SOCP time",
    "fig08_sampling": "Fig. 8: P versus sampling",
    "bench_update": "Recompute P after contact shifts (issue 13, item 3)",
    "bench_viewer": "Viewer pages: size and headless render time",
    "fig12_morphing": "Fig. 12: morphing",
    "bench_kinematics": "posegen kinematics timings",
    "bench_posture": "posegen posture generator timings",
}

#: The robust polyhedron's conventions (after its targets sentence).
ROBUST_NOTE = (
    "G convention: `acc.lozenge(gm)` is g + (+-gm, 0, 0), g + (0, +-gm, 0),"
    " the 4 vertices of the authors' code; the text's g_i = [+-gm, +-gm, g]"
    " is `acc.square(gm)`, a set sqrt(2) wider, so its P is smaller. "
    "Table I uses ball polytopes of radius 0.55 m/s^2 (regular for 4 and 6 "
    "vertices, Fibonacci otherwise) and the bounds formulation at r = 0.1 "
    "m/s^2 (eq. 8 is conservative: its region shrinks fast with r, see "
    "Figs. 4-6); timings are per 50 random directions with a warm solver. The"
    " prism experiment compares the inner approximations (eq. 31) with the "
    "recursive reference; the reference is capped in wall time (its reached"
    " gap is in the JSON). Fig. 9: the paper fits 147/(0.7 n)^1.1; eq. (32)"
    " predicts a slope of -1 in 3D."
)

#: The absolute gap of P after 50 iterations that the authors' code gives
#: on the paper's stance with the lozenge, over its random directions
#: (measured with their code; the paper prints 0.043) [m^3].
AUTHORS_GAP_RANGE = (0.032, 0.048)

#: The authors' number of SOCPs to classify 10^6 points (section VII-D).
AUTHORS_TESTING_SOCPS = 860


def _paper_ratios(result: dict[str, Any]) -> tuple[float, float] | None:
    """Smallest and largest paper/ours time ratio over rows in seconds."""
    ratios = [
        float(entry["paper"]) / float(entry["ours"])
        for entry in result.get("rows", [])
        if entry.get("unit") == "s"
        and isinstance(entry.get("paper"), (int, float))
        and entry.get("ours")
    ]
    return (min(ratios), max(ratios)) if ratios else None


def _robust_note(result: dict[str, Any]) -> str:
    """bench_robust's note: targets, the 50-iteration gap, the speed-up."""
    parts = [_targets_note(result)]
    gap = next(
        (
            entry["ours"]
            for entry in result.get("rows", [])
            if entry["experiment"].startswith("(a) absolute gap")
        ),
        None,
    )
    if gap is not None:
        low, high = AUTHORS_GAP_RANGE
        where = "inside" if low <= gap <= high else "outside"
        parts.append(
            f"The absolute gap after 50 iterations, {gap:.3f} m^3, is "
            f"{where} the {low}-{high} m^3 range of the authors' code "
            "(paper: 0.043 m^3)."
        )
    ratios = _paper_ratios(result)
    if ratios is not None:
        parts.append(
            f"Against the paper's own times (their machine, CVXOPT) the "
            f"rows with a time are {ratios[0]:.0f}x to {ratios[1]:.0f}x "
            "faster here."
        )
    parts.append(ROBUST_NOTE)
    return " ".join(p for p in parts if p)


def _regions_note(result: dict[str, Any]) -> str:
    """Figs. 4-5's note: how P and the bounds region shrink, gaps reached."""
    tol = float(result.get("tol", 0.0))
    parts = ["Same stance as the paper; volumes are inner approximations."]
    for key, label, unit in (
        ("fig04_lozenge", "Fig. 4, P of the lozenge", "gm"),
        ("fig05_bounds", "Fig. 5, the bounds formulation", "radius"),
    ):
        rows = result.get(key) or []
        if len(rows) < 2:
            continue
        first, last = rows[0], rows[-1]
        ratio = first["volume_inner_m3"] / max(last["volume_inner_m3"], 1e-300)
        gaps = [r["relative_gap"] for r in rows]
        missed = sum(g > tol for g in gaps)
        parts.append(
            f"{label}: {first['volume_inner_m3']:.3g} m^3 at {unit} "
            f"{first[unit]:g} to {last['volume_inner_m3']:.3g} m^3 at "
            f"{last[unit]:g} m/s^2 ({ratio:.3g}x smaller); "
            f"largest gap {max(gaps):.2%}"
            + (
                f", above the requested {tol:.0%} at {missed} of "
                f"{len(rows)} (their iteration budget ran out)."
                if missed
                else f", all within the requested {tol:.0%}."
            )
        )
    return " ".join(parts)


def _testing_note(result: dict[str, Any]) -> str:
    """bench_testing's note, worded from its SOCP count."""
    socps = next(
        (
            entry["ours"]
            for entry in result.get("rows", [])
            if entry["experiment"].startswith("SOCPs to classify")
        ),
        None,
    )
    text = (
        "Incremental projection with random facet choice (VII-B), in "
        "rounds of up to 16 SOCPs per qhull rebuild."
    )
    if socps is not None:
        ratio = socps / AUTHORS_TESTING_SOCPS
        text += (
            f" It needs {socps:.0f} SOCPs, {ratio:.2f}x the authors' "
            f"~{AUTHORS_TESTING_SOCPS}."
        )
    return _targets_note(result) + " " + text


#: Why our numbers differ from the paper's, per script: a text, or a
#: function of the script's result that words it from the numbers.
NOTES: dict[str, Any] = {
    "bench_static": lambda result: _static_note(result),
    "fig08_sampling": lambda result: _fig08_note(result),
    "bench_robust": lambda result: _robust_note(result),
    "fig04_05_06_regions": lambda result: _regions_note(result),
    "bench_testing": lambda result: _testing_note(result),
    "fig13_14_robust2d": (
        "Area error: slice of the 3D inner approximation at c_z = h versus "
        "the robust polygon (eq. 35-36). Volume error: P versus the right "
        "prism over the robust polygon spanning the CoM ball's diameter "
        "(the paper's construction, dashed); dotted: that prism clipped "
        "to the 3D static region (static prism ∩ CoM ball), which removes "
        "the part of the error due only to the ball. The paper notes that "
        "the robust prism is neither inside nor outside P."
    ),
    "bench_batch": (
        "Random stances (robust_region.examples.random_stance, seed 0), "
        "lozenge 0.5 m/s^2, tol 1e-2, in one run: a plain loop over "
        "robust_polyhedron, then the same stances through `run_batch` in "
        "process and on LocalClusters of 1 and 2 single-threaded worker "
        "processes (start-up excluded). The plan for 10^5 - 10^6 stances "
        "derived from these numbers is out/SCALE.md."
    ),
    "sec9_postures": (
        "Scenarios from posegen/scenarios/talos_*.json (random contacts in "
        "the paper; fixed here). The paper's claims (section IX-B): the "
        "robust CoM is farther from the static polygon's edges and lower, "
        "and the normal forces are more evenly spread; each is counted "
        "below on these scenarios, and on the witness suite in "
        "`sec9_suite`."
    ),
}


def _targets_note(result: dict[str, Any]) -> str:
    """One sentence: which rows with a target meet it, which miss it."""
    met, missed = [], []
    for entry in result.get("rows", []):
        if entry.get("target") is None or entry.get("ours") is None:
            continue
        text = f"{entry['experiment']} ({entry['ours']:.3g} {entry['unit']}"
        text += f" vs {entry['target']:.3g})"
        (met if entry.get("meets_target") else missed).append(text)
    parts = []
    if met:
        parts.append("Targets met: " + "; ".join(met) + ".")
    if missed:
        parts.append("Targets missed: " + "; ".join(missed) + ".")
    return " ".join(parts)


def _density_sentence(deltas: list[float], radius: float, listed: str) -> str:
    """Whether δ at |G| = 18 falls with the sample count, from the data."""
    if len(deltas) < 2:
        return ""
    falling = all(a > b for a, b in zip(deltas, deltas[1:], strict=False))
    verdict = (
        "falls as the samples get denser, so the sampling density accounts "
        "for it"
        if falling
        else "does not fall steadily with the sample count, so the sampling "
        "density alone does not account for it"
    )
    return (
        f"The residual δ at |G| = 18 {verdict}: at r = {radius} it is "
        f"{listed} samples."
    )


def _fig08_note(result: dict[str, Any]) -> str:
    """Fig. 8's note: the paper's two statements checked on our data."""
    trends = result["trends"]
    radii = trends["radii"]
    correlations = trends["rank_correlation_with_radius"]
    rising = [k for k, c in correlations.items() if c > 0.5]
    ablation = [e for e in result["ablation"] if not e["circumscribed_test"]]
    dense = {(e["vertices"], e["n_samples"]): e["delta"] for e in ablation}
    counts = sorted({n for _, n in dense})
    density = ", ".join(
        f"{dense[(18, n)]:.3f} at {n:,}" for n in counts if (18, n) in dense
    )
    return (
        f"{result['n_samples']:,} samples per P over {radii} radii, decided "
        "by the certified incremental tester (|G| = 18). The paper: δ is "
        "'very small at high number of vertices' - ours reaches at most "
        f"{trends['max_delta_18']:.3f} for |G| = 18; δ decreases with |G| "
        f"at {trends['decreasing_in_vertices']} of {radii} radii. The "
        "paper: δ 'increases as the residual radius increases' - the rank "
        "correlation of δ with r is "
        + ", ".join(f"{c:+.2f} (|G| = {k})" for k, c in correlations.items())
        + ", so it holds for "
        + (f"|G| = {', '.join(rising)}" if rising else "no |G|")
        + ". "
        + _density_sentence(
            [dense[(18, n)] for n in counts if (18, n) in dense],
            ablation[0]["radius"],
            density,
        )
        + " Circumscribing the test ball's polytope (a conservative test) "
        "instead of inscribing it (the paper's) changes δ as listed in the "
        "ablation rows."
    )


def _static_note(result: dict[str, Any]) -> str:
    """The static polygon's note, worded from its measured numbers."""
    time_ms = result["time"]["median_s"] * 1e3
    socp_ms = result["split_s"]["socp"] * 1e3
    geometry_ms = result["split_s"]["geometry"] * 1e3
    verdict = (
        f"meets the 10 ms target ({time_ms:.1f} ms)"
        if time_ms <= 10.0
        else f"misses the 10 ms target ({time_ms:.1f} ms)"
    )
    return (
        f"The area agrees with the authors' code (0.29078 m^2) to the "
        f"requested 1e-3 gap ({result['area_inner_m2']:.5f} m^2 inner, "
        f"{result['area_outer_m2']:.5f} m^2 outer). Times are for "
        "clarabel (the authors: CVXOPT through stabilipy) on this "
        f"machine; the polygon needs {result['solver_calls']} SOCPs "
        f"({socp_ms:.1f} ms) plus {geometry_ms:.1f} ms of geometry and "
        f"{verdict}."
    )


def run_own(name: str, quick: bool) -> dict[str, Any]:
    """Import a script and call its ``main(quick)``; never raises."""
    start = time.perf_counter()
    try:
        module = importlib.import_module(name)
        result = module.main(quick=quick)
        status = "ok"
    except Exception:  # report the failure, keep running the others
        result = {}
        status = "failed:\n" + traceback.format_exc()
    took = time.perf_counter() - start
    if status == "ok":
        _record_time(name, took)
    return {"name": name, "status": status, "time_s": took, "result": result}


def _record_time(name: str, took: float) -> None:
    """Add the run's wall time to the script's JSON (for ``--reuse``)."""
    from robust_region.files import read_json

    path = common.output_dir() / f"{name}.json"
    try:
        data = read_json(path)
    except Exception:  # the script wrote no JSON: nothing to record
        return
    if isinstance(data, dict):
        data["run_all_time_s"] = took
        common.write_json(name, data)


def reuse_own(name: str, folder: Path) -> dict[str, Any]:
    """A script's entry from its last JSON (``--reuse``); never raises.

    The time is the one :func:`run_own` recorded in the file
    (``run_all_time_s``), None when it has none.
    """
    from robust_region.files import read_json

    try:
        result = read_json(folder / f"{name}.json")
        status = "ok"
    except Exception:  # a missing or broken file is reported, not fatal
        result = {}
        status = "failed:\n" + traceback.format_exc()
    return {
        "name": name,
        "status": status,
        "time_s": result.get("run_all_time_s"),
        "result": result,
        "reused": status == "ok",
    }


def run_external(name: str, quick: bool, timeout: float) -> dict[str, Any]:
    """Run another module's script as a subprocess; never raises."""
    path = HERE / f"{name}.py"
    entry: dict[str, Any] = {"name": name, "status": "not available"}
    if not path.exists():
        return entry
    command = [sys.executable, str(path)]
    if quick and "--quick" in path.read_text():
        command.append("--quick")
    start = time.perf_counter()
    try:
        completed = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
            cwd=HERE.parent,
            env=os.environ.copy(),
        )
    except subprocess.TimeoutExpired:
        entry["status"] = f"timeout after {timeout:.0f} s"
        return entry
    entry["time_s"] = time.perf_counter() - start
    entry["status"] = "ok" if completed.returncode == 0 else "failed"
    entry["command"] = " ".join(Path(c).name for c in command)
    entry["stdout"] = "\n".join(completed.stdout.splitlines()[-60:])
    if completed.returncode != 0:
        entry["stderr"] = "\n".join(completed.stderr.splitlines()[-30:])
    return entry


def _cell(value: Any, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value).replace("|", "/")


def _verdict(value: bool | None) -> str:
    return {True: "yes", False: "**no**", None: "-"}[value]


def summary_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown table of comparison rows."""
    lines = [
        "| experiment | ours (wall) | ours (CPU) | unit | target "
        "| meets (wall / CPU) | paper | authors' code | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        meets = (
            f"{_verdict(r['meets_target'])} / "
            f"{_verdict(r.get('meets_target_cpu'))}"
            if r["target"] is not None
            else "-"
        )
        lines.append(
            f"| {r['experiment']} | {_cell(r['ours'])} "
            f"| {_cell(r.get('cpu'))} | {r['unit']} | {_cell(r['target'])} "
            f"| {meets} | {_cell(r['paper'])} | {_cell(r['authors'])} "
            f"| {_cell(r['note'])} |"
        )
    return lines


#: Reports of the posture fidelity benchmarks, written by their scripts
#: (they take minutes: run them apart from ``make paper``).
FIDELITY_REPORTS = (
    (
        "POSTURE_SUITE.md",
        "python benchmarks/posture_suite.py --count 105 --seed 0 "
        "--report benchmarks/POSTURE_SUITE.md",
    ),
    (
        "PRIMITIVES.md",
        "python benchmarks/primitive_excess.py --out benchmarks/PRIMITIVES.md",
    ),
)


def posture_fidelity_section() -> list[str]:
    """REPORT.md lines embedding the posture fidelity reports.

    The witness suite (``POSTURE_SUITE.md``) and the per-object excess of
    the collision bodies (``PRIMITIVES.md``), as their scripts last wrote
    them; a missing report is named with the command that writes it.
    """
    lines = ["## Posture fidelity: witness suite and collision bodies", ""]
    for name, command in FIDELITY_REPORTS:
        path = HERE / name
        if not path.is_file():
            lines += [f"`benchmarks/{name}` is missing: run `{command}`.", ""]
            continue
        text = path.read_text()
        # Demote the report's headings under this section.
        body = [
            "##" + line if line.startswith("#") else line
            for line in text.splitlines()
        ]
        lines += [*body, "", f"(`{command}`)", ""]
    return lines


def write_report(
    path: Path,
    own: list[dict[str, Any]],
    external: list[dict[str, Any]],
    *,
    quick: bool,
    machine: dict[str, Any],
    load_end: list[float],
    total: float,
) -> None:
    """Write REPORT.md (figure paths relative to the report)."""
    out = Path(os.environ[common.OUT_ENV])
    relative = os.path.relpath(out, path.parent)
    libs = ", ".join(f"{k} {v}" for k, v in machine["libraries"].items())
    lines = [
        "# Benchmarks and paper reproduction",
        "",
        "Audren & Kheddar, *3D robust stability polyhedron in "
        "multi-contact*, T-RO 2018, reproduced with `robust_region` and "
        "`posegen`. Generated by `python benchmarks/run_all.py"
        f"{' --quick' if quick else ''}` (`make paper`; `make bench` "
        "also reruns the engineering benchmarks, "
        f"{', '.join(f'`{n}`' for n in ENGINEERING)}).",
        "",
        f"- date: {machine['date']}",
        f"- mode: {'quick (reduced)' if quick else 'full'}; total "
        f"{total:.0f} s",
        f"- CPU: {machine['cpu']}, {machine['cores']} cores; load average "
        f"at start {machine['load_average']}, at end {load_end}",
        f"- Python {machine['python']}, {machine['platform']}",
        f"- libraries: {libs}",
        "",
        "Times are medians of several runs after a warm-up, on this "
        "machine. *ours (wall)* is the wall-clock time; *ours (CPU)* the "
        "process CPU time of the same runs. When the machine is shared "
        "(load average above the core count), wall times are inflated by "
        "the contention and the CPU time is the better estimate of an "
        "unloaded run. The paper's numbers are from its text (Python + "
        "CVXOPT, 2018 hardware); *authors' code* are the stabilipy "
        "numbers measured for the targets.",
        "",
        "## Summary: ours vs paper vs authors' code vs target",
        "",
    ]
    rows = [r for e in own for r in e["result"].get("rows", [])]
    lines += summary_table(rows)
    lines += ["", "## Scripts", ""]
    for entry in own:
        name = entry["name"]
        lines += [f"### {TITLES.get(name, name)} (`{name}.py`)", ""]
        status = entry["status"]
        if status != "ok":
            lines += ["Status: **failed**", "", "```", status, "```", ""]
            continue
        if entry.get("reused"):
            took = (
                f"{entry['time_s']:.1f} s"
                if entry["time_s"] is not None
                else "time not recorded"
            )
            date = entry["result"].get("machine", {}).get("date", "unknown")
            why = (
                "an engineering benchmark, rerun by `make bench`"
                if name in ENGINEERING and not entry.get("asked")
                else "`--reuse`"
            )
            lines.append(
                f"Status: ok ({took}); not rerun for this report ({why}): "
                f"the numbers of its run of {date}, "
                f"`out/{entry['name']}.json`."
            )
        else:
            lines.append(f"Status: ok, {entry['time_s']:.1f} s.")
        lines.append("")
        if name in NOTES:
            note = NOTES[name]
            text = note(entry["result"]) if callable(note) else note
            lines += [text, ""]
        rows = entry["result"].get("rows", [])
        if rows:
            lines += summary_table(rows) + [""]
        if name == "sec9_postures":
            claims = entry["result"].get("claims", [])
            if claims:
                lines += ["The paper's claims (section IX-B), checked:", ""]
                lines += [*claims, ""]
            for scenario in entry["result"].get("scenarios", []):
                lines.append(
                    f"**{scenario['scenario']}**: {scenario['status']}"
                )
                lines.append("")
                if scenario.get("markdown"):
                    lines += [scenario["markdown"].strip(), ""]
    lines += ["## Scripts of the other modules", ""]
    for entry in external:
        name = entry["name"]
        lines.append(f"### {TITLES.get(name, name)} (`{name}.py`)")
        lines.append("")
        status = entry["status"]
        if status == "not available":
            lines += [f"`benchmarks/{name}.py`: not available.", ""]
            continue
        took = entry.get("time_s")
        lines.append(
            f"Status: {status}"
            + (f", {took:.1f} s" if took is not None else "")
            + (f" (`{entry['command']}`)" if "command" in entry else "")
            + "."
        )
        lines.append("")
        for key in ("stdout", "stderr"):
            if entry.get(key):
                lines += [f"{key}:", "", "```", entry[key], "```", ""]
    lines += posture_fidelity_section()
    lines += ["## Figures", ""]
    for png in sorted(out.glob("*.png")):
        lines += [f"![{png.stem}]({relative}/{png.name})", ""]
    path.write_text("\n".join(lines).rstrip() + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="reduced run")
    parser.add_argument(
        "--all",
        action="store_true",
        help="also run the engineering benchmarks (make bench)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=HERE,
        help="folder of REPORT.md; figures and JSON go to OUT/out/",
    )
    parser.add_argument("--skip", nargs="*", default=[], help="scripts")
    parser.add_argument(
        "--reuse",
        nargs="*",
        default=[],
        help="our scripts to report from their last JSON (not rerun)",
    )
    parser.add_argument(
        "--external-timeout",
        type=float,
        default=None,
        help="cap per external script [s] (default 120 quick, 300 full)",
    )
    args = parser.parse_args(argv)
    report_dir = args.out.resolve()
    os.environ[common.OUT_ENV] = str(report_dir / "out")
    common.output_dir()
    timeout = args.external_timeout or (120.0 if args.quick else 300.0)
    machine = common.machine_info()
    start = time.perf_counter()
    own = []
    for name in OWN:
        if name in args.skip:
            continue
        if name in args.reuse or (
            name in ENGINEERING and not (args.all or args.quick)
        ):
            own.append(reuse_own(name, report_dir / "out"))
            own[-1]["asked"] = name in args.reuse
            print(f"--- {name}: reused", flush=True)
            continue
        print(f"--- {name}", flush=True)
        own.append(run_own(name, args.quick))
        print(f"    {own[-1]['status'].splitlines()[0]}", flush=True)
    external = []
    for name in EXTERNAL:
        if name in args.skip:
            continue
        print(f"--- {name} (external)", flush=True)
        external.append(run_external(name, args.quick, timeout))
        print(f"    {external[-1]['status']}", flush=True)
    total = time.perf_counter() - start
    try:
        load_end = list(os.getloadavg())
    except OSError:
        load_end = []
    report = report_dir / "REPORT.md"
    write_report(
        report,
        own,
        external,
        quick=args.quick,
        machine=machine,
        load_end=load_end,
        total=total,
    )
    print(f"wrote {report} in {total:.0f} s")
    return 0 if all(e["status"] == "ok" for e in own) else 1


if __name__ == "__main__":
    sys.exit(main())
