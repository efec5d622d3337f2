"""Static vs robust postures of a scenario, side by side."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from .metrics import (
    PostureMetrics,
    ReferenceRegions,
    posture_metrics,
    reference_regions,
)
from .problem import Formulation
from .scenario import Scenario
from .solve import PostureSolution, solve_posture

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Comparison:
    """The static (S) and robust (R) postures of a scenario.

    Attributes:
        scenario: The scenario.
        static: Posture S.
        robust: Posture R.
        regions: Regions both are measured against (true friction, real
            contacts).
        static_metrics: Numbers of S.
        robust_metrics: Numbers of R.
    """

    scenario: Scenario
    static: PostureSolution
    robust: PostureSolution
    regions: ReferenceRegions
    static_metrics: PostureMetrics
    robust_metrics: PostureMetrics

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of the table."""
        return {
            "scenario": self.scenario.name,
            "robust": dict(self.scenario.robust or {}),
            "formulation": self.robust.problem.formulation,
            "static": self.static_metrics.to_dict(),
            "robust_posture": self.robust_metrics.to_dict(),
        }

    def markdown(self) -> str:
        """The comparison table in Markdown."""
        return comparison_markdown([self])


def _fmt(value: float | None, digits: int = 3) -> str:
    """Format a number (``-`` for None)."""
    if value is None:
        return "-"
    return f"{value:.{digits}f}"


_ROWS: tuple[tuple[str, str, int], ...] = (
    ("CoM x [m]", "com_x", 3),
    ("CoM y [m]", "com_y", 3),
    ("CoM z [m]", "com_z", 3),
    ("CoM height above lowest contact [m]", "com_height", 3),
    ("distance to static polygon boundary [m]", "static_distance", 4),
    ("distance to robust polyhedron P boundary [m]", "robust_distance", 4),
    ("robustness margin [m/s^2]", "margin", 3),
    ("normal force min/max [-]", "force_ratio", 3),
    ("normal force std/mean [-]", "force_spread", 3),
    ("friction usage max norm(f_t)/(mu f_n) [-]", "friction_usage", 3),
    ("torque usage max abs(tau)/effort [-]", "torque_usage", 3),
    ("IPOPT iterations", "iterations", 0),
    ("IPOPT time [s]", "time_s", 3),
)


def _value(metrics: PostureMetrics, key: str) -> float | None:
    """A table entry of a posture."""
    if key.startswith("com_") and key != "com_height":
        return metrics.com["xyz".index(key[-1])]
    return getattr(metrics, key)


def comparison_markdown(comparisons: list[Comparison]) -> str:
    """One Markdown table with an S and an R column per scenario.

    Args:
        comparisons: Scenario comparisons.

    Returns:
        The table.
    """
    header = ["quantity"]
    for c in comparisons:
        header += [f"{c.scenario.name} S", f"{c.scenario.name} R"]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for label, key, digits in _ROWS:
        cells = [label]
        for c in comparisons:
            for metrics in (c.static_metrics, c.robust_metrics):
                cells.append(_fmt(_value(metrics, key), digits))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compare_scenario(
    scenario: Scenario,
    *,
    formulation: Formulation = "region",
    **options: Any,
) -> Comparison:
    """Solve S and R and measure both.

    Args:
        scenario: A scenario with a ``robust`` key.
        formulation: Formulation of the robust posture.
        **options: More problem options.

    Returns:
        The comparison.

    Raises:
        ScenarioError: If the scenario has no ``robust`` key.
        PostureSolveError: If a posture cannot be found.
    """
    G = scenario.accelerations()
    static = solve_posture(scenario.build(robust=False, **options))
    robust = solve_posture(
        scenario.build(robust=True, formulation=formulation, **options)
    )
    regions = reference_regions(static, G)
    return Comparison(
        scenario=scenario,
        static=static,
        robust=robust,
        regions=regions,
        static_metrics=posture_metrics(static, regions),
        robust_metrics=posture_metrics(robust, regions),
    )


#: Differences of the claim metrics below this are ties, not
#: confirmations [m or -].
CLAIM_TIE_TOL: float = 1e-4

#: Claims of section IX-B: key -> (sentence, metric, sign). The claim
#: holds when ``sign * (R - S)`` of the metric exceeds
#: :data:`CLAIM_TIE_TOL`.
PAPER_CLAIMS: Mapping[str, tuple[str, str, float]] = MappingProxyType(
    {
        "farther": (
            "CoM farther from the static polygon's edges",
            "static_distance",
            1.0,
        ),
        "lower": ("CoM lower", "com_height", -1.0),
        "spread": (
            "normal forces more evenly spread (std/mean)",
            "force_spread",
            -1.0,
        ),
    }
)


def split_gains(
    gains: Mapping[str, float], tol: float = CLAIM_TIE_TOL
) -> tuple[list[str], list[str], list[str]]:
    """Scenarios for, against and tied on a claim.

    Args:
        gains: ``sign * (R - S)`` of the claim's metric, by scenario.
        tol: Differences within it are ties [m or -].

    Returns:
        The names with a gain above ``tol``, below ``-tol``, and the rest
        (ties, NaN included).
    """
    yes = [name for name, gain in gains.items() if gain > tol]
    against = [name for name, gain in gains.items() if gain < -tol]
    decided = {*yes, *against}
    ties = [name for name in gains if name not in decided]
    return yes, against, ties


def paper_claims(tables: Sequence[Mapping[str, Any]]) -> list[str]:
    """Check the claims of section IX-B on comparison tables.

    Claims: R moves the CoM away from the edges of the static polygon,
    lowers it, and spreads the normal forces more evenly (lower
    std/mean of the normal forces). Each claim is counted on the
    scenarios where S and R are different postures (CoMs more than 1e-6
    m apart): *for* when R beats S by more than :data:`CLAIM_TIE_TOL`,
    *against* when S beats R by as much, a *tie* otherwise. Scenarios
    whose static posture is already robust (S and R the same) test no
    claim and are listed apart.

    Args:
        tables: :meth:`Comparison.to_dict` documents (or the
            ``comparison.json`` files of ``posegen compare``).

    Returns:
        One Markdown bullet per claim (its verdict, the counts and the
        scenarios against it), then one for the scenarios where S is
        already robust, if any.
    """
    done = list(tables)
    if not done:
        return []
    same = [
        c["scenario"]
        for c in done
        if "com" in c["static"]
        and "com" in c["robust_posture"]
        and np.linalg.norm(
            np.subtract(c["static"]["com"], c["robust_posture"]["com"])
        )
        < 1e-6
    ]
    differ = [c for c in done if c["scenario"] not in same]
    lines = []
    for claim, metric, sign in PAPER_CLAIMS.values():
        yes, against, ties = split_gains(
            {
                c["scenario"]: sign
                * (c["robust_posture"][metric] - c["static"][metric])
                for c in differ
            }
        )
        if not differ:
            lines.append(
                f"- {claim}: not tested (S and R are the same posture in "
                f"all {len(done)} scenarios)"
            )
            continue
        verdict = (
            "confirmed"
            if len(yes) == len(differ)
            else "not confirmed"
            if not yes
            else "partly confirmed"
        )
        parts = [f"for in {len(yes)}"]
        if against:
            parts.append(f"against in {len(against)} ({', '.join(against)})")
        if ties:
            parts.append(f"tie in {len(ties)}")
        lines.append(
            f"- {claim}: {verdict}: {', '.join(parts)} of the "
            f"{len(differ)} scenarios where S and R differ"
        )
    if same:
        lines.append(
            f"- the static posture is already robust (S and R are the same "
            f"posture) in {len(same)} of {len(done)} scenarios: "
            + ", ".join(same)
        )
    return lines
