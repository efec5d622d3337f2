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
    assert lines[0].startswith("- CoM farther")
    assert lines[0].endswith(
        "confirmed: for in 2 of the 2 scenarios where S and R differ"
    )
    for line in lines[1:3]:
        assert "partly confirmed: for in 1, against in 1 (b) of the 2" in line
    against = paper_claims([table("c", (0.1, 0.8, 1.0), (0.0, 0.9, 2.0))])
    assert against[0].endswith(
        "not confirmed: for in 0, against in 1 (c) of the 1 scenarios "
        "where S and R differ"
    )
    assert paper_claims([]) == []


def test_ties_and_identical_postures_are_not_refutations():
    """A difference within the tie tolerance is a tie; the same posture
    for S and R tests no claim and is reported apart."""
    tie = table("e", (0.1, 0.9, 1.0), (0.1 + 5e-5, 0.9 - 5e-5, 1.0))
    tie["static"]["com"], tie["robust_posture"]["com"] = (
        [0, 0, 0.9],
        [
            0,
            0.01,
            0.9,
        ],
    )
    assert all(
        line.endswith(
            "not confirmed: for in 0, tie in 1 of the 1 scenarios "
            "where S and R differ"
        )
        for line in paper_claims([tie])
    )
    same = table("d", (0.1, 0.9, 1.0), (0.1 + 1e-9, 0.9, 1.0))
    same["static"]["com"] = same["robust_posture"]["com"] = [0, 0, 0.9]
    lines = paper_claims([same])
    assert all("not tested" in line for line in lines[:3])
    assert "already robust" in lines[3] and lines[3].endswith("d")
    mixed = paper_claims(
        [same, tie, table("a", (0.0, 0.9, 2.0), (0.1, 0.8, 1.0))]
    )
    assert "for in 1, tie in 1 of the 2 scenarios" in mixed[0]
    assert "1 of 3 scenarios: d" in mixed[3]
