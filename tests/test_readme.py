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
