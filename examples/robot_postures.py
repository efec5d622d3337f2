"""g1 and romeo: static versus robust postures, checked independently.

For each scenario (default: the shipped ``g1_feet_palm``, g1 with its
right palm on a table, and ``romeo_step_hand``, romeo with a foot on a
step and the left palm on a wall), solves the static posture S and the
robust posture R, verifies both with :func:`posegen.verify.verify_posture`
(Pinocchio and coal on the meshes, a separate equilibrium SOCP: not the
optimiser's own constraint values) and prints the comparison table.

Run: ``.venv/bin/python examples/robot_postures.py [SCENARIO ...]``.
"""

import sys

from posegen import compare_scenario, comparison_markdown, load_scenario
from posegen.verify import verify_posture

DEFAULT = ("g1_feet_palm", "romeo_step_hand")


def main(scenarios: tuple[str, ...] = DEFAULT) -> None:
    """Solve, verify and compare S and R for each scenario."""
    comparisons = []
    for name in scenarios:
        comparison = compare_scenario(load_scenario(name))
        for label, posture in (
            ("S", comparison.static),
            ("R", comparison.robust),
        ):
            report = verify_posture(posture)
            print(f"{name} {label}: {report.summary()}")
            if not report.ok:
                raise SystemExit(f"{name} {label} failed verification")
        margin = comparison.robust_metrics.margin
        print(f"{name}: robust margin {margin:.3f} m/s^2")
        comparisons.append(comparison)
    print(comparison_markdown(comparisons))


if __name__ == "__main__":
    main(tuple(sys.argv[1:]) or DEFAULT)
