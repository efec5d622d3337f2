"""Per-object excess of the NLP's collision bodies over the link hulls.

For talos, g1 and romeo, every collision object: the number of capsules
and their measured excess (:func:`robots.primitives.primitive_excess`),
and the outer polytope's vertex count and measured excess
(:func:`robots.polytopes.polytope_excess`), both re-measured by sampling
the bodies' surfaces and taking coal distances to the convex hull (the
issue's target: at most 15 mm). Writes a markdown table.

Usage::

    python benchmarks/primitive_excess.py --out benchmarks/PRIMITIVES.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from common import write_text_atomic  # noqa: E402

from robots import fit_polytopes, load_robot  # noqa: E402
from robots.polytopes import polytope_excess  # noqa: E402
from robots.primitives import primitive_excess  # noqa: E402

TARGET = 0.015  # [m]


def robot_table(name: str) -> list[str]:
    """Markdown rows of one robot's objects."""
    robot = load_robot(name)
    capsules = primitive_excess(robot)
    polytopes = fit_polytopes(robot)
    measured = polytope_excess(robot, polytopes)
    lines = [
        f"### {name}",
        "",
        "| object | capsules | capsule excess [mm] | polytope vertices "
        "| polytope excess [mm] |",
        "|---|---|---|---|---|",
    ]
    caps_excess, poly_excess = [], []
    for polytope in polytopes:
        report = capsules[polytope.name]
        excess = measured[polytope.name][0]
        caps_excess.append(report.excess)
        poly_excess.append(excess)
        lines.append(
            f"| {polytope.name} | {report.capsules} | "
            f"{1e3 * report.excess:.1f} | {len(polytope.vertices)} | "
            f"{1e3 * excess:.1f} |"
        )
    caps = np.array(caps_excess)
    poly = np.array(poly_excess)
    lines += [
        "",
        f"capsules: max {1e3 * caps.max():.1f} mm, median "
        f"{1e3 * np.median(caps):.1f} mm, {np.sum(caps <= TARGET)}/"
        f"{len(caps)} objects within 15 mm; polytopes: max "
        f"{1e3 * poly.max():.1f} mm, median {1e3 * np.median(poly):.1f} mm, "
        f"{np.sum(poly <= TARGET)}/{len(poly)} within 15 mm.",
        "",
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "PRIMITIVES.md")
    parser.add_argument(
        "--robots", nargs="+", default=["talos", "g1", "romeo"]
    )
    args = parser.parse_args(argv)
    lines = [
        "# Collision bodies versus the link hulls",
        "",
        "Excess: the largest distance from a point of the bodies to the "
        "object's convex hull, measured by sampling (both bodies contain "
        "the hull by construction; containment is re-checked by the "
        "tests). Target: 15 mm. Written by `benchmarks/primitive_excess.py`.",
        "",
    ]
    for name in args.robots:
        lines += robot_table(name)
    text = "\n".join(lines)
    write_text_atomic(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
