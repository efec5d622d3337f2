"""Talos climbs a 20 cm step holding a rail: a robust contact sequence.

Five stances, each solved as a robust posture (CoM in the robust
polyhedron of a lozenge G) warm-started from the previous one:
stand, put the right palm on the rail, lift the left foot, step up,
release the hand. Prints each posture's robustness margin, measured
independently at its real contacts, and writes an animated HTML viewer.

Run: ``.venv/bin/python examples/talos_step_sequence.py [OUT_DIR]``
(default ``out/``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from posegen import ContactTarget
from posegen.environment import Box, Environment, HalfSpace
from posegen.sequence import SequenceStep, solve_sequence
from robots import RobotModel, load_robot
from robust_region.accelerations import lozenge

#: Step: 20 cm high, its front edge 15 cm ahead of the toes [m].
STEP_HEIGHT = 0.2
#: Flat-topped rail along x, on the robot's right: centre, size [m].
RAIL_CENTER = (0.2, -0.45, 0.9)
RAIL_SIZE = (1.0, 0.08, 0.04)
#: Residual radius of the lozenge G [m/s^2].
G_RADIUS = 0.5


def climbing_steps(
    robot: RobotModel,
) -> tuple[list[SequenceStep], Environment]:
    """The five stances of the climb, and the floor, step and rail."""
    environment = Environment(
        (
            HalfSpace("floor", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
            Box(
                "step",
                (0.45, 0.0, STEP_HEIGHT / 2),
                np.eye(3),
                (0.5, 0.8, STEP_HEIGHT),
            ),
            Box("rail", RAIL_CENTER, np.eye(3), RAIL_SIZE),
        )
    )

    def foot(name: str, x: float, y: float, z: float) -> ContactTarget:
        return ContactTarget(
            robot.surface(name), pin.SE3(np.eye(3), np.array([x, y, z])), 0.7
        )

    top = RAIL_CENTER[2] + RAIL_SIZE[2] / 2
    # Palm down on the rail, yaw free (kind "normal").
    hand = ContactTarget(
        robot.surface("right_palm"),
        pin.SE3(np.eye(3), np.array([0.25, RAIL_CENTER[1], top])),
        0.6,
        kind="normal",
    )
    left, right = (
        foot("left_foot", 0.0, 0.1, 0.0),
        foot("right_foot", 0.0, -0.1, 0.0),
    )
    up = foot("left_foot", 0.45, 0.1, STEP_HEIGHT)
    steps = [
        SequenceStep("stand", (left, right)),
        SequenceStep("hand on rail", (left, right, hand)),
        SequenceStep("lift left foot", (right, hand)),
        SequenceStep("step up", (up, right, hand)),
        SequenceStep("release hand", (up, right)),
    ]
    return steps, environment


def main(out_dir: Path) -> None:
    """Solve the sequence, print the margins, write the viewer."""
    robot = load_robot("talos")
    steps, environment = climbing_steps(robot)
    results = solve_sequence(
        robot,
        steps,
        accelerations=lozenge(G_RADIUS),
        environment=environment,
        collisions=True,
    )
    for r in results:
        print(
            f"{r.step.name:16s} margin {r.margin:6.3f} m/s^2 "
            f"(G {G_RADIUS} m/s^2)  {r.solution.iterations:3d} it  "
            f"{r.wall_time_s:5.2f} s  from {r.started_from}"
            f"{'  reused solver' if r.reused else ''}"
        )
    try:
        from posegen.visualization import export_sequence_html
    except ImportError:  # viewer extra not installed
        return
    path = export_sequence_html(
        [r.solution.q for r in results],
        out_dir / "talos_step_sequence.html",
        robot=robot,
        environment=environment,
        labels=[r.step.name for r in results],
    )
    print(f"viewer: {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
