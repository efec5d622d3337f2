import json

import numpy as np
import pytest

from robust_region import accelerations as acc
from robust_region.exceptions import FormatError, InvalidInputError
from robust_region.io import (
    load_region,
    load_stance,
    region_from_dict,
    region_to_dict,
    save_region,
    save_stance,
    stance_from_dict,
    stance_to_dict,
)
from robust_region.region import robust_polyhedron, static_polygon

DOC = {
    "mass": 38.0,
    "gravity": [0, 0, -9.81],
    "contacts": [
        {
            "position": [0.1, 0.2, 0.0],
            "normal": [0, 0, 1],
            "friction": 0.5,
            "name": "a",
        },
        {"position": [-0.1, 0.2, 0.0], "normal": [0, 0, 1], "friction": 0.5},
        {"position": [0.0, -0.2, 0.0], "normal": [0, 0, 1], "friction": 0.5},
    ],
    "com_ball": {"center": [0, 0, 0.8], "radius": 1.0},
    "force_limit": 800.0,
}


def test_stance_round_trip(tmp_path, paper):
    stance = stance_from_dict(DOC)
    assert stance.contacts[0].name == "a"
    assert stance_from_dict(stance_to_dict(stance)) == stance
    save_stance(paper, tmp_path / "s.json")
    assert load_stance(tmp_path / "s.json") == paper


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda d: d.pop("mass"), "mass"),
        (lambda d: d.update(mass="heavy"), "mass"),
        (lambda d: d.update(gravity=[0, 0]), "gravity"),
        (lambda d: d.update(contacts={}), "contacts"),
        (lambda d: d["contacts"][1].pop("normal"), "contacts[1].normal"),
        (
            lambda d: d["contacts"][2].update(friction=None),
            "contacts[2].friction",
        ),
        (lambda d: d["com_ball"].pop("radius"), "com_ball.radius"),
        (lambda d: d.update(force_limit=float("nan")), "force_limit"),
        (lambda d: d["contacts"][0].update(name=3), "contacts[0].name"),
    ],
)
def test_format_errors_name_the_key(change, key):
    doc = json.loads(json.dumps(DOC))
    change(doc)
    with pytest.raises(FormatError) as info:
        stance_from_dict(doc)
    assert info.value.key == key
    assert str(info.value).startswith(key)


def test_value_errors_name_the_field():
    doc = json.loads(json.dumps(DOC))
    doc["contacts"][1]["friction"] = -0.5
    with pytest.raises(InvalidInputError, match=r"contacts\[1\].friction"):
        stance_from_dict(doc)


def test_region_round_trip(tmp_path, paper):
    for region in (
        static_polygon(paper),
        robust_polyhedron(paper, acc.lozenge(0.55, paper.gravity), tol=5e-2),
    ):
        doc = region_to_dict(region)
        assert doc["format"] == "robust_region/region-v1"
        back = region_from_dict(json.loads(json.dumps(doc)))
        assert back.dimension == region.dimension
        np.testing.assert_allclose(back.inner.A, region.inner.A)
        np.testing.assert_allclose(back.outer.vertices, region.outer.vertices)
        assert back.measure_inner == pytest.approx(region.measure_inner)
        save_region(region, tmp_path / "r.json")
        assert load_region(tmp_path / "r.json").iterations == region.iterations
        if region.directions is None:
            assert "directions" not in doc and back.directions is None
        else:
            np.testing.assert_array_equal(back.directions, region.directions)


def test_region_directions_must_be_unit_rows(paper):
    region = robust_polyhedron(
        paper, acc.lozenge(0.55, paper.gravity), tol=0.1
    )
    doc = json.loads(json.dumps(region_to_dict(region)))
    doc["directions"][2] = [0.0, 0.0, 2.0]
    with pytest.raises(FormatError, match=r"directions\[2\]"):
        region_from_dict(doc)
    doc["directions"] = [[1.0, 0.0]]
    with pytest.raises(FormatError, match="directions"):
        region_from_dict(doc)


def test_region_format_errors():
    with pytest.raises(FormatError, match="format"):
        region_from_dict({"format": "other"})
    with pytest.raises(FormatError, match="dimension"):
        region_from_dict({"format": "robust_region/region-v1", "dimension": 4})


CONVERGENCE_KEYS = ("converged", "gap", "tol", "abs_tol", "stop_reason")


@pytest.fixture(scope="module")
def regions(paper):
    """A converged polygon and a polyhedron stopped by max_iter."""
    G = acc.lozenge(0.55, paper.gravity)
    return (
        static_polygon(paper, tol=1e-3),
        robust_polyhedron(paper, G, tol=1e-3, max_iter=10),
    )


def test_region_round_trip_keeps_convergence(regions):
    for region in regions:
        doc = json.loads(json.dumps(region_to_dict(region)))
        assert doc["converged"] is region.converged
        assert doc["gap"] == pytest.approx(region.relative_gap)
        assert doc["tol"] == region.tol
        assert doc["abs_tol"] == 0.0
        assert doc["stop_reason"] == region.stop_reason
        back = region_from_dict(doc)
        assert back.converged is region.converged
        assert back.tol == region.tol
        assert back.stop_reason == region.stop_reason
        assert back.relative_gap == pytest.approx(region.relative_gap)
    assert [r.converged for r in regions] == [True, False]


def test_old_region_document_is_read(regions):
    """Documents written before the convergence keys existed."""
    for region in regions:
        doc = region_to_dict(region)
        for key in CONVERGENCE_KEYS:
            del doc[key]
        back = region_from_dict(doc)
        assert back.converged is False  # nobody recorded a request
        assert back.tol is None and back.stop_reason is None
        assert back.abs_tol == 0.0
        # With the request known, convergence is inferred from the gap.
        doc["tol"] = 1e-3
        assert region_from_dict(doc).converged is region.converged


@pytest.mark.parametrize(
    "key, value",
    [
        ("converged", "yes"),
        ("converged", 1),
        ("tol", -1.0),
        ("tol", "small"),
        ("gap", float("nan")),
        ("abs_tol", -0.5),
        ("stop_reason", "bored"),
    ],
)
def test_region_convergence_errors_name_the_key(regions, key, value):
    doc = region_to_dict(regions[0])
    doc[key] = value
    with pytest.raises(FormatError) as info:
        region_from_dict(doc)
    assert info.value.key == key
    assert str(info.value).startswith(key)
