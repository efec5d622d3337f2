r"""Section IX over the witness suite: static (S) versus robust (R) postures.

Takes the scenarios of :func:`posture_suite.generate_suite` (witness
postures of talos, g1 and romeo, seed 0) and, for every scenario with a
robust set :math:`G`, solves three postures with the options of
:func:`posture_suite.solve_scenario` (collisions, default environment with
a floor, the scenario's force limit):

* **S**, the static posture;
* **R region**, the robust posture with the CoM in the robust polyhedron,
  :math:`H c(q) \le b` (paper eq. 37, ``formulation="region"``);
* **R direct**, the robust posture with one force set per vertex of
  :math:`G` (paper eq. 38, ``formulation="direct"``).

Each success is verified by :func:`posegen.verify.verify_posture`. The
postures are measured as in :func:`posegen.compare.compare_scenario`
(:func:`posegen.metrics.reference_regions` of S, then
:func:`posegen.metrics.posture_metrics`) and the paper's three claims of
section IX-B are counted as in :func:`posegen.compare.paper_claims`, on
the scenarios where S and R are both verified: R's CoM is farther from
the static polygon's edges, lower, and its normal forces are more evenly
spread (std/mean). A difference within :data:`TIE_TOL` is a tie (e.g.
when S is already robust), counted apart from the confirmations.

The region and direct formulations are compared by the robustness margin
each posture reaches against the shape of :math:`G` at its own contact
points (:func:`robust_region.margin.robustness_margin` on
:func:`posegen.metrics.real_stance`, as
:func:`posegen.result.scenario_document` does), IPOPT iterations, times
and success rates.

The full run solves the scenarios on :data:`WORKERS` Dask worker
processes (:func:`robust_region.scale.dask_client`, with a larger glibc
heap padding, see :func:`_worker_environ`), generating each robot's
scenarios on the workers too; quick mode (a handful of scenarios) runs in
this process.

Run: ``.venv/bin/python benchmarks/sec9_suite.py [--quick]``.
"""

from __future__ import annotations

import math
import resource
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
for _path in (HERE.parent, HERE):
    # The Dask workers import this module by name (its task functions are
    # pickled by reference), so its folder must be importable.
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import posture_suite  # noqa: E402
from common import (  # noqa: E402
    print_rows,
    quick_flag,
    row,
    save_figure,
    write_json,
)

from posegen import (  # noqa: E402
    PostureSolveError,
    solve_posture,
)
from posegen.compare import (  # noqa: E402
    CLAIM_TIE_TOL,
    PAPER_CLAIMS,
    split_gains,
)
from posegen.metrics import (  # noqa: E402
    posture_metrics,
    real_stance,
    reference_regions,
)
from posegen.problem import (  # noqa: E402
    Formulation,
)
from posegen.verify import verify_posture  # noqa: E402
from robust_region.margin import robustness_margin  # noqa: E402

#: Robots of the suite.
ROBOTS: tuple[str, ...] = ("talos", "g1", "romeo")

#: Seed of the suite's generator.
SEED: int = 0

#: Scenarios generated in the full run (split evenly between the robots);
#: at seed 0, 103 of them have a robust G.
FULL_COUNT: int = 126

#: Scenarios generated in quick mode.
QUICK_COUNT: int = 6

#: Dask worker processes of the full run (one per core of the 2-core
#: machine of ``make paper``).
WORKERS: int = 2

#: glibc heap padding of the Dask workers [bytes] (see
#: :func:`_worker_environ`).
WORKER_MALLOC_TOP_PAD: int = 64 * 2**20

#: Differences below this are ties, not confirmations [m or -] (the
#: tolerance of :func:`posegen.compare.paper_claims`).
TIE_TOL: float = CLAIM_TIE_TOL

#: A margin reaches the lozenge's amplitude gm when it is at least
#: ``(1 - MARGIN_RTOL) gm`` [-].
MARGIN_RTOL: float = 1e-3

#: Postures of a scenario: record key -> (robust, formulation).
MODES: dict[str, tuple[bool, Formulation]] = {
    "static": (False, "region"),
    "region": (True, "region"),
    "direct": (True, "direct"),
}

#: Claims of section IX-B: key -> (sentence, metric, sign), those of
#: :func:`posegen.compare.paper_claims`.
CLAIMS = PAPER_CLAIMS

#: Marker colours of the robots in the figures.
COLORS: dict[str, str] = {
    "talos": "tab:blue",
    "g1": "tab:orange",
    "romeo": "tab:green",
}


# ---------------------------------------------------------------------------
# Tasks (module level: the Dask workers import them by name)


def generate_task(robot_name: str, count: int, seed: int) -> dict[str, Any]:
    """Generate one robot's share of the suite.

    :func:`posture_suite.generate_suite` splits its count evenly and
    generates robot by robot from a per-robot random stream, so the
    scenarios of ``generate_suite([robot], count, seed)`` are those of
    that robot in the three-robot suite.

    Args:
        robot_name: Robot catalog name.
        count: Scenarios of this robot.
        seed: Suite seed.

    Returns:
        ``robot``, ``scenarios`` (:class:`posture_suite.SuiteScenario`),
        ``stats`` (:meth:`posture_suite.GenerationStats.to_dict`),
        ``time_s`` and ``cpu_s``, the generation's wall and CPU (user +
        system) times [s].
    """
    start, cpu = time.perf_counter(), _cpu_time()
    stats = posture_suite.GenerationStats()
    scenarios = posture_suite.generate_suite(
        [robot_name], count, seed, stats=stats
    )
    return {
        "robot": robot_name,
        "scenarios": scenarios,
        "stats": stats.to_dict(),
        "time_s": time.perf_counter() - start,
        "cpu_s": _cpu_time() - cpu,
    }


def _cpu_time() -> float:
    """User + system CPU time of this process so far [s]."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _solve_mode(
    scenario: posture_suite.SuiteScenario,
    robust: bool,
    formulation: Formulation,
) -> tuple[dict[str, Any], Any]:
    """Build, solve and verify one posture of a scenario.

    The problem options are those of :func:`posture_suite.solve_scenario`.

    Args:
        scenario: The scenario (with a G when ``robust``).
        robust: Robust posture (lozenge of ``scenario.gm``) or static.
        formulation: ``"region"`` (eq. 37) or ``"direct"`` (eq. 38).

    Returns:
        The record (``status`` ``"solved"``, ``"failed"`` or ``"error"``,
        ``verified``, ``failed`` check names, ``reason``, ``iterations``,
        ``solve_time_s`` the IPOPT time [s], ``wall_time_s`` build + solve
        [s], ``verify_time_s`` [s]) and the solution (None unless solved).
    """
    record: dict[str, Any] = {
        "status": "error",
        "verified": False,
        "failed": [],
        "reason": None,
        "iterations": None,
        "solve_time_s": None,
        "wall_time_s": None,
        "verify_time_s": None,
    }
    start = time.perf_counter()
    try:
        problem = posture_suite.build_scenario_problem(
            scenario, robust, formulation=formulation
        )
        solution = solve_posture(problem)
    except PostureSolveError as error:
        record.update(
            status="failed",
            reason=f"{error.status}: {error.worst_group}",
            iterations=error.iterations,
            wall_time_s=time.perf_counter() - start,
        )
        return record, None
    except Exception as error:  # noqa: BLE001 (recorded, suite goes on)
        record.update(
            reason=f"{type(error).__name__}: {error}",
            wall_time_s=time.perf_counter() - start,
        )
        return record, None
    record.update(
        status="solved",
        iterations=int(solution.iterations),
        solve_time_s=float(solution.time_s),
        wall_time_s=time.perf_counter() - start,
    )
    start = time.perf_counter()
    verification = verify_posture(solution)
    record.update(
        verified=bool(verification.ok),
        failed=[c.name for c in verification.failed],
        reason=None if verification.ok else "verification",
        verify_time_s=time.perf_counter() - start,
    )
    return record, solution


def solve_task(scenario: posture_suite.SuiteScenario) -> dict[str, Any]:
    """Solve, verify and measure S, R region and R direct of a scenario.

    Never raises: solver failures, verification failures and errors of
    the measurements are recorded with their reasons.

    Args:
        scenario: A scenario with a robust G (``scenario.gm`` set).

    Returns:
        A JSON-ready record: the scenario's identity (``name``, ``robot``,
        ``family``, ``n_contacts``, ``gm`` [m/s^2]) and, per mode of
        :data:`MODES`, the :func:`_solve_mode` record plus ``margin``, the
        robustness margin against G's shape at the posture's own contact
        points [m/s^2] (None if not computed), and ``metrics``, the
        :class:`posegen.metrics.PostureMetrics` dict against S's reference
        regions (None without a solved S); ``metrics_error`` says why
        measurements are missing; ``task_time_s`` and ``task_cpu_s`` are
        the task's wall and CPU (user + system) times [s].
    """
    start, cpu = time.perf_counter(), _cpu_time()
    G = scenario.accelerations
    record: dict[str, Any] = {
        "name": scenario.name,
        "robot": scenario.robot,
        "family": scenario.family,
        "n_contacts": scenario.n_contacts,
        "gm": scenario.gm,
        "metrics_error": None,
    }
    solutions = {}
    for mode, (robust, formulation) in MODES.items():
        entry, solution = _solve_mode(scenario, robust, formulation)
        entry["margin"] = None
        entry["metrics"] = None
        if solution is not None and G is not None:
            try:
                entry["margin"] = float(
                    robustness_margin(real_stance(solution), solution.com, G)
                )
            except Exception as error:  # noqa: BLE001 (recorded)
                entry["margin_error"] = f"{type(error).__name__}: {error}"
        record[mode] = entry
        solutions[mode] = solution
    if solutions["static"] is None:
        record["metrics_error"] = "no static posture"
    else:
        try:
            regions = reference_regions(solutions["static"], G)
            for mode, solution in solutions.items():
                if solution is not None:
                    metrics = posture_metrics(solution, regions)
                    record[mode]["metrics"] = metrics.to_dict()
        except Exception as error:  # noqa: BLE001 (recorded)
            record["metrics_error"] = f"{type(error).__name__}: {error}"
    record["task_time_s"] = time.perf_counter() - start
    record["task_cpu_s"] = _cpu_time() - cpu
    return record


# ---------------------------------------------------------------------------
# Running


def _scenario_tasks(
    generations: Iterator[dict[str, Any]],
    sink: list[dict[str, Any]],
    identities: dict[str, dict[str, Any]],
) -> Iterator[tuple[str, tuple[Any, ...]]]:
    """Solve tasks of the scenarios with a G, robot by robot as generated.

    Args:
        generations: :func:`generate_task` results, in any order.
        sink: Receives each generation result, its scenarios replaced by
            their names (``scenarios``, ``with_g``).
        identities: Receives ``name``, ``robot``, ``family``,
            ``n_contacts`` and ``gm`` of each yielded scenario, by name.

    Yields:
        ``(name, (scenario,))`` pairs for
        :func:`robust_region.scale.stream`.
    """
    for generation in generations:
        scenarios = generation.pop("scenarios")
        generation["scenarios"] = [s.name for s in scenarios]
        generation["with_g"] = [s.name for s in scenarios if s.gm is not None]
        sink.append(generation)
        for scenario in scenarios:
            if scenario.gm is not None:
                identities[scenario.name] = {
                    "name": scenario.name,
                    "robot": scenario.robot,
                    "family": scenario.family,
                    "n_contacts": scenario.n_contacts,
                    "gm": scenario.gm,
                }
                yield scenario.name, (scenario,)


def run(
    count: int, seed: int, workers: int | None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Generate the suite and solve every scenario with a G.

    With workers, each robot's generation is a Dask task submitted first;
    the solve tasks of a robot's scenarios are streamed as soon as its
    generation is done, so the workers never wait for the slowest robot.

    Args:
        count: Scenarios to generate (split evenly between :data:`ROBOTS`).
        seed: Suite seed.
        workers: Dask worker processes; None runs everything here.

    Returns:
        The per-scenario records (suite order) and the per-robot
        generation results.
    """
    from robust_region.scale import dask_client, stream

    per_robot = max(1, math.ceil(count / len(ROBOTS)))
    generations: list[dict[str, Any]] = []
    identities: dict[str, dict[str, Any]] = {}
    records: dict[str, dict[str, Any]] = {}
    if workers is None:
        produced = (generate_task(r, per_robot, seed) for r in ROBOTS)
        for name, record in stream(
            solve_task, _scenario_tasks(produced, generations, identities)
        ):
            records[name] = record
    else:
        import dask
        from distributed import as_completed

        with (
            dask.config.set(
                {"distributed.nanny.pre-spawn-environ": _worker_environ()}
            ),
            dask_client(workers=workers) as client,
        ):
            futures = [
                client.submit(generate_task, r, per_robot, seed, pure=False)
                for r in ROBOTS
            ]
            produced = (f.result() for f in as_completed(futures))
            for name, record in stream(
                solve_task,
                _scenario_tasks(produced, generations, identities),
                client=client,
            ):
                records[name] = _lost(identities[name], record)
    order = {robot: k for k, robot in enumerate(ROBOTS)}
    generations.sort(key=lambda g: order[g["robot"]])
    names = [n for g in generations for n in g["with_g"]]
    return [records[n] for n in names], generations


def _worker_environ() -> dict[str, Any]:
    """Dask's worker environment plus ``MALLOC_TOP_PAD_``.

    The scenario generation creates Pinocchio ``Data`` objects at every
    witness (their zero-filled tensors are a few hundred KiB for romeo);
    with glibc's default padding the heap grows and shrinks around each
    one, and every growth page-faults. Measured on romeo's first 5
    scenarios: 25 s user + 40 s system CPU, against 16 s + 0 s with
    :data:`WORKER_MALLOC_TOP_PAD` (the heap then grows by, and keeps,
    that much). The solves are unaffected. Dask's own variables (one BLAS
    / OpenMP thread per worker, its trim threshold) are kept.

    Returns:
        The ``distributed.nanny.pre-spawn-environ`` mapping to use.
    """
    import dask
    import distributed  # noqa: F401 (loads the distributed config)

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    environ["MALLOC_TOP_PAD_"] = WORKER_MALLOC_TOP_PAD
    return environ


def _lost(identity: dict[str, Any], result: Any) -> dict[str, Any]:
    """The record of a task, or a failure record for a lost task.

    Args:
        identity: The scenario's identity (see :func:`_scenario_tasks`).
        result: What :func:`robust_region.scale.stream` yielded: a
            :func:`solve_task` record or a
            :class:`robust_region.scale.TaskLost`.

    Returns:
        The record; every mode of a lost task has status ``"error"``.
    """
    if isinstance(result, dict):
        return result
    reason = f"task lost: {result.error}: {result.message}"
    record: dict[str, Any] = {**identity, "metrics_error": reason}
    for mode in MODES:
        record[mode] = {
            "status": "error",
            "verified": False,
            "failed": [],
            "reason": reason,
            "iterations": None,
            "solve_time_s": None,
            "wall_time_s": None,
            "verify_time_s": None,
            "margin": None,
            "metrics": None,
        }
    return record


# ---------------------------------------------------------------------------
# Statistics


def _finite(values: Sequence[Any]) -> list[float]:
    """The finite numbers of a sequence (None and +-inf dropped)."""
    return [
        float(v)
        for v in values
        if v is not None and isinstance(v, (int, float)) and math.isfinite(v)
    ]


def _median(values: Sequence[Any]) -> float | None:
    """Median of the finite values (None if there are none)."""
    finite = _finite(values)
    return statistics.median(finite) if finite else None


def _ratio(numerator: int, denominator: int) -> float | None:
    """``numerator / denominator``, None for an empty denominator."""
    return numerator / denominator if denominator else None


def _compared(
    records: Sequence[dict[str, Any]], formulation: str
) -> list[dict[str, Any]]:
    """Records whose S and R (of ``formulation``) are verified and measured.

    Args:
        records: Per-scenario records.
        formulation: ``"region"`` or ``"direct"``.

    Returns:
        The records.
    """
    return [
        r
        for r in records
        if r["static"]["verified"]
        and r[formulation]["verified"]
        and r["static"]["metrics"] is not None
        and r[formulation]["metrics"] is not None
    ]


def claim_counts(
    records: Sequence[dict[str, Any]], formulation: str
) -> dict[str, Any]:
    """Confirmations, ties and contradictions of each claim.

    Args:
        records: Per-scenario records (any robots).
        formulation: The R posture compared with S.

    Returns:
        ``compared`` (scenarios with S and R verified),
        ``static_already_robust`` (of those, S's margin reaches gm),
        ``torque_usage_median_change`` (median R - S of max
        :math:`|\\tau_j| / \\tau_j^{max}`, not a claim, [-]) and,
        per claim of :data:`CLAIMS`: ``confirmed``, ``ties``, ``against``
        and their fractions of ``compared`` (None when nothing was
        compared), the ``median_change`` R - S of the metric and the
        names of the scenarios against the claim.
    """
    done = _compared(records, formulation)
    out: dict[str, Any] = {
        "compared": len(done),
        "static_already_robust": sum(
            _reaches(r["static"]["margin"], r["gm"]) for r in done
        ),
    }
    torque = [
        r[formulation]["metrics"]["torque_usage"]
        - r["static"]["metrics"]["torque_usage"]
        for r in done
    ]
    out["torque_usage_median_change"] = _median(torque)
    for key, (_, metric, sign) in CLAIMS.items():
        changes = [
            r[formulation]["metrics"][metric] - r["static"]["metrics"][metric]
            for r in done
        ]
        yes, against, tied = split_gains(
            {r["name"]: sign * d for r, d in zip(done, changes)}, TIE_TOL
        )
        confirmed, ties = len(yes), len(tied)
        out[key] = {
            "confirmed": confirmed,
            "ties": ties,
            "against": len(against),
            "fraction_confirmed": _ratio(confirmed, len(done)),
            "fraction_ties": _ratio(ties, len(done)),
            "fraction_against": _ratio(len(against), len(done)),
            "median_change": _median(changes),
            "against_scenarios": against,
        }
    return out


def _reaches(margin: float | None, gm: float | None) -> bool:
    """Whether a margin reaches the lozenge amplitude ``gm`` [m/s^2]."""
    if margin is None or gm is None or math.isnan(margin):
        return False
    return margin >= (1.0 - MARGIN_RTOL) * gm


def formulation_stats(
    records: Sequence[dict[str, Any]], mode: str
) -> dict[str, Any]:
    """Success, margins, iterations and times of one mode.

    Args:
        records: Per-scenario records.
        mode: A key of :data:`MODES`.

    Returns:
        ``attempted``, ``solved``, ``verified``, ``success_rate`` (verified
        / attempted), ``failures`` (reason -> count), the medians and
        worst values of ``iterations``, ``solve_time_s`` (IPOPT [s]) and
        ``wall_time_s`` (build + solve [s]) over the solved postures, and
        for the verified ones ``margin_median`` / ``margin_min``
        [m/s^2], the ratios margin / gm (``margin_ratio_median``,
        ``margin_ratio_min``) and ``reached_gm`` (margin at least
        ``(1 - MARGIN_RTOL) gm``).
    """
    entries = [(r, r[mode]) for r in records]
    solved = [(r, e) for r, e in entries if e["status"] == "solved"]
    verified = [(r, e) for r, e in solved if e["verified"]]
    failures: Counter[str] = Counter()
    for _, e in entries:
        if e["status"] != "solved":
            failures[f"{e['status']}: {e['reason']}"] += 1
        elif not e["verified"]:
            failures[f"unverified: {', '.join(e['failed'])}"] += 1
    margins = [e["margin"] for _, e in verified]
    ratios = [
        e["margin"] / r["gm"]
        for r, e in verified
        if e["margin"] is not None and r["gm"]
    ]

    def worst(key: str) -> float | None:
        values = _finite([e[key] for _, e in solved])
        return max(values) if values else None

    return {
        "attempted": len(entries),
        "solved": len(solved),
        "verified": len(verified),
        "success_rate": _ratio(len(verified), len(entries)),
        "failures": dict(failures.most_common()),
        "iterations_median": _median([e["iterations"] for _, e in solved]),
        "iterations_max": worst("iterations"),
        "solve_time_median_s": _median([e["solve_time_s"] for _, e in solved]),
        "solve_time_max_s": worst("solve_time_s"),
        "wall_time_median_s": _median([e["wall_time_s"] for _, e in solved]),
        "wall_time_max_s": worst("wall_time_s"),
        "margin_median": _median(margins),
        # -inf (not even in static equilibrium) is a worst case, kept.
        "margin_min": min(
            (m for m in margins if m is not None and not math.isnan(m)),
            default=None,
        ),
        "margin_ratio_median": _median(ratios),
        "margin_ratio_min": min(_finite(ratios), default=None),
        "reached_gm": sum(_reaches(e["margin"], r["gm"]) for r, e in verified),
    }


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Claims and formulation statistics, per robot and overall.

    Args:
        records: Per-scenario records.

    Returns:
        ``claims[formulation][robot or "all"]`` (:func:`claim_counts`)
        and ``formulations[mode][robot or "all"]``
        (:func:`formulation_stats`).
    """
    groups = {"all": list(records)}
    for robot in ROBOTS:
        groups[robot] = [r for r in records if r["robot"] == robot]
    return {
        "claims": {
            formulation: {
                name: claim_counts(group, formulation)
                for name, group in groups.items()
            }
            for formulation in ("region", "direct")
        },
        "formulations": {
            mode: {
                name: formulation_stats(group, mode)
                for name, group in groups.items()
            }
            for mode in MODES
        },
    }


# ---------------------------------------------------------------------------
# Sentences and rows (worded from the numbers)


def _fmt(value: float | None, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (``-`` for None)."""
    return "-" if value is None else f"{value:.{digits}g}"


def claim_sentences(summary: dict[str, Any]) -> list[str]:
    """One Markdown bullet per claim, formulation and robot group.

    Args:
        summary: From :func:`summarize`.

    Returns:
        The bullets.
    """
    lines = []
    for formulation, groups in summary["claims"].items():
        for name, counts in groups.items():
            n = counts["compared"]
            head = (
                f"- R {formulation} vs S, {name}: {n} compared (S and R "
                f"verified), S's margin already reaches gm in "
                f"{counts['static_already_robust']}; "
            )
            parts = []
            for key, (sentence, metric, _) in CLAIMS.items():
                c = counts[key]
                parts.append(
                    f"{sentence}: {c['confirmed']} of {n}, "
                    f"{c['ties']} ties, {c['against']} against "
                    f"(median R - S of {metric}: "
                    f"{_fmt(c['median_change'])})"
                )
            parts.append(
                "median R - S of the torque usage max |tau|/effort: "
                f"{_fmt(counts['torque_usage_median_change'])}"
            )
            lines.append(head + "; ".join(parts) + ".")
    return lines


def formulation_sentences(summary: dict[str, Any]) -> list[str]:
    """Bullets comparing the region and direct formulations (all robots).

    Args:
        summary: From :func:`summarize`.

    Returns:
        The bullets.
    """
    lines = []
    for mode in MODES:
        s = summary["formulations"][mode]["all"]
        text = (
            f"- {mode}: {s['verified']} of {s['attempted']} verified "
            f"({s['solved']} solved); IPOPT iterations median "
            f"{_fmt(s['iterations_median'])}, worst "
            f"{_fmt(s['iterations_max'])}; IPOPT time median "
            f"{_fmt(s['solve_time_median_s'])} s, worst "
            f"{_fmt(s['solve_time_max_s'])} s; build + solve median "
            f"{_fmt(s['wall_time_median_s'])} s, worst "
            f"{_fmt(s['wall_time_max_s'])} s"
        )
        if mode != "static":
            text += (
                f"; margin at the real contacts median "
                f"{_fmt(s['margin_median'])} m/s^2, lowest "
                f"{_fmt(s['margin_min'])} m/s^2; margin / gm median "
                f"{_fmt(s['margin_ratio_median'])}, lowest "
                f"{_fmt(s['margin_ratio_min'])}; {s['reached_gm']} of "
                f"{s['verified']} verified reach gm"
            )
        failures = "; ".join(f"{n} {k}" for k, n in s["failures"].items())
        lines.append(text + (f"; failures: {failures}." if failures else "."))
    return lines


def summary_rows(
    summary: dict[str, Any], n_scenarios: int, wall_time: float
) -> list[dict[str, Any]]:
    """Rows of the comparison table.

    Args:
        summary: From :func:`summarize`.
        n_scenarios: Scenarios with a G.
        wall_time: Wall time of the run [s].

    Returns:
        The rows.
    """
    static = summary["formulations"]["static"]
    rows = [
        row(
            "sec9 suite: scenarios with a robust G",
            float(n_scenarios),
            "-",
            note=", ".join(
                f"{robot} {static[robot]['attempted']}" for robot in ROBOTS
            ),
        ),
        row("sec9 suite: wall time (generate + solve)", wall_time, "s"),
    ]
    for formulation in ("region", "direct"):
        counts = summary["claims"][formulation]["all"]
        for key, (sentence, _, _) in CLAIMS.items():
            c = counts[key]
            rows.append(
                row(
                    f"sec9 R {formulation}: {sentence}",
                    c["fraction_confirmed"],
                    "fraction",
                    paper="claimed",
                    note=(
                        f"{c['confirmed']}/{counts['compared']} confirmed, "
                        f"{c['ties']} ties, {c['against']} against"
                    ),
                    lower_is_better=False,
                )
            )
    for mode in MODES:
        s = summary["formulations"][mode]["all"]
        rows.append(
            row(
                f"sec9 {mode}: verified success rate",
                s["success_rate"],
                "fraction",
                note=f"{s['verified']}/{s['attempted']}",
                lower_is_better=False,
            )
        )
        rows.append(
            row(
                f"sec9 {mode}: IPOPT iterations (median)",
                s["iterations_median"],
                "-",
                note=f"worst {_fmt(s['iterations_max'])}",
            )
        )
        rows.append(
            row(
                f"sec9 {mode}: IPOPT time (median)",
                s["solve_time_median_s"],
                "s",
                note=f"worst {_fmt(s['solve_time_max_s'])} s",
            )
        )
        if mode != "static":
            rows.append(
                row(
                    f"sec9 {mode}: margin / gm at real contacts (median)",
                    s["margin_ratio_median"],
                    "-",
                    note=(
                        f"lowest {_fmt(s['margin_ratio_min'])}; "
                        f"{s['reached_gm']}/{s['verified']} reach gm"
                    ),
                    lower_is_better=False,
                )
            )
    return rows


# ---------------------------------------------------------------------------
# Figures


def _pairs(
    records: Sequence[dict[str, Any]],
    metric: str,
    formulation: str = "region",
) -> dict[str, tuple[list[float], list[float]]]:
    """(S, R) values of a metric per robot, over the compared scenarios."""
    out: dict[str, tuple[list[float], list[float]]] = {}
    for r in _compared(records, formulation):
        s_list, r_list = out.setdefault(r["robot"], ([], []))
        s_list.append(r["static"]["metrics"][metric])
        r_list.append(r[formulation]["metrics"][metric])
    return out


def _scatter(
    axis: Any,
    pairs: dict[str, tuple[list[float], list[float]]],
    *,
    title: str,
    label: str,
    log: bool = False,
    diagonal: str = "R = S",
    overlay: tuple[list[float], list[float]] | None = None,
    overlay_label: str = "",
    axis_names: tuple[str, str] = ("S", "R"),
) -> None:
    """Scatter y against x per robot, with the diagonal.

    Args:
        axis: Matplotlib axes.
        pairs: Per robot, the x and y values (:func:`_pairs`).
        title: Panel title.
        label: Quantity and unit of both axes.
        log: Logarithmic axes (plain tick labels).
        diagonal: Legend of the diagonal.
        overlay: More (x, y) values, all robots, drawn as black crosses.
        overlay_label: Legend of ``overlay``.
        axis_names: Names of the x and y postures.
    """
    from matplotlib import ticker

    values = [v for s, r in pairs.values() for v in (*s, *r)]
    for robot, (s_list, r_list) in pairs.items():
        axis.scatter(
            s_list,
            r_list,
            s=14,
            alpha=0.75,
            color=COLORS.get(robot),
            label=f"{robot} ({len(s_list)})",
        )
    if overlay is not None and overlay[0]:
        values += [*overlay[0], *overlay[1]]
        axis.scatter(
            overlay[0],
            overlay[1],
            s=12,
            marker="x",
            lw=0.7,
            color="k",
            alpha=0.6,
            label=f"{overlay_label} ({len(overlay[0])})",
        )
    if values:
        low, high = min(values), max(values)
        if log:
            low = max(low, 1e-12)
        axis.plot([low, high], [low, high], "k--", lw=0.8, label=diagonal)
    if log:
        axis.set_xscale("log")
        axis.set_yscale("log")
        # Labels at 1, 2, 5 x 10^k over narrow ranges, 10^k otherwise.
        decades = math.log10(high / low) if values else 0.0
        subs = (1.0, 2.0, 5.0) if decades < 2.5 else (1.0,)
        for which in (axis.xaxis, axis.yaxis):
            which.set_major_locator(ticker.LogLocator(subs=subs))
            which.set_major_formatter(ticker.FormatStrFormatter("%g"))
            which.set_minor_formatter(ticker.NullFormatter())
    axis.set_xlabel(f"{axis_names[0]}: {label}")
    axis.set_ylabel(f"{axis_names[1]}: {label}")
    axis.set_title(title, fontsize=9)
    axis.legend(fontsize=7)


def _all_pairs(
    records: Sequence[dict[str, Any]], metric: str, formulation: str
) -> tuple[list[float], list[float]]:
    """(S, R) values of a metric over all robots (:func:`_pairs`)."""
    pairs = _pairs(records, metric, formulation)
    return (
        [v for s, _ in pairs.values() for v in s],
        [v for _, r in pairs.values() for v in r],
    )


def _height_panel(axis: Any, records: Sequence[dict[str, Any]]) -> None:
    """Histogram of the CoM height change R - S, symlog axis [mm].

    Args:
        axis: Matplotlib axes.
        records: Per-scenario records.
    """
    tie = 1e3 * TIE_TOL  # [mm]
    changes = {
        robot: [1e3 * (b - a) for a, b in zip(s, r)]
        for robot, (s, r) in _pairs(records, "com_height").items()
    }
    s_direct, r_direct = _all_pairs(records, "com_height", "direct")
    direct = [1e3 * (b - a) for a, b in zip(s_direct, r_direct)]
    flat = [v for values in changes.values() for v in values] + direct
    bound = max([abs(v) for v in flat] + [10.0 * tie])
    # Bins even in asinh(x / tie): linear in the tie band, log outside.
    edges = np.linspace(-np.arcsinh(bound / tie), np.arcsinh(bound / tie), 31)
    bins = tie * np.sinh(edges)
    if changes:
        axis.hist(
            list(changes.values()),
            bins=bins,
            stacked=True,
            color=[COLORS.get(robot) for robot in changes],
            label=[f"{robot} ({len(v)})" for robot, v in changes.items()],
        )
    if direct:
        axis.hist(
            direct,
            bins=bins,
            histtype="step",
            color="k",
            lw=1.0,
            label=f"R direct, all ({len(direct)})",
        )
    axis.axvspan(
        -tie,
        tie,
        color="grey",
        alpha=0.3,
        label=f"tie (|R - S| < {tie:g} mm)",
    )
    axis.set_xscale("symlog", linthresh=tie)
    axis.set_xlabel("CoM height change R - S [mm] (symlog)")
    axis.set_ylabel("scenarios")
    axis.set_title(
        "CoM height above the lowest contact (< 0: lower)", fontsize=9
    )
    axis.legend(fontsize=7)


def claims_figure(records: Sequence[dict[str, Any]]) -> Any:
    """S versus R distributions of the claimed quantities.

    R region (eq. 37, the paper's) per robot in colour, R direct (eq. 38)
    as black crosses.

    Args:
        records: Per-scenario records.

    Returns:
        The figure.
    """
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(9.0, 7.5))
    panels = (
        (
            axes[0, 0],
            "static_distance",
            "CoM distance to the static polygon's edges",
            "distance [m]",
        ),
        (
            axes[1, 0],
            "force_spread",
            "normal-force spread (lower: more even)",
            "std/mean of normal forces [-]",
        ),
        (
            axes[1, 1],
            "torque_usage",
            "torque usage",
            "max |tau| / effort [-]",
        ),
    )
    for axis, metric, title, label in panels:
        pairs = _pairs(records, metric)
        direct = _all_pairs(records, metric, "direct")
        values = [v for s, r in pairs.values() for v in (*s, *r)]
        _scatter(
            axis,
            pairs,
            title=title,
            label=label,
            log=metric == "static_distance"
            and all(v > 0 for v in values + direct[0] + direct[1]),
            overlay=direct,
            overlay_label="R direct, all",
        )
    _height_panel(axes[0, 1], records)
    n = len(_compared(records, "region"))
    figure.suptitle(
        f"Section IX over the witness suite: S vs R region (eq. 37) in "
        f"colour, {n} scenarios with both verified",
        fontsize=10,
    )
    figure.tight_layout()
    return figure


def formulations_figure(records: Sequence[dict[str, Any]]) -> Any:
    """Region (eq. 37) versus direct (eq. 38): margins, iterations, times.

    Args:
        records: Per-scenario records.

    Returns:
        The figure.
    """
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(9.0, 7.5))
    both = [
        r
        for r in records
        if r["region"]["verified"] and r["direct"]["verified"]
    ]

    def paired(key: str, scale: Callable[[dict[str, Any]], float]) -> Any:
        out: dict[str, tuple[list[float], list[float]]] = {}
        for r in both:
            a, b = r["region"][key], r["direct"][key]
            if a is None or b is None:
                continue
            if not (math.isfinite(a) and math.isfinite(b)):
                continue
            x_list, y_list = out.setdefault(r["robot"], ([], []))
            x_list.append(a / scale(r))
            y_list.append(b / scale(r))
        return out

    for axis, key, scale, title, label in (
        (
            axes[0, 0],
            "margin",
            lambda r: r["gm"],
            "robustness margin at the real contacts",
            "margin / gm [-]",
        ),
        (
            axes[0, 1],
            "iterations",
            lambda r: 1.0,
            "IPOPT iterations",
            "iterations",
        ),
        (
            axes[1, 0],
            "solve_time_s",
            lambda r: 1.0,
            "IPOPT time",
            "time [s]",
        ),
        (
            axes[1, 1],
            "wall_time_s",
            lambda r: 1.0,
            "build + solve wall time",
            "time [s]",
        ),
    ):
        pairs = paired(key, scale)
        positive = all(v > 0 for s, r in pairs.values() for v in (*s, *r))
        _scatter(
            axis,
            pairs,
            title=title,
            label=label,
            log=positive,
            diagonal="direct = region",
            axis_names=("region (eq. 37)", "direct (eq. 38)"),
        )
    axes[0, 0].axhline(1.0, color="grey", lw=0.6)
    axes[0, 0].axvline(1.0, color="grey", lw=0.6)
    figure.suptitle(
        f"Robust postures, region vs direct formulation: {len(both)} "
        "scenarios with both verified",
        fontsize=10,
    )
    figure.tight_layout()
    return figure


# ---------------------------------------------------------------------------
# Entry point


def main(quick: bool = False) -> dict[str, Any]:
    """Run the suite, write ``sec9_suite.json`` and its two figures.

    Args:
        quick: A handful of scenarios, solved in this process.

    Returns:
        The JSON-ready result (``rows``, ``claims``, ``formulations``,
        ``records``, ``sentences``, ``generation``, ``counts``,
        ``wall_time_s``, and ``cpu_s``: the CPU times (user + system) of
        the generation and of the solve tasks [s]).
    """
    start = time.perf_counter()
    count = QUICK_COUNT if quick else FULL_COUNT
    records, generations = run(count, SEED, None if quick else WORKERS)
    wall_time = time.perf_counter() - start
    summary = summarize(records)
    sentences = claim_sentences(summary) + formulation_sentences(summary)
    rows = summary_rows(summary, len(records), wall_time)
    counts: dict[str, Any] = {
        "generated": sum(len(g["scenarios"]) for g in generations),
        "scenarios_with_g": len(records),
        "per_robot": {
            g["robot"]: {
                "generated": len(g["scenarios"]),
                "with_g": len(g["with_g"]),
            }
            for g in generations
        },
    }
    cpu = {
        "generation_s": sum(g["cpu_s"] for g in generations),
        "tasks_s": sum(r.get("task_cpu_s") or 0.0 for r in records),
    }
    result = {
        "script": "sec9_suite",
        "quick": quick,
        "seed": SEED,
        "count": count,
        "robots": list(ROBOTS),
        "workers": None if quick else WORKERS,
        "tie_tol": TIE_TOL,
        "margin_rtol": MARGIN_RTOL,
        "counts": counts,
        "wall_time_s": wall_time,
        "cpu_s": cpu,
        "generation": generations,
        **summary,
        "sentences": sentences,
        "rows": rows,
        "records": records,
    }
    # The JSON first: a figure that fails must not lose the records.
    write_json("sec9_suite", result)
    save_figure(claims_figure(records), "sec9_suite_claims")
    save_figure(formulations_figure(records), "sec9_suite_formulations")
    print_rows("Section IX over the witness suite", rows)
    print(
        f"{counts['generated']} scenarios generated, "
        f"{counts['scenarios_with_g']} with a robust G ("
        + ", ".join(
            f"{robot} {c['with_g']}/{c['generated']}"
            for robot, c in counts["per_robot"].items()
        )
        + f"), in {wall_time:.0f} s; CPU (user + system) "
        f"{cpu['generation_s']:.0f} s generating and {cpu['tasks_s']:.0f} s "
        "solving and measuring"
    )
    print("\n".join(sentences))
    return result


if __name__ == "__main__":
    # Through the module's own name, so that the Dask workers unpickle
    # ``sec9_suite.solve_task`` rather than ``__main__.solve_task``.
    import sec9_suite

    sec9_suite.main(quick_flag(__doc__.splitlines()[0]))
