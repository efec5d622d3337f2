"""Command line interface: ``robust-region``.

Sub-commands::

    robust-region static STANCE.json [--tol 1e-3] [--max-iter N] --out OUT.json
    robust-region robust STANCE.json (--lozenge GM | --square GM |
        --ball R [--vertices K | --bounds] | --accelerations FILE.json)
        [--method recursive|prisms] [--tol REL] [--max-iter N] --out OUT.json
    robust-region robust2d STANCE.json <G options> --height H --out OUT.json
    robust-region test STANCE.json <G options> --points PTS.npy
        --out MASK.npy [--method incremental|naive]
    robust-region margin STANCE.json <G options> --com X Y Z [--json]

Bad input files (missing keys, wrong types, non-finite values) print one
line naming the key and exit with code 2; nothing is written.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import FormatError, InvalidInputError, RobustRegionError

EXIT_INPUT = 2
EXIT_FAILURE = 1

TOL_HELP = "relative area gap (A_out - A_in) / A_in"
ITER_HELP = "maximum refinement iterations (default 500)"


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stance", type=Path, help="stance JSON file")


def _add_g_options(parser: argparse.ArgumentParser, *, bounds: bool) -> None:
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--lozenge",
        type=float,
        metavar="GM",
        help="g + (+-GM,0,0), (0,+-GM,0)",
    )
    group.add_argument(
        "--square", type=float, metavar="GM", help="g + (+-GM, +-GM, 0)"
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
        help="vertices of the ball polytope (default 8)",
    )
    if bounds:
        parser.add_argument(
            "--bounds",
            action="store_true",
            help="conservative bounds formulation (eq. 8) for --ball",
        )


def _accelerations(args: argparse.Namespace, gravity: np.ndarray) -> Any:
    from . import accelerations as acc

    if args.lozenge is not None:
        return acc.lozenge(args.lozenge, gravity)
    if args.square is not None:
        return acc.square(args.square, gravity)
    if args.ball is not None:
        return acc.ball(args.ball, args.vertices, gravity)
    data = _read_json(args.accelerations)
    if not isinstance(data, dict) or "accelerations" not in data:
        raise FormatError("accelerations", "missing key")
    raw = data["accelerations"]
    if not isinstance(raw, list) or not raw:
        raise FormatError("accelerations", "expected a list of [gx, gy, gz]")
    for i, row in enumerate(raw):
        if (
            not isinstance(row, list)
            or len(row) != 3
            or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool)
                for v in row
            )
        ):
            raise FormatError(f"accelerations[{i}]", "expected 3 numbers")
        if not np.all(np.isfinite(row)):
            raise FormatError(f"accelerations[{i}]", "non-finite value")
    return acc.explicit(raw)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as exn:
        raise FormatError(str(path), f"cannot read: {exn.strerror}") from exn
    except json.JSONDecodeError as exn:
        raise FormatError(str(path), f"invalid JSON: {exn}") from exn


def _write_region(region: Any, path: Path) -> None:
    from .io import save_region

    save_region(region, path)
    print(
        f"{region.dimension}D {region.method} region: inner "
        f"{region.measure_inner:.6g}, outer {region.measure_outer:.6g} "
        f"(gap {100 * region.relative_gap:.3g} %), "
        f"{region.iterations} iterations, {region.solver_calls} SOCPs, "
        f"{region.time_s * 1e3:.1f} ms -> {path}"
    )


def _cmd_static(args: argparse.Namespace) -> int:
    from .io import load_stance
    from .region import static_polygon

    stance = load_stance(args.stance)
    region = static_polygon(stance, tol=args.tol, max_iter=args.max_iter)
    _write_region(region, args.out)
    return 0


def _cmd_robust(args: argparse.Namespace) -> int:
    from .io import load_stance
    from .region import bounds_polyhedron, robust_polyhedron

    stance = load_stance(args.stance)
    if args.bounds:
        if args.ball is None:
            raise InvalidInputError("--bounds", True, "requires --ball R")
        region = bounds_polyhedron(
            stance, args.ball, tol=args.tol, max_iter=args.max_iter
        )
    else:
        G = _accelerations(args, stance.gravity)
        region = robust_polyhedron(
            stance,
            G,
            method=args.method,
            tol=args.tol,
            max_iter=args.max_iter,
        )
    _write_region(region, args.out)
    return 0


def _cmd_robust2d(args: argparse.Namespace) -> int:
    from .io import load_stance
    from .region import robust_polygon

    stance = load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    region = robust_polygon(
        stance, G, args.height, tol=args.tol, max_iter=args.max_iter
    )
    _write_region(region, args.out)
    return 0


def _load_points(path: Path) -> np.ndarray:
    try:
        points = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exn:
        raise FormatError(str(path), f"cannot read .npy: {exn}") from exn
    if points.ndim != 2 or points.shape[1] != 3:
        raise FormatError(
            str(path), f"expected shape (N, 3), got {points.shape}"
        )
    if not np.issubdtype(points.dtype, np.number):
        raise FormatError(str(path), f"expected numbers, got {points.dtype}")
    points = points.astype(float)
    if not np.all(np.isfinite(points)):
        raise FormatError(str(path), "non-finite coordinates")
    return points


def _cmd_test(args: argparse.Namespace) -> int:
    from .io import load_stance
    from .testing import classify_points

    stance = load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    points = _load_points(args.points)
    result = classify_points(stance, G, points, method=args.method)
    np.save(args.out, result.mask)
    print(result.summary())
    return 0


def _cmd_margin(args: argparse.Namespace) -> int:
    from .io import load_stance
    from .margin import robustness_margin, static_margin

    stance = load_stance(args.stance)
    G = _accelerations(args, stance.gravity)
    com = np.array(args.com, dtype=float)
    if not np.all(np.isfinite(com)):
        raise InvalidInputError("--com", args.com, "non-finite coordinates")
    margin = robustness_margin(stance, com, G)
    static = static_margin(stance, com)
    if args.json:
        print(
            json.dumps(
                {
                    "com": com.tolist(),
                    "margin": margin,
                    "static_margin": static,
                    "units": "m/s^2 (margin), m (static_margin: signed "
                    "distance to the static polygon's boundary)",
                }
            )
        )
    else:
        print(f"robustness margin: {margin:.6g} m/s^2")
        print(
            f"static margin (distance to the static polygon's boundary): "
            f"{static:.6g} m"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robust-region``."""
    parser = argparse.ArgumentParser(
        prog="robust-region",
        description="CoM regions of robust static equilibrium "
        "(Audren & Kheddar, T-RO 2018).",
    )
    parser.add_argument("-v", "--verbose", action="store_true")
    sub = parser.add_subparsers(dest="command", required=True)

    static = sub.add_parser("static", help="2D static stability polygon")
    _add_common(static)
    static.add_argument(
        "--tol", type=float, default=1e-3, help=TOL_HELP + " (default 1e-3)"
    )
    static.add_argument("--max-iter", type=int, default=500, help=ITER_HELP)
    static.add_argument("--out", type=Path, required=True)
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
    robust.add_argument(
        "--tol",
        type=float,
        default=1e-2,
        help="relative volume gap (V_out - V_in) / V_in; for prisms, the "
        "area gap of each base polygon (default 1e-2)",
    )
    robust.add_argument("--max-iter", type=int, default=500, help=ITER_HELP)
    robust.add_argument("--out", type=Path, required=True)
    robust.set_defaults(func=_cmd_robust)

    robust2d = sub.add_parser("robust2d", help="robust polygon at a height")
    _add_common(robust2d)
    _add_g_options(robust2d, bounds=False)
    robust2d.add_argument(
        "--height", type=float, required=True, help="CoM height [m]"
    )
    robust2d.add_argument(
        "--tol", type=float, default=1e-3, help=TOL_HELP + " (default 1e-3)"
    )
    robust2d.add_argument("--max-iter", type=int, default=500, help=ITER_HELP)
    robust2d.add_argument("--out", type=Path, required=True)
    robust2d.set_defaults(func=_cmd_robust2d)

    test = sub.add_parser("test", help="classify CoM points")
    _add_common(test)
    _add_g_options(test, bounds=False)
    test.add_argument("--points", type=Path, required=True)
    test.add_argument("--out", type=Path, required=True)
    test.add_argument(
        "--method", choices=("incremental", "naive"), default="incremental"
    )
    test.set_defaults(func=_cmd_test)

    margin = sub.add_parser("margin", help="robustness margin of a CoM")
    _add_common(margin)
    _add_g_options(margin, bounds=False)
    margin.add_argument(
        "--com", type=float, nargs=3, required=True, metavar=("X", "Y", "Z")
    )
    margin.add_argument("--json", action="store_true")
    margin.set_defaults(func=_cmd_margin)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``robust-region``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except (FormatError, InvalidInputError) as exn:
        print(f"robust-region: error: {exn}", file=sys.stderr)
        return EXIT_INPUT
    except RobustRegionError as exn:
        print(f"robust-region: {type(exn).__name__}: {exn}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
