# /// script
# requires-python = ">=3.10"
# dependencies = ["robust-posegen"]
# ///
"""Talos with both feet and the right hand: static versus robust posture."""

import sys
from pathlib import Path

from posegen import (
    compare_scenario,
    comparison_markdown,
    load_scenario,
    posture_to_dict,
)


def main(scenario_path: Path | str = "talos_feet_hand") -> None:
    """Solve S and R for one scenario (a file or a shipped name)."""
    scenario = load_scenario(scenario_path)
    comparison = compare_scenario(scenario)
    print(comparison_markdown([comparison]))
    margin = comparison.robust_metrics.margin
    robust = posture_to_dict(comparison.robust, margin=margin)
    print(f"robust CoM {robust['com']} m, margin {margin:.3f} m/s^2")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else "talos_feet_hand")
