"""The section IX-B claims checker of posegen.compare."""

from posegen.compare import paper_claims


def table(name, static, robust):
    keys = ("static_distance", "com_height", "force_spread")
    return {
        "scenario": name,
        "static": dict(zip(keys, static)),
        "robust_posture": dict(zip(keys, robust)),
    }


def test_claims_counted_per_scenario():
    tables = [
        table("a", (0.0, 0.9, 2.0), (0.1, 0.8, 1.0)),  # all three hold
        table("b", (0.0, 0.9, 1.0), (0.1, 0.95, 1.5)),  # only the first
    ]
    lines = paper_claims(tables)
    assert (
        lines[0].startswith("- CoM farther")
        and "confirmed (2 of 2" in lines[0]
    )
    assert "partly confirmed (1 of 2 scenarios: a)" in lines[1]
    assert "partly confirmed (1 of 2 scenarios: a)" in lines[2]
    assert paper_claims([table("c", (0.1, 0.8, 1.0), (0.0, 0.9, 2.0))])[
        0
    ].endswith("refuted (0 of 1 scenarios)")
    assert paper_claims([]) == []


def test_ties_are_not_confirmations():
    """The same posture for S and R confirms nothing and is reported."""
    same = table("d", (0.1, 0.9, 1.0), (0.1 + 1e-9, 0.9, 1.0))
    same["static"]["com"] = same["robust_posture"]["com"] = [0, 0, 0.9]
    lines = paper_claims([same])
    assert all("refuted (0 of 1" in line for line in lines[:3])
    assert "already robust" in lines[3] and lines[3].endswith("d")
