"""Command line interface: ``robust-region``.

Sub-commands::

    robust-region static STANCE.json [--tol 1e-3] [--max-iter N]
        [--time-limit S] --out OUT.json
    robust-region robust STANCE.json (--lozenge GM | --square GM |
        --ball R [--vertices K | --bounds] | --accelerations FILE.json)
        [--method recursive|prisms] [--tol REL] [--max-iter N]
        [--time-limit S] --out OUT.json
    robust-region robust2d STANCE.json <G options> --height H --out OUT.json
    robust-region test STANCE.json <G options> --points PTS.npy
        --out MASK.npy [--method incremental|naive]
    robust-region margin STANCE.json <G options> --com X Y Z [--json]

Every problem prints one line ``robust-region: error: <message>`` on
stderr. Exit codes: 0 on success (a region that missed its tolerance is
still written, and its summary line says "NOT converged"), 2 for bad
input (an unreadable or malformed file, named in the message; an output
that is one of the inputs or cannot be written; a bad option value), 1
when the computation fails (e.g. no equilibrium, a solver failure), 130
when interrupted. Inputs and outputs are checked before any work, and
outputs are written atomically (:mod:`robust_region.files`): a failed or
interrupted run leaves an existing output as it was.

Progress bars (tqdm) go to stderr when it is a terminal, unless
``--quiet``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.contrib.logging import logging_redirect_tqdm

from . import __version__
from .accelerations import MAX_ACCELERATIONS
from .exceptions import FormatError, InvalidInputError, RobustRegionError
from .files import (
    check_output,
    read_json,
    read_points,
    refuse_same_file,
    write_npy,
)

#: Name of the command in its messages.
PROG = "robust-region"

EXIT_INPUT = 2
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130

#: Most vertices of ``--ball`` (each one multiplies the SOCP size).
MAX_VERTICES = MAX_ACCELERATIONS

TOL_HELP = "relative area gap (A_out - A_in) / A_in"
ITER_HELP = (
    "maximum refinement iterations (default: the library's, 500 for "
    "polygons, 2000 for polyhedra, 3000 for prisms)"
)
TIME_HELP = (
    "wall-time budget [s]: stop refining then, and report the region as "
    "not converged (default: none)"
)
QUIET_HELP = "no progress bars on stderr"
OUT_REGION_HELP = (
    "region-v1 JSON file to write (replaced atomically; its folder must "
    "exist and it must not be an input)"
)


def one_line(message: str) -> str:
    """``message`` with its line breaks and runs of spaces collapsed."""
    return " ".join(str(message).split())


def error_line(prog: str, message: str) -> None:
    """Print the one-line error ``prog: error: message`` on stderr.

    Args:
        prog: The command's name (``robust-region``, ``posegen``).
        message: What went wrong, naming the file or option at fault.
    """
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr)


class _LineFormatter(logging.Formatter):
    """Log records as ``prog: level: message``, like the error lines."""

    def __init__(self, prog: str, verbose: bool) -> None:
        super().__init__()
        self.prog = prog
        self.verbose = verbose

    def format(self, record: logging.LogRecord) -> str:
        """One line per record (plus a traceback, if one is attached)."""
        where = f"{record.name}: " if self.verbose else ""
        line = (
            f"{self.prog}: {record.levelname.lower()}: {where}"
            f"{one_line(record.getMessage())}"
        )
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


def setup_logging(prog: str, verbose: bool) -> None:
    """Log to stderr as ``prog: warning: ...`` (INFO with ``verbose``).

    Like :func:`logging.basicConfig`, does nothing when the root logger
    already has handlers (e.g. under pytest).

    Args:
        prog: The command's name.
        verbose: Log at INFO level instead of WARNING.
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_LineFormatter(prog, verbose))
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        handlers=[handler],
    )


def progress_wanted(quiet: bool) -> bool:
    """Whether to draw progress bars: stderr is a terminal and not quiet."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not quiet and isatty is not None and bool(isatty())


#: A negative number as an argument, exponent included (argparse's own
#: pattern in Python 3.11 has none: ``--com 0 -1e-3 0.5`` was read as an
#: option ``-1e-3``).
NEGATIVE_NUMBER = re.compile(
    r"^-(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?$|^-(?:inf|nan)$"
)


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser that takes ``-1e-3`` for a number, not an option.

    Its sub-command parsers are of the same class.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER


def add_quiet_option(parser: argparse.ArgumentParser) -> None:
    """``-q/--quiet`` on a sub-command (also accepted before it)."""
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=argparse.SUPPRESS,
        help=QUIET_HELP,
    )


def progress_of(args: argparse.Namespace) -> bool:
    """Whether this run draws progress bars (stderr a terminal, not -q)."""
    return progress_wanted(bool(getattr(args, "quiet", False)))


def _time_limit(args: argparse.Namespace) -> float | None:
    """The validated ``--time-limit`` [s], or None."""
    limit = args.time_limit
    if limit is not None and not (math.isfinite(limit) and limit > 0):
        raise InvalidInputError(
            "--time-limit", limit, "expected a finite number of seconds > 0"
        )
    return limit


def _prepare_output(out: Path, inputs: Sequence[Path | None]) -> None:
    """Refuse ``--out`` if it is an input or cannot be written.

    Called before reading the inputs, so that no work is done for an
    output that would overwrite an input or fail at the end.

    Raises:
        InvalidInputError: Naming the output (and the input).
    """
    refuse_same_file(out, inputs)
    check_output(out)


def _in_file(
    path: Path, exn: FormatError | InvalidInputError
) -> RobustRegionError:
    """The error ``exn`` about the content of ``path``, naming the file."""
    if isinstance(exn, FormatError):
        return FormatError(f"{path}: {exn.key}", exn.reason)
    return InvalidInputError(f"{path}: {exn.field}", exn.value, exn.reason)


def _load_stance(path: Path) -> Any:
    """The stance of ``path``; every error names the file.

    Raises:
        FormatError: The file is unreadable or malformed.
        InvalidInputError: A value of the stance is invalid.
    """
    from .io import load_stance

    try:
        return load_stance(path)
    except FormatError as exn:
        if exn.key == str(path):  # from the reader: names the file already
            raise
        raise _in_file(path, exn) from exn
    except InvalidInputError as exn:
        raise _in_file(path, exn) from exn


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "stance",
        type=_input_file,
        help="stance JSON file, or a shipped example: paper_stance",
    )


def _input_file(text: str) -> Path:
    """An input path, or the shipped example file of that bare name."""
    from .examples import example_file

    return example_file(text)


def _add_g_options(parser: argparse.ArgumentParser, *, bounds: bool) -> None:
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--lozenge",
        type=float,
        metavar="GM",
        help="g + (+-GM,0,0), (0,+-GM,0), GM in m/s^2",
    )
    group.add_argument(
        "--square",
        type=float,
        metavar="GM",
        help="g + (+-GM, +-GM, 0), GM in m/s^2",
    )
    group.add_argument(
        "--ball", type=float, metavar="R", help="ball of radius R [m/s^2]"
    )
    group.add_argument(
        "--accelerations",
        type=Path,
        metavar="FILE",
        help='JSON {"accelerations": [[gx, gy, gz], ...]} [m/s^2]',
    )
    parser.add_argument(
        "--vertices",
        type=int,
        default=8,
        metavar="K",
        help=f"vertices of the ball polytope, 4 to {MAX_VERTICES} (default 8)",
    )
    if bounds:
        parser.add_argument(
            "--bounds",
            action="store_true",
            help="conservative bounds formulation (eq. 8) for --ball",
        )


def _accelerations(args: argparse.Namespace, gravity: np.ndarray) -> Any:
    """The set G of the G options.

    Args:
        args: The parsed options (``--lozenge``, ``--square``, ``--ball``
            with ``--vertices``, or ``--accelerations``).
        gravity: Nominal gravity [m/s^2] the shapes are centred on.

    Returns:
        The :class:`~robust_region.accelerations.AccelerationSet`.

    Raises:
        InvalidInputError: A bad ``--vertices`` or scale.
        FormatError: The ``--accelerations`` file is unreadable or
            malformed (the message names it).
    """
    from . import accelerations as acc

    if args.lozenge is not None:
        return acc.lozenge(args.lozenge, gravity)
    if args.square is not None:
        return acc.square(args.square, gravity)
    if args.ball is not None:
        if not 4 <= args.vertices <= MAX_VERTICES:
            raise InvalidInputError(
                "--vertices",
                args.vertices,
                f"expected 4 to {MAX_VERTICES} vertices (each one adds "
                "a force set to every SOCP); for a finer ball of "
                "accelerations use --bounds (eq. 8, conservative for the "
                "whole ball)",
            )
        return acc.ball(args.ball, args.vertices, gravity)
    path = args.accelerations
    data = read_json(path)
    if not isinstance(data, dict) or "accelerations" not in data:
        raise FormatError(f"{path}: accelerations", "missing key")
    raw = data["accelerations"]
    if not isinstance(raw, list) or not raw:
        raise FormatError(
            f"{path}: accelerations", "expected a list of [gx, gy, gz]"
        )
    for i, row in enumerate(raw):
        if (
            not isinstance(row, list)
            or len(row) != 3
            or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool)
                for v in row
            )
        ):
            raise FormatError(
                f"{path}: accelerations[{i}]", "expected 3 numbers"
            )
        if not np.all(np.isfinite(row)):
            raise FormatError(
                f"{path}: accelerations[{i}]", "non-finite value"
            )
    try:
        return acc.explicit(raw)
    except InvalidInputError as exn:
        raise _in_file(path, exn) from exn


def _convergence(region: Any) -> str:
    """``"converged (gap X % <= tol Y %)"`` or ``"NOT converged (...)"``.

    Args:
        region: The region (its ``converged``, ``relative_gap`` and
            ``tol``).

    Returns:
        Whether the region met its tolerance, with its relative gap.
    """
    gap = f"gap {100 * region.relative_gap:.3g} %"
    verdict = "converged" if region.converged else "NOT converged"
    if region.tol is None:
        return f"{verdict} ({gap})"
    sign = "<=" if region.converged else ">"
    return f"{verdict} ({gap} {sign} tol {100 * region.tol:.3g} %)"


def _write_region(region: Any, path: Path) -> None:
    """Write the region-v1 file and print its one-line summary."""
    from .io import save_region

    save_region(region, path)
    unit = "m^2" if region.dimension == 2 else "m^3"
    print(
        f"{region.dimension}D {region.method} region: inner "
        f"{region.measure_inner:.6g} {unit}, outer "
        f"{region.measure_outer:.6g} {unit}, {_convergence(region)}, "
        f"{region.iterations} iterations, {region.solver_calls} SOCPs, "
        f"{region.time_s * 1e3:.1f} ms -> {path}"
    )


def _cmd_static(args: argparse.Namespace) -> int:
    """``static``: the static stability polygon."""
    from .region import static_polygon

    _prepare_output(args.out, [args.stance])
    time_limit = _time_limit(args)
    stance = _load_stance(args.stance)
    region = static_polygon(
        stance,
        tol=args.tol,
        max_iter=args.max_iter,
        time_limit=time_limit,
        progress=progress_of(args),
    )
    _write_region(region, args.out)
    return 0


def _cmd_robust(args: argparse.Namespace) -> int:
    """``robust``: the 3D robust polyhedron (recursive, prisms, bounds)."""
    from .region import bounds_polyhedron, robust_polyhedron

    if args.bounds and args.ball is None:
        raise InvalidInputError("--bounds", True, "requires --ball R")
    _prepare_output(args.out, [args.stance, args.accelerations])
    time_limit = _time_limit(args)
    stance = _load_stance(args.stance)
    if args.bounds:
        region = bounds_polyhedron(
            stance,
            args.ball,
            tol=args.tol,
            max_iter=args.max_iter,
            time_limit=time_limit,
            progress=progress_of(args),
        )
    else:
        G = _accelerations(args, stance.gravity)
        region = robust_polyhedron(
            stance,
            G,
            method=args.method,
            tol=args.tol,
            max_iter=args.max_iter,
            time_limit=time_limit,
            progress=progress_of(args),
        )
    _write_region(region, args.out)
    return 0


def _cmd_robust2d(args: argparse.Namespace) -> int:
    """``robust2d``: the robust polygon at a CoM height."""
    from .region import robust_polygon

    if not math.isfinite(args.height):
        raise InvalidInputError("--height", args.height, "must be finite")
    _prepare_output(args.out, [args.stance, args.accelerations])
    time_limit = _time_limit(args)
    stance = _load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    region = robust_polygon(
        stance,
        G,
        args.height,
        tol=args.tol,
        max_iter=args.max_iter,
        time_limit=time_limit,
        progress=progress_of(args),
    )
    _write_region(region, args.out)
    return 0


def _cmd_test(args: argparse.Namespace) -> int:
    """``test``: classify CoM points, write the boolean mask (.npy)."""
    from .testing import classify_points

    _prepare_output(args.out, [args.stance, args.points, args.accelerations])
    stance = _load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    points = read_points(args.points)
    result = classify_points(
        stance, G, points, method=args.method, progress=progress_of(args)
    )
    write_npy(args.out, result.mask)
    print(f"{result.summary()} -> {args.out}")
    return 0


def _margin_status(stance: Any, com: np.ndarray, margin: float) -> str:
    """What a margin means: ``"ok"``, or why it is not a number."""
    if math.isfinite(margin):
        return "ok"
    if margin > 0:
        return "above_max_scale"
    if not bool(stance.in_com_ball(com[None, :])[0]):
        return "outside_com_ball"
    return "outside_static_region"


def _cmd_margin(args: argparse.Namespace) -> int:
    """``margin``: robustness and static margins of one CoM."""
    from .margin import MAX_SCALE_G, robustness_margin, static_margin

    stance = _load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    com = np.array(args.com, dtype=float)
    if not np.all(np.isfinite(com)):
        raise InvalidInputError("--com", args.com, "non-finite coordinates")
    margin = robustness_margin(stance, com, G)
    static = static_margin(stance, com)
    status = _margin_status(stance, com, margin)
    max_scale = MAX_SCALE_G * float(np.linalg.norm(stance.gravity))
    if args.json:
        document = {
            "com": com.tolist(),
            "margin": margin if math.isfinite(margin) else None,
            "status": status,
            "max_scale": max_scale,
            "static_margin": static if math.isfinite(static) else None,
            "units": "m/s^2 (margin, max_scale), m (static_margin: signed "
            "distance to the static polygon's boundary)",
        }
        print(json.dumps(document, allow_nan=False))
        return 0
    if status == "ok":
        print(f"robustness margin: {margin:.6g} m/s^2")
    elif status == "above_max_scale":
        print(
            f"robustness margin: above {max_scale:.6g} m/s^2 (the largest "
            "scale tested)"
        )
    else:
        where = (
            "the stance's CoM ball"
            if status == "outside_com_ball"
            else "the static region"
        )
        print(
            f"robustness margin: none, the CoM is outside {where} (no "
            "static equilibrium)"
        )
    print(
        f"static margin (distance to the static polygon's boundary): "
        f"{static:.6g} m"
    )
    return 0


def _cmd_batch(args: argparse.Namespace) -> int:
    """Regions of a stances file into a directory (robust_region.batch)."""
    from .accelerations import STANDARD_GRAVITY
    from .batch import AccelerationSpec, run_batch, spec_from_options

    if args.accelerations is not None:
        spec = AccelerationSpec.of(
            _accelerations(args, STANDARD_GRAVITY).accelerations
        )
    else:
        spec = spec_from_options(
            lozenge=args.lozenge,
            square=args.square,
            ball=args.ball,
            vertices=args.vertices,
        )
    summary = run_batch(
        args.stances,
        spec,
        args.out,
        method=args.method,
        tol=args.tol,
        max_iter=args.max_iter,
        time_limit=args.time_limit,
        workers=args.workers,
        scheduler=args.scheduler,
        retry_failed=args.retry_failed,
        progress=progress_wanted(args.quiet),
    )
    print(f"{summary.line()} -> {args.out}")
    return 0


def _add_batch_command(sub: Any) -> None:
    """The ``batch`` sub-command (robust_region.batch.run_batch)."""
    batch = sub.add_parser(
        "batch",
        help="robust polyhedra of a JSON-lines file of stances, on Dask",
        description="One region-v1 file per stance (DIR/<name>.json) and "
        "one record per stance in DIR/index.jsonl; rerun to resume "
        "(stances already done are skipped). Exit 0 when every stance "
        "has a record, including error records.",
    )
    batch.add_argument(
        "stances",
        type=_input_file,
        help='JSON lines: one stance per line, optional "name"; or the '
        "shipped example: stances",
    )
    _add_g_options(batch, bounds=False)
    batch.add_argument(
        "--method",
        choices=("recursive", "prisms", "bounds"),
        default="recursive",
        help="Algorithm 1 (default), prisms, or bounds (eq. 8, --ball)",
    )
    batch.add_argument(
        "--tol",
        type=float,
        default=1e-2,
        help="relative volume gap (V_out - V_in) / V_in (default 1e-2)",
    )
    batch.add_argument(
        "--max-iter",
        type=int,
        default=None,
        help="iteration budget per stance (default: the library's)",
    )
    batch.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="time budget per stance [s] (default: none)",
    )
    where = batch.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local Dask cluster of N worker processes (default: one per "
        "core; 0: in this process, without Dask)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running Dask scheduler, e.g. tcp://host:8786",
    )
    batch.add_argument(
        "--retry-failed",
        action="store_true",
        help="recompute the stances whose record is an error",
    )
    add_quiet_option(batch)
    batch.add_argument(
        "--out", type=Path, required=True, help="results directory"
    )
    batch.set_defaults(func=_cmd_batch)


def _add_refinement_options(
    parser: argparse.ArgumentParser, tol: float, tol_help: str
) -> None:
    """The refinement and output options of the region commands.

    ``--tol`` (default ``tol``), ``--max-iter``, ``--time-limit``,
    ``--out`` and ``-q``.
    """
    parser.add_argument(
        "--tol", type=float, default=tol, help=f"{tol_help} (default {tol:g})"
    )
    parser.add_argument("--max-iter", type=int, default=None, help=ITER_HELP)
    parser.add_argument(
        "--time-limit", type=float, metavar="S", help=TIME_HELP
    )
    parser.add_argument(
        "--out", type=Path, required=True, help=OUT_REGION_HELP
    )
    add_quiet_option(parser)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robust-region``."""
    parser = ArgumentParser(
        prog=PROG,
        description="CoM regions of robust static equilibrium "
        "(Audren & Kheddar, T-RO 2018).",
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log at INFO level"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {__version__}"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    static = sub.add_parser("static", help="2D static stability polygon")
    _add_common(static)
    _add_refinement_options(static, 1e-3, TOL_HELP)
    static.set_defaults(func=_cmd_static)

    robust = sub.add_parser("robust", help="3D robust polyhedron")
    _add_common(robust)
    _add_g_options(robust, bounds=True)
    robust.add_argument(
        "--method",
        choices=("recursive", "prisms"),
        default="recursive",
        help="Algorithm 1 (default) or the intersection of prisms",
    )
    _add_refinement_options(
        robust,
        1e-2,
        "relative volume gap (V_out - V_in) / V_in of the region (for "
        "prisms too: of the intersection)",
    )
    robust.set_defaults(func=_cmd_robust)

    robust2d = sub.add_parser("robust2d", help="robust polygon at a height")
    _add_common(robust2d)
    _add_g_options(robust2d, bounds=False)
    robust2d.add_argument(
        "--height", type=float, required=True, help="CoM height [m]"
    )
    _add_refinement_options(robust2d, 1e-3, TOL_HELP)
    robust2d.set_defaults(func=_cmd_robust2d)

    test = sub.add_parser("test", help="classify CoM points")
    _add_common(test)
    _add_g_options(test, bounds=False)
    test.add_argument(
        "--points",
        type=Path,
        required=True,
        metavar="PTS.npy",
        help="CoM positions [m]: one .npy array of shape (N, 3), real and "
        "finite (numpy.save; .npz archives are refused)",
    )
    test.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="MASK.npy",
        help="boolean mask (N,) to write, True for robust points, as .npy "
        "at exactly this path (replaced atomically)",
    )
    test.add_argument(
        "--method",
        choices=("incremental", "naive"),
        default="incremental",
        help="refine toward pending points (default) or one SOCP per point",
    )
    add_quiet_option(test)
    test.set_defaults(func=_cmd_test)

    margin = sub.add_parser("margin", help="robustness margin of a CoM")
    _add_common(margin)
    _add_g_options(margin, bounds=False)
    margin.add_argument(
        "--com",
        type=float,
        nargs=3,
        required=True,
        metavar=("X", "Y", "Z"),
        help="CoM position [m]",
    )
    margin.add_argument(
        "--json",
        action="store_true",
        help='strict JSON: "margin" is null, with a "status", where it is '
        "not a number",
    )
    add_quiet_option(margin)
    margin.set_defaults(func=_cmd_margin)
    _add_batch_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``robust-region``.

    Returns:
        The exit code: 0 on success, 2 for bad input, 1 for a failed
        computation, 130 when interrupted (see the module docstring);
        every error is one line on stderr.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(PROG, args.verbose)
    try:
        if progress_of(args):
            with logging_redirect_tqdm():
                return int(args.func(args))
        return int(args.func(args))
    except (FormatError, InvalidInputError) as exn:
        error_line(PROG, str(exn))
        return EXIT_INPUT
    except RobustRegionError as exn:
        error_line(PROG, f"{type(exn).__name__}: {exn}")
        return EXIT_FAILURE
    except KeyboardInterrupt:
        error_line(PROG, "interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
