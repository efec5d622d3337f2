"""Command line interface: ``posegen solve | batch | compare | demo``.

Examples::

    posegen solve talos_feet_hand --robust --out R.json
    posegen batch talos_feet talos_foot_hand --both --out out/batch
    posegen compare talos_feet_hand --out out/feet_hand
    posegen demo --out out/demo

Every problem prints one line ``posegen: error: <message>`` on stderr
(warnings ``posegen: warning: ...``). Exit codes: 0 on success, 2 for
bad input (an unreadable or malformed scenario, named in the message;
an output that is the scenario or cannot be written), 1 when a solve
fails, 130 when interrupted (Ctrl-C). Outputs are checked before any
work and written atomically (:mod:`robust_region.files`): a failed or
interrupted run leaves an existing output as it was.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from robots.exceptions import RobotsError
from robust_region import __version__
from robust_region.cli import (
    QUIET_HELP,
    ArgumentParser,
    add_quiet_option,
    error_line,
    progress_of,
    setup_logging,
)
from robust_region.exceptions import (
    FormatError,
    InvalidInputError,
    RobustRegionError,
)
from robust_region.files import check_output, make_directory, refuse_same_file

from .exceptions import PosegenError, ScenarioError

logger = logging.getLogger(__name__)

#: Name of the command in its messages.
PROG = "posegen"

EXIT_INPUT = 2
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130

#: Files ``posegen compare`` writes into its ``--out`` directory.
COMPARE_FILES = (
    "static.json",
    "robust.json",
    "comparison.json",
    "comparison.md",
)


def _prepare_outputs(
    outputs: Sequence[Path], inputs: Sequence[Path | None]
) -> None:
    """Refuse outputs that are inputs or cannot be written, before work.

    Args:
        outputs: The files the command will write.
        inputs: The files it reads (None entries are skipped).

    Raises:
        robust_region.exceptions.InvalidInputError: Naming the output.
    """
    for out in outputs:
        refuse_same_file(out, inputs)
        check_output(out)


def _cmd_solve(args: argparse.Namespace) -> int:
    """Solve one posture and write its posture-v1 document."""
    from .result import save_json, scenario_document
    from .scenario import load_scenario
    from .solve import solve_posture

    _prepare_outputs([args.out], [args.scenario])
    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    robust = bool(args.robust)
    if progress_of(args):
        # Loading the robot and building the NLP take seconds: say so.
        print(
            f"posegen: {scenario.name}: loading {scenario.robot} and "
            f"building the {'robust' if robust else 'static'} problem...",
            file=sys.stderr,
            flush=True,
        )
    problem = scenario.build(robust=robust, formulation=args.mode)
    solution = solve_posture(problem)
    margin, document = scenario_document(scenario, solution)
    save_json(document, args.out)
    com = ", ".join(f"{x:.3f}" for x in solution.com)
    robustness = (
        ""
        if margin is None
        else f", margin {margin:.3f} m/s^2"
        if math.isfinite(margin)
        else ", not in static equilibrium at the real contacts"
    )
    print(
        f"{'robust' if robust else 'static'} posture of {scenario.name}: "
        f"{solution.status} in {solution.iterations} iterations, CoM "
        f"({com}) m{robustness}; solve {solution.time_s:.2f} s, total "
        f"{time.perf_counter() - start:.2f} s -> {args.out}"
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
                workers=args.workers,
                scheduler=args.scheduler,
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
    from robust_region.files import write_text

    from .compare import compare_scenario
    from .result import posture_to_dict, save_json
    from .scenario import load_scenario

    outputs = [Path(args.out) / name for name in COMPARE_FILES]
    for output in outputs:
        refuse_same_file(output, [args.scenario])
    scenario = load_scenario(args.scenario)
    out = make_directory(args.out)
    _prepare_outputs(outputs, [args.scenario])
    comparison = compare_scenario(scenario, formulation=args.mode)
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
    write_text(out / "comparison.md", comparison.markdown())
    sys.stdout.write(comparison.markdown())
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo of :mod:`posegen.demo`."""
    try:
        from .demo import run_demo  # type: ignore[attr-defined]
    except ImportError as exn:
        logger.error("posegen.demo is not available: %s", exn)
        return 2
    out = make_directory(args.out)
    check_output(out / "report.md")
    run_demo(out, live=args.live, progress=progress_of(args))
    return 0


def _scenario_help() -> str:
    """Help of a scenario argument, listing the shipped scenarios."""
    from .scenarios import shipped_scenarios

    return "scenario JSON file, or a shipped scenario: " + ", ".join(
        shipped_scenarios()
    )


def _scenario_path(text: str) -> Path:
    """A scenario path, or the shipped scenario of that bare name."""
    from .scenarios import scenario_file

    return scenario_file(text)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``posegen``."""
    parser = ArgumentParser(
        prog="posegen", description="Robust multi-contact postures."
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log at INFO level"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {__version__}"
    )
    commands = parser.add_subparsers(dest="command", required=True)

    solve = commands.add_parser("solve", help="solve one posture")
    solve.add_argument("scenario", type=_scenario_path, help=_scenario_help())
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
    solve.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="RESULT.json",
        help="posture-v1 JSON file to write (replaced atomically; its "
        "folder must exist and it must not be the scenario)",
    )
    add_quiet_option(solve)
    solve.set_defaults(func=_cmd_solve)

    batch = commands.add_parser(
        "batch",
        help="solve many scenarios into a directory (resumable)",
        description="Solve scenario files (in this process, or on a Dask "
        "cluster with --workers/--scheduler): DIR/<stem>.json "
        "(DIR/<stem>.static.json and .robust.json with --both) and one "
        "record per solve in DIR/index.jsonl. Rerunning the command "
        "skips the solves already recorded. Exit code 0 if all are ok, 1 "
        "if some failed, 2 on usage errors.",
    )
    batch.add_argument(
        "scenarios",
        type=_scenario_path,
        nargs="+",
        metavar="SCENARIO",
        help="scenario JSON files (or shipped names)",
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
    where = batch.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="solve on a local Dask cluster of N worker processes (each "
        "loads a robot once); default: in this process",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="solve on a running Dask cluster (e.g. tcp://host:8786); "
        "scenario files must be readable at the same paths on its workers",
    )
    batch.set_defaults(func=_cmd_batch)

    compare = commands.add_parser("compare", help="static vs robust posture")
    compare.add_argument(
        "scenario", type=_scenario_path, help=_scenario_help()
    )
    compare.add_argument(
        "--mode",
        choices=("region", "direct"),
        default="region",
        help="formulation of the robust posture",
    )
    compare.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="directory (created) for static.json, robust.json, "
        "comparison.json and comparison.md, each replaced atomically",
    )
    add_quiet_option(compare)
    compare.set_defaults(func=_cmd_compare)

    demo = commands.add_parser("demo", help="run the demo")
    demo.add_argument(
        "--out",
        type=Path,
        default=Path("out/demo"),
        metavar="DIR",
        help="directory (created) for report.md and one folder per "
        "scenario (default out/demo)",
    )
    demo.add_argument(
        "--live",
        action="store_true",
        help="live viewer (on 127.0.0.1) instead of HTML files; Enter or "
        "Ctrl-C stops it",
    )
    add_quiet_option(demo)
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``posegen``.

    Returns:
        0 on success; 2 on usage errors, unreadable or malformed
        scenarios (the message names the file) and outputs that cannot
        be written; 1 on another error of posegen, robust_region or
        robots (e.g. a failed solve, or an unbounded region that needs
        the scenario's ``com_ball`` / ``force_limit``); 130 when
        interrupted. Every error is one line ``posegen: error: ...`` on
        stderr. ``batch`` records the errors of its scenarios and returns
        1 if any failed.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(PROG, args.verbose)
    try:
        return int(args.func(args))
    except ScenarioError as exn:
        error_line(PROG, _scenario_message(args, exn))
        return EXIT_INPUT
    except (FormatError, InvalidInputError) as exn:
        error_line(PROG, str(exn))
        return EXIT_INPUT
    except (PosegenError, RobustRegionError, RobotsError) as exn:
        error_line(PROG, f"{type(exn).__name__}: {exn}")
        return EXIT_FAILURE
    except KeyboardInterrupt:
        error_line(PROG, "interrupted")
        return EXIT_INTERRUPTED


def _scenario_message(args: argparse.Namespace, exn: ScenarioError) -> str:
    """The message of a scenario error, naming the scenario file."""
    if exn.key == "<file>":  # from the reader: its reason names the file
        return exn.reason
    path = getattr(args, "scenario", None)
    return str(exn) if path is None else f"{path}: {exn}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
