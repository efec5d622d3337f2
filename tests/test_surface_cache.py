"""The on-disk cache of measured contact surfaces (robots.surface_cache)."""

import numpy as np
import pytest

import robots.loader as loader
from robots import load_robot
from robots.surface_cache import (
    load_surfaces,
    surfaces_cache_path,
    surfaces_key,
)


def _fresh_load(monkeypatch, name, cache):
    """Load a robot in a new in-process cache, with the given disk cache."""
    monkeypatch.setattr(loader, "_ROBOTS", {})
    monkeypatch.setenv("ROBUST_POSEGEN_CACHE", str(cache))
    return load_robot(name)


def _assert_same_surfaces(a, b):
    assert list(a.surfaces) == list(b.surfaces)
    for name, surface in a.surfaces.items():
        other = b.surfaces[name]
        assert (surface.frame, surface.kind) == (other.frame, other.kind)
        assert np.array_equal(
            surface.offset.homogeneous, other.offset.homogeneous
        )
        assert np.array_equal(surface.points, other.points)
        if surface.normals is None:
            assert other.normals is None
        else:
            assert np.array_equal(surface.normals, other.normals)


@pytest.mark.parametrize("name", ["talos", "g1", "romeo"])
def test_cached_surfaces_equal_measured_ones(monkeypatch, tmp_path, name):
    measured = _fresh_load(monkeypatch, name, "")  # caching disabled
    written = _fresh_load(monkeypatch, name, tmp_path)
    files = list(tmp_path.glob(f"surfaces-{name}-*.npz"))
    assert len(files) == 1

    # A hit must not measure again: the visual meshes are not even read.
    def fail(*args, **kwargs):
        raise AssertionError("surfaces measured despite a cache hit")

    monkeypatch.setattr(loader, "_visual_subset", fail)
    read = _fresh_load(monkeypatch, name, tmp_path)
    _assert_same_surfaces(measured, written)
    _assert_same_surfaces(measured, read)
    # The visual model the viewer uses is still there, loaded lazily.
    assert not read.visual.loaded


def test_a_corrupt_or_stale_file_is_measured_again(monkeypatch, tmp_path):
    measured = _fresh_load(monkeypatch, "talos", "")
    _fresh_load(monkeypatch, "talos", tmp_path)
    (path,) = tmp_path.glob("surfaces-talos-*.npz")
    key = "0" * 64
    assert load_surfaces(path, key) is None  # another key: stale
    path.write_bytes(b"not a cache file")
    again = _fresh_load(monkeypatch, "talos", tmp_path)
    _assert_same_surfaces(measured, again)
    assert load_surfaces(path, key) is None


def test_key_follows_every_input(monkeypatch):
    monkeypatch.setenv("ROBUST_POSEGEN_CACHE", "/nonexistent-cache")
    robot = load_robot("talos")
    description = robot.description
    q = robot.reference_posture()
    base = dict(
        description=description,
        urdf_sha256=robot.urdf_sha256,
        srdf_sha256="srdf",
        reference=q,
        collision_model=robot.collision_model,
        stamps=["mesh|/a|1|2"],
    )
    key = surfaces_key(**base)
    assert surfaces_key(**base) == key
    moved = q.copy()
    moved[7] += 1e-9
    changes = [
        {"urdf_sha256": "other"},
        {"srdf_sha256": None},
        {"reference": moved},
        {"stamps": ["mesh|/a|1|3"]},
        {
            "description": robot.description.__class__(
                **{**vars(description), "name": "talos2"}
            )
        },
    ]
    for change in changes:
        assert surfaces_key(**{**base, **change}) != key, change
    path = surfaces_cache_path("talos", key)
    assert path is not None and key[:24] in path.name
    monkeypatch.setenv("ROBUST_POSEGEN_CACHE", "")
    assert surfaces_cache_path("talos", key) is None
