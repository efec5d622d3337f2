"""COLLADA up_axis: reading it, measuring the loader, correcting meshes."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from robots.collada import (
    UP_AXIS_ROTATIONS,
    correct_up_axes,
    correction,
    loader_rotation,
    up_axis,
)
from robots.loader import robots_directory

AXES = ("X_UP", "Y_UP", "Z_UP")

_TRIANGLE = """<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset>{asset}</asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="a" count="9">0 0 0 1 0 0 0 2 0</float_array>
<technique_common><accessor source="#a" count="3" stride="3">
<param name="X" type="float"/><param name="Y" type="float"/>
<param name="Z" type="float"/></accessor></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/>
<p>0 1 2</p></triangles></mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node id="n">
<instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#s"/></scene></COLLADA>
"""


@pytest.mark.parametrize("axis", AXES)
def test_rotations_are_proper(axis):
    rotation = UP_AXIS_ROTATIONS[axis]
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3))
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    # The file's up axis becomes the URDF's up axis, +z.
    up = np.zeros(3)
    up["XYZ".index(axis[0])] = 1.0
    np.testing.assert_allclose(rotation @ up, [0.0, 0.0, 1.0])


def test_y_up_maps_x_y_z_to_x_minus_z_y():
    np.testing.assert_allclose(
        UP_AXIS_ROTATIONS["Y_UP"] @ np.array([1.0, 2.0, 3.0]), [1, -3, 2]
    )


@pytest.mark.parametrize("axis", AXES)
def test_correction_completes_the_loader(axis):
    applied = loader_rotation(axis)
    np.testing.assert_allclose(applied.T @ applied, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(
        correction(axis) @ applied, UP_AXIS_ROTATIONS[axis], atol=1e-9
    )


def test_loader_rotation_rejects_unknown_axis():
    with pytest.raises(KeyError):
        loader_rotation("W_UP")


@pytest.mark.parametrize(
    ("name", "asset", "expected"),
    [
        ("y.dae", "<up_axis>Y_UP</up_axis>", "Y_UP"),
        ("z.DAE", "<up_axis> Z_UP </up_axis>", "Z_UP"),
        ("none.dae", "<unit meter='1'/>", None),
        ("mesh.stl", "<up_axis>Y_UP</up_axis>", None),
    ],
)
def test_up_axis(tmp_path, name, asset, expected):
    path = tmp_path / name
    path.write_text(_TRIANGLE.format(asset=asset))
    assert up_axis(path) == expected
    assert up_axis(tmp_path / "absent.dae") is None


def _geometry_model(path) -> pin.GeometryModel:
    """One geometry object holding the mesh of ``path``."""
    mesh = coal.MeshLoader().load(str(path), np.ones(3))
    model = pin.GeometryModel()
    model.addGeometryObject(
        pin.GeometryObject("triangle", 0, pin.SE3.Identity(), mesh, str(path))
    )
    return model


def test_correct_up_axes_rotates_vertices_only(tmp_path):
    path = tmp_path / "y.dae"
    path.write_text(_TRIANGLE.format(asset="<up_axis>Y_UP</up_axis>"))
    model = _geometry_model(path)
    before = np.array(model.geometryObjects[0].geometry.vertices())
    assert correct_up_axes(model) == ("triangle",)
    geometry_object = model.geometryObjects[0]
    after = np.array(geometry_object.geometry.vertices())
    np.testing.assert_allclose(after, before @ correction("Y_UP").T)
    # The file's y axis (vertex 2 at y = 2) is now up.
    np.testing.assert_allclose(after[2], [0.0, 0.0, 2.0], atol=1e-12)
    assert geometry_object.placement == pin.SE3.Identity()
    # Frames to skip are left as loaded.
    skipped = _geometry_model(path)
    frame = skipped.geometryObjects[0].parentFrame
    assert correct_up_axes(skipped, skip_frames={frame}) == ()


def test_z_up_meshes_untouched(tmp_path):
    path = tmp_path / "z.dae"
    path.write_text(_TRIANGLE.format(asset="<up_axis>Z_UP</up_axis>"))
    model = _geometry_model(path)
    before = np.array(model.geometryObjects[0].geometry.vertices())
    assert correct_up_axes(model) == ()
    after = np.array(model.geometryObjects[0].geometry.vertices())
    np.testing.assert_array_equal(after, before)


def test_icub_meshes_are_y_up():
    meshes = robots_directory() / "icub_description" / "meshes" / "upmc"
    files = sorted(meshes.glob("*/*.dae"))
    assert len(files) == 56
    assert {up_axis(f) for f in files} == {"Y_UP"}
