"""Section IX: static versus robust postures of talos (Fig. 15).

Runs ``posegen compare SCENARIO.json --out DIR`` on the three
``posegen/scenarios/talos_*.json`` scenarios (both feet; both feet and a
hand; one foot and a hand) and collects their Markdown tables and JSON
summaries.
The paper's qualitative finding to look for: the robust CoM moves away
from the edges of the static region and down, and the contact forces are
more evenly spread. Quick mode runs the first scenario only.

Run: ``.venv/bin/python benchmarks/sec9_postures.py [--quick]``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from common import output_dir, print_rows, quick_flag, row, write_json

from posegen.compare import paper_claims

EXAMPLES = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"
SCENARIOS = ("talos_feet", "talos_feet_hand", "talos_foot_hand")
TIMEOUT = 300.0  # per scenario [s]


def posegen_command() -> list[str]:
    """The ``posegen`` console script of this interpreter's environment."""
    script = Path(sys.executable).with_name("posegen")
    if script.exists():
        return [str(script)]
    found = shutil.which("posegen")
    if found:
        return [found]
    return [sys.executable, "-m", "posegen.cli"]


def run_scenario(name: str, out: Path, timeout: float) -> dict[str, Any]:
    """Run one comparison; never raises (the status says what happened)."""
    path = EXAMPLES / f"{name}.json"
    entry: dict[str, Any] = {"scenario": name, "status": "not available"}
    if not path.exists():
        return entry
    target = out / name
    start = time.perf_counter()
    try:
        completed = subprocess.run(
            [*posegen_command(), "compare", str(path), "--out", str(target)],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except subprocess.TimeoutExpired:
        entry["status"] = f"timeout after {timeout:.0f} s"
        return entry
    entry["time_s"] = time.perf_counter() - start
    entry["returncode"] = completed.returncode
    markdown = target / "comparison.md"
    summary = target / "comparison.json"
    if completed.returncode != 0 or not markdown.exists():
        entry["status"] = "failed"
        entry["stderr"] = completed.stderr[-2000:]
        return entry
    entry["status"] = "ok"
    entry["markdown"] = markdown.read_text()
    if summary.exists():
        entry["comparison"] = json.loads(summary.read_text())
    return entry


def main(quick: bool = False) -> dict[str, Any]:
    out = output_dir() / "sec9"
    names = SCENARIOS[:1] if quick else SCENARIOS
    entries = [run_scenario(name, out, TIMEOUT) for name in names]
    rows = [
        row(
            f"posegen compare {e['scenario']} (S + R)",
            e.get("time_s"),
            "s",
            note=e["status"],
        )
        for e in entries
    ]
    result = {
        "script": "sec9_postures",
        "quick": quick,
        "scenarios": entries,
        "ok": sum(e["status"] == "ok" for e in entries),
        "rows": rows,
        "claims": paper_claims(
            [e["comparison"] for e in entries if "comparison" in e]
        ),
    }
    write_json("sec9_postures", result)
    print_rows("Section IX: postures", rows)
    print("\n".join(result["claims"]))
    for entry in entries:
        if entry["status"] == "ok":
            print(entry["markdown"])
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
