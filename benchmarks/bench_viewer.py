"""Viewer pages: size and headless render time of the demo's scenes.

For each demo scenario (``posegen.demo.SCENARIOS``; ``--quick``: the
first one), the offline page of the static and robust postures is written
by :func:`posegen.demo.run_demo` and shot in headless Chromium
(``--screenshot``, software WebGL). The page replays its scene
synchronously on load, so a virtual-time budget of 100 ms already shows
every mesh (checked by eye against an 8 s budget); a longer budget only
renders more animation frames. The render time is the wall time of
that Chromium run minus the median
wall time of the same run on a page of an empty scene (the same viewer
script, no meshes) measured alternately in the same process: Chromium's
own start-up is taken out. Medians of several runs; the page size
target (5 MB) and the "few seconds" of the packaging-and-viewer issue
are the references.

Run: ``.venv/bin/python benchmarks/bench_viewer.py [--quick]``.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from common import print_rows, quick_flag, row, write_json

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SIZE_TARGET = 5.0  # [MB]
RENDER_TARGET = 3.0  # [s], our reading of "a few seconds"
BUDGET_MS = 100  # [ms] of virtual time before the shot


def _shot(page: Path, folder: Path) -> float:
    """Wall time of one headless Chromium screenshot of ``page`` [s]."""
    profile = tempfile.mkdtemp(prefix="chromium-", dir=folder)
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        f"--user-data-dir={profile}",
        f"--screenshot={folder / 'shot.png'}",
        "--window-size=800,600",
        f"--virtual-time-budget={BUDGET_MS}",
        page.as_uri(),
    ]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, timeout=300)
    elapsed = time.perf_counter() - start
    shutil.rmtree(profile, ignore_errors=True)
    return elapsed


def main(quick: bool = False) -> dict[str, Any]:
    """Write the demo pages, time their shots; ``bench_viewer.json``."""
    from posegen.demo import SCENARIOS, run_demo
    from posegen.visualization import SceneViewer

    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"{CHROMIUM} not found (make test installs it)")
    scenarios = list(SCENARIOS[:1] if quick else SCENARIOS)
    runs = 2 if quick else 5
    result: dict[str, Any] = {"script": "bench_viewer", "quick": quick}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        run_demo(folder / "demo", scenarios=scenarios, progress=False)
        with SceneViewer(title="empty") as viewer:
            empty = viewer.save_html(folder / "empty.html")
        pages = sorted((folder / "demo").glob("*/viewer.html"))
        baseline: list[float] = []
        times: dict[str, list[float]] = {p.parent.name: [] for p in pages}
        _shot(empty, folder)  # warm Chromium's disk caches
        for _ in range(runs):
            for page in pages:
                baseline.append(_shot(empty, folder))
                times[page.parent.name].append(_shot(page, folder))
        startup = statistics.median(baseline)
        scenes = {
            page.parent.name: {
                "size_mb": page.stat().st_size / 1e6,
                "shot_s": statistics.median(times[page.parent.name]),
                "render_s": statistics.median(times[page.parent.name])
                - startup,
            }
            for page in pages
        }
    result.update(empty_page_shot_s=startup, runs=runs, scenes=scenes)
    rows = []
    for name, scene in scenes.items():
        rows.append(
            row(
                f"{name}: page size",
                scene["size_mb"],
                "MB",
                target=SIZE_TARGET,
            )
        )
        rows.append(
            row(
                f"{name}: headless render (shot minus empty page)",
                scene["render_s"],
                "s",
                target=RENDER_TARGET,
                note=(
                    f"shot {scene['shot_s']:.2f} s, empty page "
                    f"{startup:.2f} s (medians of {runs})"
                ),
            )
        )
    result["rows"] = rows
    print_rows("Viewer pages", rows)
    write_json("bench_viewer", result)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__ or ""))
