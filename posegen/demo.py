"""The demo: static versus robust postures of talos in three scenarios.

For each scenario of :data:`SCENARIOS` (shipped in
:mod:`posegen.scenarios`) the demo solves the static posture S and the
robust posture R, measures both against the static polygon and the robust
polyhedron P of the real contacts, and writes to the output directory:

* ``report.md``: the comparison table (also printed) and links to the
  files below;
* ``<name>/static.json``, ``<name>/robust.json``: ``posegen/posture-v1``
  documents;
* ``<name>/static_polygon.png``, ``<name>/robust_polyhedron.png``: region
  plots (:mod:`robust_region.plotting`);
* ``<name>/viewer.html``: a self-contained MeshCat scene with S and R side
  by side (open it in a browser, no network needed).

With ``live=True`` the HTML files are replaced by one live MeshCat viewer
(bound to 127.0.0.1) showing every scenario; the demo prints its URL and
waits for Enter or a timeout, then stops the server.

The demo takes about 40 s on a 2-core machine (20 s of IPOPT and region
computations, 3 s per HTML export).
"""

from __future__ import annotations

import logging
import select
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from robust_region.files import make_directory, write_text

from .exceptions import DemoError
from .scenarios import scenario_path

__all__ = ["SCENARIOS", "DemoCase", "compare_case", "run_demo"]

logger = logging.getLogger(__name__)

#: Scenarios of the demo (shipped, :mod:`posegen.scenarios`).
SCENARIOS: tuple[str, ...] = (
    "talos_feet",
    "talos_feet_hand",
    "talos_foot_hand",
)

#: Seconds the live viewer stays up when nobody presses Enter.
LIVE_TIMEOUT = 600.0

#: Distance between the S and R robots of a scenario in the scene [m].
POSTURE_SPACING = 1.2

#: Distance between scenarios in the live scene, along x [m].
SCENARIO_SPACING = 2.5


@dataclass(frozen=True)
class DemoCase:
    """Everything the demo shows of one scenario.

    Attributes:
        name: Scenario name.
        robot: The :class:`robots.RobotModel` of the postures.
        static: Posture-v1 document of S.
        robust: Posture-v1 document of R.
        static_polygon: Static polygon of the real contacts (2D
            :class:`robust_region.region.Region`).
        robust_polyhedron: Robust polyhedron P (3D Region) or None.
        stance: Stance of the real contacts (true friction).
        comparison: The comparison object (its table row source).
    """

    name: str
    robot: Any
    static: dict[str, Any]
    robust: dict[str, Any]
    static_polygon: Any
    robust_polyhedron: Any
    stance: Any
    comparison: Any


def compare_case(path: Path) -> DemoCase:
    """Solve and measure one scenario (the demo's only solver coupling).

    This is the one place where the demo depends on the posture
    generator's API (:func:`posegen.compare.compare_scenario`,
    :func:`posegen.result.posture_to_dict`,
    :func:`posegen.scenario.load_scenario`).

    Args:
        path: Scenario JSON file.

    Returns:
        The case.

    Raises:
        DemoError: The comparison API is missing or the scenario fails.
    """
    try:
        from .compare import compare_scenario
        from .result import posture_to_dict
        from .scenario import load_scenario
    except ImportError as exn:
        raise DemoError(
            "import", f"the posture comparison API is missing ({exn})"
        ) from exn
    from .exceptions import PosegenError

    try:
        scenario = load_scenario(path)
        comparison = compare_scenario(scenario)
    except (PosegenError, OSError) as exn:
        raise DemoError(f"compare {path.stem}", str(exn)) from exn
    regions = comparison.regions
    return DemoCase(
        name=scenario.name,
        robot=comparison.static.problem.robot,
        static=posture_to_dict(
            comparison.static, margin=comparison.static_metrics.margin
        ),
        robust=posture_to_dict(
            comparison.robust, margin=comparison.robust_metrics.margin
        ),
        static_polygon=regions.static.region,
        robust_polyhedron=(
            None if regions.robust is None else regions.robust.region
        ),
        stance=regions.stance,
        comparison=comparison,
    )


def _table(cases: Sequence[DemoCase]) -> str:
    """Markdown comparison table of the cases."""
    from .compare import comparison_markdown

    return comparison_markdown([case.comparison for case in cases])


def _plots(case: DemoCase, directory: Path) -> list[Path]:
    """Region plots of a case; returns the PNG files."""
    from robust_region.plotting import save_region_plot

    coms = {
        "S (static posture)": case.static["com"],
        "R (robust posture)": case.robust["com"],
    }
    files = [
        save_region_plot(
            case.static_polygon,
            directory / "static_polygon.png",
            case.stance,
            title=f"{case.name}: static polygon",
            coms=coms,
        )
    ]
    if case.robust_polyhedron is not None:
        files.append(
            save_region_plot(
                case.robust_polyhedron,
                directory / "robust_polyhedron.png",
                case.stance,
                static_polygon=case.static_polygon,
                title=f"{case.name}: robust polyhedron P",
                coms=coms,
            )
        )
    return files


def _save_postures(case: DemoCase, directory: Path) -> None:
    from .result import save_json

    save_json(case.static, directory / "static.json")
    save_json(case.robust, directory / "robust.json")


def _report(
    cases: Sequence[DemoCase],
    table: str,
    out_dir: Path,
    viewers: dict[str, Path],
    elapsed: float,
) -> str:
    """Markdown report of the demo."""
    from .compare import paper_claims

    lines = [
        "# posegen demo: static (S) versus robust (R) postures",
        "",
        "S keeps the CoM in the static polygon; R keeps it in the robust",
        "polyhedron P of the scenario's acceleration set G. Distances are",
        "positive inside. In the viewers: one force arrow per contact",
        "surface (0.8 m = the total contact force), friction cones 0.2 m",
        "high with half-angle atan(mu), P drawn above the floor (tick",
        "'show all of P' for the rest).",
        "",
        table.rstrip(),
        "",
    ]
    claims = paper_claims([case.comparison.to_dict() for case in cases])
    if claims:
        lines += ["The paper's claims (section IX-B), checked:", ""]
        lines += [*claims, ""]
    for case in cases:
        lines += [f"## {case.name}", ""]
        rel = Path(case.name)
        lines.append(f"![static polygon]({rel / 'static_polygon.png'})")
        if case.robust_polyhedron is not None:
            lines.append(
                f"![robust polyhedron]({rel / 'robust_polyhedron.png'})"
            )
        lines.append("")
        if case.name in viewers:
            viewer = viewers[case.name].relative_to(out_dir)
            lines.append(
                f"3D viewer (S blue, R orange): [{viewer}]({viewer}); "
                f"postures: [{rel / 'static.json'}]({rel / 'static.json'}), "
                f"[{rel / 'robust.json'}]({rel / 'robust.json'})."
            )
            lines.append("")
    lines.append(f"Generated in {elapsed:.0f} s.")
    return "\n".join(lines) + "\n"


def _wait_for_enter(timeout: float) -> None:
    """Return on Enter, at end of input plus timeout, or at the timeout."""
    deadline = time.monotonic() + timeout
    stdin = sys.stdin
    interactive = stdin is not None and stdin.isatty()
    while (remaining := deadline - time.monotonic()) > 0:
        if not interactive:
            time.sleep(min(remaining, 1.0))
            continue
        ready, _, _ = select.select([stdin], [], [], min(remaining, 1.0))
        if ready:
            stdin.readline()
            return


def _live(cases: Sequence[DemoCase], timeout: float) -> None:
    """Show every case in one live viewer until Enter or ``timeout``."""
    from .visualization import COLORS, SceneViewer

    with SceneViewer(cases[0].robot, live=True) as viewer:
        for i, case in enumerate(cases):
            x = SCENARIO_SPACING * i
            for kind, y in (("static", 0.5), ("robust", -0.5)):
                viewer.add_posture(
                    getattr(case, kind),
                    name=f"{case.name}_{kind}",
                    offset=(x, y * POSTURE_SPACING, 0.0),
                    color=COLORS[kind],
                    static_polygon=case.static_polygon,
                )
        viewer.set_camera(
            position=(SCENARIO_SPACING * len(cases) / 2, -5.0, 2.0),
            target=(SCENARIO_SPACING * (len(cases) - 1) / 2, 0.0, 0.7),
        )
        print(f"Live viewer: {viewer.url}", flush=True)
        print(
            f"Press Enter to stop it (it stops by itself in {timeout:.0f} s).",
            flush=True,
        )
        _wait_for_enter(timeout)


def run_demo(
    out_dir: Path,
    live: bool = False,
    *,
    scenarios: Sequence[str | Path] | None = None,
    live_timeout: float = LIVE_TIMEOUT,
    progress: bool = True,
) -> Path:
    """Run the demo and write its report.

    Args:
        out_dir: Output directory (created).
        live: Open a live viewer instead of writing HTML scenes.
        scenarios: Shipped scenario names (:mod:`posegen.scenarios`) or
            JSON paths;
            defaults to :data:`SCENARIOS`.
        live_timeout: Seconds the live viewer waits for Enter.
        progress: Show a progress bar (tqdm) on stderr.

    Returns:
        The path of ``report.md``.

    Raises:
        DemoError: A scenario file is missing or cannot be solved.
        robust_region.exceptions.InvalidInputError: An output file cannot
            be written (every file is replaced atomically).
    """
    start = time.perf_counter()
    start_wall = time.time() - 1.0  # file times may be rounded
    out = make_directory(out_dir)
    paths = []
    for entry in scenarios if scenarios is not None else SCENARIOS:
        path = Path(entry)
        if path.suffix != ".json":
            try:
                path = scenario_path(str(entry))
            except KeyError as exn:
                raise DemoError(f"load {entry}", str(exn.args[0])) from exn
        if not path.is_file():
            raise DemoError(f"load {entry}", f"no scenario file {path}")
        paths.append(path)
    cases: list[DemoCase] = []
    viewers: dict[str, Path] = {}
    steps = len(paths) * (2 if live else 3)
    with tqdm(
        total=steps,
        desc="demo",
        unit="step",
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        for path in paths:
            bar.set_postfix_str(f"{path.stem}: solving S and R")
            case = compare_case(path)
            cases.append(case)
            bar.update()
            directory = make_directory(out / case.name)
            _save_postures(case, directory)
            bar.set_postfix_str(f"{case.name}: region plots")
            _plots(case, directory)
            bar.update()
            if not live:
                from .visualization import export_html

                bar.set_postfix_str(f"{case.name}: HTML viewer")
                viewers[case.name] = export_html(
                    {"static": case.static, "robust": case.robust},
                    directory / "viewer.html",
                    robot=case.robot,
                    spacing=POSTURE_SPACING,
                    static_polygon=case.static_polygon,
                )
                bar.update()
    table = _table(cases)
    print(table, flush=True)
    report = write_text(
        out / "report.md",
        _report(cases, table, out, viewers, time.perf_counter() - start),
    )
    written = sorted(
        path
        for path in out.rglob("*")
        if path.is_file() and path.stat().st_mtime >= start_wall
    )
    print(f"Wrote {len(written)} files in {out}:", flush=True)
    for path in written:
        size = path.stat().st_size
        print(f"  {path.relative_to(out)} ({size / 1e6:.2f} MB)", flush=True)
    print(f"Report: {report}", flush=True)
    if live:
        _live(cases, live_timeout)
    return report
