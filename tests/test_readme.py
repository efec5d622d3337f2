"""The README's API tour runs as written (so the docs cannot rot)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_region_tour_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(blocks[0], namespace)  # noqa: S102 - our own documentation
    assert namespace["result"].mask.shape == (10**6,)
    assert namespace["P"].measure_inner > 0.44
    assert (tmp_path / "P.png").stat().st_size > 10_000


def test_posture_tour_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    block = next(b for b in blocks if "verify_posture" in b)
    namespace: dict = {}
    exec(block, namespace)  # noqa: S102 - our own documentation
    report = namespace["verify_posture"](namespace["posture"])
    assert report.ok, report.summary()
    assert "environment penetration" in capsys.readouterr().out


def test_composition_tour_runs(capsys):
    """The block-composition snippet runs after the posture snippet, and
    its warm re-solve reuses the compiled solver."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    posture = next(b for b in blocks if "verify_posture" in b)
    compose = next(b for b in blocks if "with_parameters" in b)
    namespace: dict = {}
    exec(posture, namespace)  # noqa: S102 - our own documentation
    exec(compose, namespace)  # noqa: S102
    second = namespace["second"]
    assert second.setup_time_s == 0.0
    assert namespace["moved"]._functions is namespace["stiff"]._functions
    assert set(namespace["first"].cost_terms) == {"posture", "user cost"}


def test_batch_commands_run_and_resume(tmp_path):
    """The README's two ``robust-region batch`` lines: the second one
    resumes (computes nothing) and the batch has one error record."""
    import json
    import shlex
    import subprocess
    import sys

    text = README.read_text()
    block = re.search(
        r"### Thousands of stances.*?```sh\n(.*?)```", text, re.S
    )
    lines = [line for line in block.group(1).splitlines() if line.strip()]
    assert len(lines) == 2 and lines[0] == lines[1]
    root = README.parent
    outputs = []
    for line in lines:
        argv = shlex.split(line)
        assert argv[0] == "robust-region"
        argv[argv.index("--out") + 1] = str(tmp_path / "regions")
        done = subprocess.run(
            [sys.executable, "-m", "robust_region", *argv[1:]],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        outputs.append(done.stdout)
    assert "0 resumed" in outputs[0] and "0 computed" in outputs[1]
    index = tmp_path / "regions" / "index.jsonl"
    records = [json.loads(line) for line in index.read_text().splitlines()]
    stances = (
        (root / "robust_region" / "data" / "stances.jsonl")
        .read_text()
        .splitlines()
    )
    assert len(records) == len(stances)
    errors = [r for r in records if r["status"] != "ok"]
    assert [r["status"] for r in errors] == ["NoEquilibriumError"]
    assert errors[0]["name"] == json.loads(stances[-1])["name"]
