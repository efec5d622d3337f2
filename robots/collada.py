"""Honour the ``up_axis`` of COLLADA meshes the mesh loader ignores.

A COLLADA (``.dae``) file declares which of its axes points up in its
``<asset><up_axis>`` element: ``Z_UP`` (the URDF convention), ``Y_UP``
(the COLLADA default) or ``X_UP``. The COLLADA 1.4.1 specification
(``<asset>`` element) fixes the three axes of each convention:

========  ======  =====  ======
up_axis   right   up     in
========  ======  =====  ======
``X_UP``  -Y      +X     +Z
``Y_UP``  +X      +Y     +Z
``Z_UP``  +X      +Z     -Y
========  ======  =====  ======

so a ``Y_UP`` file is brought into the URDF's Z-up convention by
:math:`R_x(\\pi/2)`, which maps (x, y, z) to (x, -z, y). Meshes authored
for tools that honour the axis are misplaced by 90 degrees when the
loader ignores it: example-robot-data's iCub meshes are all ``Y_UP`` and,
as coal 3.0 loads them, iCub's thighs stick out horizontally and its feet
are turned by 90 degrees.

coal's assimp loader may or may not apply the conversion depending on its
version and build, so :func:`loader_rotation` measures what it does on a
tiny probe file (once per process and axis) and :func:`correct_up_axes`
applies only the missing part, :math:`C = R_{spec} A^T` where :math:`A`
is the rotation the loader applied. Only the coal geometry is rotated
(its vertices, in the geometry frame); the geometry placement keeps the
URDF's value, so viewers that read the mesh file themselves and honour
the axis stay consistent.
"""

from __future__ import annotations

import functools
import re
import tempfile
from collections.abc import Collection
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

#: Rotation [-] from each ``up_axis`` convention to the URDF's Z-up one,
#: columns are the images of the file's x, y and z axes.
UP_AXIS_ROTATIONS: dict[str, np.ndarray] = {
    "X_UP": np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]),
    "Y_UP": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "Z_UP": np.eye(3),
}
for _rotation in UP_AXIS_ROTATIONS.values():
    _rotation.setflags(write=False)

#: Characters read at the start of a file to find its ``up_axis``; the
#: ``<asset>`` element comes first in a COLLADA document.
_HEADER_CHARACTERS = 8192

_UP_AXIS_PATTERN = re.compile(r"<up_axis>\s*([XYZ]_UP)\s*</up_axis>")

#: Largest deviation [-] of a correction from the identity to skip it.
_ROTATION_TOLERANCE = 1e-6

# Probe mesh of :func:`loader_rotation`.
_PROBE = """<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><up_axis>{axis}</up_axis></asset>
<library_geometries><geometry id="probe"><mesh>
<source id="positions">
<float_array id="array" count="12">0 0 0 1 0 0 0 2 0 0 0 3</float_array>
<technique_common><accessor source="#array" count="4" stride="3">
<param name="X" type="float"/><param name="Y" type="float"/>
<param name="Z" type="float"/></accessor></technique_common></source>
<vertices id="vertices"><input semantic="POSITION" source="#positions"/>
</vertices>
<triangles count="4"><input semantic="VERTEX" source="#vertices" offset="0"/>
<p>0 2 1 0 1 3 0 3 2 1 2 3</p></triangles>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="scene"><node id="node">
<instance_geometry url="#probe"/></node></visual_scene>
</library_visual_scenes>
<scene><instance_visual_scene url="#scene"/></scene></COLLADA>
"""


def up_axis(path: str | Path) -> str | None:
    """Read the ``up_axis`` a COLLADA file declares.

    Args:
        path: Mesh file path.

    Returns:
        ``"X_UP"``, ``"Y_UP"`` or ``"Z_UP"``; None when the file is not a
        readable ``.dae`` file or declares no axis.
    """
    path = Path(path)
    if path.suffix.lower() != ".dae":
        return None
    try:
        with path.open(encoding="utf-8", errors="replace") as stream:
            header = stream.read(_HEADER_CHARACTERS)
    except OSError:
        return None
    match = _UP_AXIS_PATTERN.search(header)
    return None if match is None else match.group(1)


@functools.lru_cache(maxsize=None)
def loader_rotation(axis: str) -> np.ndarray:
    """Measure the rotation coal's mesh loader applies to a COLLADA axis.

    The probe is a tetrahedron with vertices at the origin and at 1, 2 and
    3 along the file's x, y and z axes: the length of a loaded vertex tells
    which axis it comes from even if the loader reorders the vertices, and
    its direction is that axis's image.

    Args:
        axis: ``"X_UP"``, ``"Y_UP"`` or ``"Z_UP"``.

    Returns:
        The 3x3 rotation [-] mapping the file's coordinates to the loaded
        vertices (the identity when the loader ignores ``up_axis``).

    Raises:
        KeyError: If ``axis`` is not one of the three conventions.
    """
    UP_AXIS_ROTATIONS[axis]  # validate before writing the probe
    with tempfile.TemporaryDirectory(prefix="robots-collada-") as directory:
        probe = Path(directory) / "probe.dae"
        probe.write_text(_PROBE.format(axis=axis))
        mesh = coal.MeshLoader().load(str(probe), np.ones(3))
        vertices = np.array(mesh.vertices(), dtype=float)
    rotation = np.zeros((3, 3))
    for vertex in vertices:
        length = float(np.linalg.norm(vertex))
        if length > 0.5:
            rotation[:, round(length) - 1] = vertex / length
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6):
        raise RuntimeError(
            f"coal loaded the {axis} probe mesh as {vertices.tolist()}, "
            "not a rotation of its vertices"
        )
    rotation.setflags(write=False)
    return rotation


def correction(axis: str) -> np.ndarray:
    """Rotation still to apply to meshes loaded from a COLLADA axis.

    Args:
        axis: ``"X_UP"``, ``"Y_UP"`` or ``"Z_UP"``.

    Returns:
        The 3x3 rotation [-] :math:`C = R_{spec} A^T` bringing loaded
        vertices into the URDF's Z-up convention.
    """
    return UP_AXIS_ROTATIONS[axis] @ loader_rotation(axis).T


def _rotated_mesh(
    geometry: coal.BVHModelBase, rotation: np.ndarray
) -> coal.BVHModelOBBRSS:
    """Copy a mesh with its vertices rotated (a new object, not shared)."""
    vertices = np.array(geometry.vertices(), dtype=float) @ rotation.T
    triangles = np.array(
        [
            [t[0], t[1], t[2]]
            for t in (
                geometry.tri_indices(i) for i in range(geometry.num_tris)
            )
        ],
        dtype=np.int64,
    )
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(triangles), len(vertices))
    mesh.addVertices(vertices)
    mesh.addTriangles(triangles)
    mesh.endModel()
    return mesh


def correct_up_axes(
    geometry_model: pin.GeometryModel,
    skip_frames: Collection[int] = (),
) -> tuple[str, ...]:
    """Rotate the meshes whose COLLADA ``up_axis`` the loader ignored.

    Each mesh geometry (coal ``BVHModel``) loaded from a ``.dae`` file
    whose correction is not the identity is replaced by a rotated copy;
    other geometries, and the placements, are left as they are.

    Args:
        geometry_model: Collision or visual model, modified in place.
        skip_frames: Indices of the (link) frames whose geometries are kept
            as loaded, for URDF origins that already compensate the axis
            (iCub's ``r_shoulder_1``).

    Returns:
        Names of the corrected geometry objects.
    """
    corrected = []
    for geometry_object in geometry_model.geometryObjects:
        geometry = geometry_object.geometry
        if not isinstance(geometry, coal.BVHModelBase):
            continue
        if geometry_object.parentFrame in skip_frames:
            continue
        axis = up_axis(geometry_object.meshPath)
        if axis is None:
            continue
        rotation = correction(axis)
        if np.allclose(rotation, np.eye(3), atol=_ROTATION_TOLERANCE):
            continue
        geometry_object.geometry = _rotated_mesh(geometry, rotation)
        corrected.append(geometry_object.name)
    return tuple(corrected)
