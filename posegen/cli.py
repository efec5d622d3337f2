"""Command line interface: ``posegen solve | batch | compare | demo``.

Examples::

    posegen solve examples/talos_feet_hand.json --robust --out R.json
    posegen batch examples/talos_*.json --both --out out/batch
    posegen compare examples/talos_feet_hand.json --out out/feet_hand
    posegen demo --out out/demo
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from robots.exceptions import RobotsError
from robust_region.exceptions import RobustRegionError

from .exceptions import PosegenError, ScenarioError

logger = logging.getLogger(__name__)


def _cmd_solve(args: argparse.Namespace) -> int:
    """Solve one posture and write its posture-v1 document."""
    from .result import save_json, scenario_document
    from .scenario import load_scenario
    from .solve import solve_posture

    scenario = load_scenario(args.scenario)
    robust = bool(args.robust)
    problem = scenario.build(robust=robust, formulation=args.mode)
    solution = solve_posture(problem)
    _, document = scenario_document(scenario, solution)
    save_json(document, args.out)
    logger.info(
        "%s posture: %s in %d iterations",
        problem.formulation,
        solution.status,
        solution.iterations,
    )
    return 0


def _cmd_batch(args: argparse.Namespace) -> int:
    """Solve many scenarios into a directory (see :mod:`posegen.batch`).

    Returns:
        0 when every solve is ok (resumed or not), 1 when some failed
        (their records name the error), 2 on usage errors (e.g. a missing
        scenario file, ``--out`` is a file).
    """
    from tqdm.contrib.logging import logging_redirect_tqdm

    from .batch import INDEX_NAME, Mode, solve_batch
    from .exceptions import InvalidInputError

    modes: tuple[Mode, ...] = (
        ("static", "robust")
        if args.both
        else ("robust",)
        if args.robust
        else ("static",)
    )
    try:
        with logging_redirect_tqdm():
            records = solve_batch(
                args.scenarios,
                args.out,
                modes=modes,
                formulation=args.mode,
                resume=args.resume,
                retry_failed=args.retry_failed,
                progress=args.progress,
            )
    except InvalidInputError as exn:
        logger.error("%s", exn)
        return 2
    except KeyboardInterrupt:
        logger.error("interrupted: rerun the same command to resume")
        return 130
    failed = [r for r in records if not r.ok]
    for record in failed:
        logger.warning(
            "%s (%s): %s: %s",
            record.name,
            record.mode,
            record.status,
            record.message,
        )
    resumed = sum(r.resumed for r in records)
    hint = (
        " (--retry-failed re-solves the recorded failures)"
        if any(r.resumed for r in failed)
        else ""
    )
    sys.stdout.write(
        f"{len(records)} solves: {len(records) - len(failed)} ok, "
        f"{len(failed)} failed, {resumed} of them from an earlier run; "
        f"index {Path(args.out) / INDEX_NAME}{hint}\n"
    )
    return 1 if failed else 0


def _cmd_compare(args: argparse.Namespace) -> int:
    """Solve S and R, write both postures and the table."""
    from .compare import compare_scenario
    from .result import posture_to_dict, save_json
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    comparison = compare_scenario(scenario, formulation=args.mode)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_json(
        posture_to_dict(
            comparison.static, margin=comparison.static_metrics.margin
        ),
        out / "static.json",
    )
    save_json(
        posture_to_dict(
            comparison.robust, margin=comparison.robust_metrics.margin
        ),
        out / "robust.json",
    )
    save_json(comparison.to_dict(), out / "comparison.json")
    (out / "comparison.md").write_text(comparison.markdown())
    sys.stdout.write(comparison.markdown())
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo of :mod:`posegen.demo`."""
    try:
        from .demo import run_demo  # type: ignore[attr-defined]
    except ImportError as exn:
        logger.error("posegen.demo is not available: %s", exn)
        return 2
    run_demo(Path(args.out), live=args.live)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``posegen``."""
    parser = argparse.ArgumentParser(
        prog="posegen", description="Robust multi-contact postures."
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log at INFO level"
    )
    commands = parser.add_subparsers(dest="command", required=True)

    solve = commands.add_parser("solve", help="solve one posture")
    solve.add_argument("scenario", type=Path, help="scenario JSON file")
    kind = solve.add_mutually_exclusive_group()
    kind.add_argument(
        "--static", action="store_true", help="static posture (default)"
    )
    kind.add_argument(
        "--robust", action="store_true", help="robust posture (needs G)"
    )
    solve.add_argument(
        "--mode",
        choices=("region", "direct"),
        default="region",
        help="H c <= b from a region, or one force set per g_k",
    )
    solve.add_argument("--out", type=Path, required=True, help="RESULT.json")
    solve.set_defaults(func=_cmd_solve)

    batch = commands.add_parser(
        "batch",
        help="solve many scenarios into a directory (resumable)",
        description="Solve scenario files in one process: DIR/<stem>.json "
        "(DIR/<stem>.static.json and .robust.json with --both) and one "
        "record per solve in DIR/index.jsonl. Rerunning the command "
        "skips the solves already recorded. Exit code 0 if all are ok, 1 "
        "if some failed, 2 on usage errors.",
    )
    batch.add_argument(
        "scenarios",
        type=Path,
        nargs="+",
        metavar="SCENARIO",
        help="scenario JSON files",
    )
    kind = batch.add_mutually_exclusive_group()
    kind.add_argument(
        "--static", action="store_true", help="static postures (default)"
    )
    kind.add_argument(
        "--robust", action="store_true", help="robust postures (need G)"
    )
    kind.add_argument(
        "--both", action="store_true", help="static and robust postures"
    )
    batch.add_argument(
        "--mode",
        choices=("region", "direct"),
        default="region",
        help="H c <= b from a region, or one force set per g_k",
    )
    batch.add_argument("--out", type=Path, required=True, help="directory")
    batch.add_argument(
        "--retry-failed",
        action="store_true",
        help="re-solve the scenarios whose record is a failure",
    )
    batch.add_argument(
        "--no-resume",
        dest="resume",
        action="store_false",
        help="re-solve everything, replacing the records",
    )
    batch.add_argument(
        "--no-progress",
        dest="progress",
        action="store_false",
        help="no progress bar on stderr",
    )
    batch.set_defaults(func=_cmd_batch)

    compare = commands.add_parser("compare", help="static vs robust posture")
    compare.add_argument("scenario", type=Path, help="scenario JSON file")
    compare.add_argument(
        "--mode",
        choices=("region", "direct"),
        default="region",
        help="formulation of the robust posture",
    )
    compare.add_argument("--out", type=Path, required=True, help="directory")
    compare.set_defaults(func=_cmd_compare)

    demo = commands.add_parser("demo", help="run the demo")
    demo.add_argument("--out", type=Path, default=Path("out/demo"))
    demo.add_argument("--live", action="store_true", help="live viewer")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``posegen``.

    Returns:
        0 on success, 1 on an error of posegen, robust_region or robots
        (logged on one line: e.g. a failed solve, or an unbounded region
        that needs the scenario's ``com_ball`` / ``force_limit``), 2 on
        usage errors and malformed scenarios. ``batch`` records the
        errors of its scenarios and returns 1 if any failed.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except ScenarioError as exn:
        logger.error("%s", exn)
        return 2
    except (PosegenError, RobustRegionError, RobotsError) as exn:
        logger.error("%s: %s", type(exn).__name__, exn)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
