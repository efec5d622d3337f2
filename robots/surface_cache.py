"""On-disk cache of a robot's measured contact surfaces.

The contact surfaces of a description (:mod:`robots.surfaces`: soles,
hand points, palms and other faces, grasps) are measured when a robot is
loaded: the hands' visual meshes are read and the collision hulls are cut
by slabs, about 0.8 s of talos's 1 s load. They depend only on what this
module hashes, so they are stored once in the capsule cache directory
(:func:`robots.primitives.cache_directory`, ``$ROBUST_POSEGEN_CACHE``;
empty disables caching) and read back by later loads (a few
milliseconds).

The key (:func:`surfaces_key`) is the SHA-256 of :data:`SURFACE_VERSION`,
the source of :mod:`robots.surfaces` (a change of the measuring code
invalidates the cache by itself), the description's content
(:meth:`~robots.catalog.RobotDescription.key`), the URDF and SRDF
content hashes, the reference posture the surfaces are measured at, every
collision object (:func:`robots.primitives.update_geometry_digest`) and
the path, size and modification time of each visual mesh file of the
measured links. A surface that failed to measure raises at load time as
before: only fully measured surface sets are written.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import surfaces as surfaces_module
from .catalog import RobotDescription
from .primitives import (
    cache_directory,
    read_cache_arrays,
    update_geometry_digest,
    write_cache_arrays,
)
from .surfaces import ContactSurface

logger = logging.getLogger(__name__)

#: Version of the cached layout; bump it to invalidate on-disk caches.
SURFACE_VERSION = 1


def surfaces_key(
    description: RobotDescription,
    urdf_sha256: str,
    srdf_sha256: str | None,
    reference: np.ndarray,
    collision_model: pin.GeometryModel,
    stamps: Sequence[str],
) -> str:
    """Hash what a robot's measured surfaces depend on.

    Args:
        description: The robot's description.
        urdf_sha256: SHA-256 of the URDF's content.
        srdf_sha256: SHA-256 of the SRDF's content, or None.
        reference: Configuration the surfaces are measured at (nq,).
        collision_model: The collision geometry.
        stamps: One entry per measured visual mesh file (its name, path,
            size and modification time; ``robots.loader`` reads them).

    Returns:
        Hexadecimal SHA-256 (see the module docstring).
    """
    digest = hashlib.sha256()
    digest.update(f"surfaces|{SURFACE_VERSION}|".encode())
    digest.update(Path(surfaces_module.__file__).read_bytes())
    digest.update(
        f"|{description.key()!r}|{urdf_sha256}|{srdf_sha256}|".encode()
    )
    digest.update(np.ascontiguousarray(reference, dtype=float).tobytes())
    update_geometry_digest(digest, collision_model)
    for stamp in stamps:
        digest.update(f"|{stamp}".encode())
    return digest.hexdigest()


def surfaces_cache_path(name: str, key: str) -> Path | None:
    """The cache file of a robot's surfaces, or None if caching is off."""
    directory = cache_directory()
    if directory is None:
        return None
    return directory / f"surfaces-{name}-{key[:24]}.npz"


def save_surfaces(
    path: Path, key: str, surfaces: Mapping[str, ContactSurface]
) -> bool:
    """Write surfaces to a cache file atomically.

    Args:
        path: Cache file.
        key: :func:`surfaces_key`.
        surfaces: The measured surfaces, by name.

    Returns:
        True when written; False (logged at debug level) when not.
    """
    values = list(surfaces.values())
    normals = [
        np.zeros((0, 3)) if s.normals is None else s.normals for s in values
    ]
    return write_cache_arrays(
        path,
        "surface",
        version=np.array(SURFACE_VERSION),
        key=np.array(key),
        names=np.array([s.name for s in values]),
        frames=np.array([s.frame for s in values]),
        kinds=np.array([s.kind for s in values]),
        offsets=np.array([s.offset.homogeneous for s in values]),
        counts=np.array([len(s.points) for s in values]),
        points=np.vstack([s.points for s in values]),
        normal_counts=np.array([len(n) for n in normals]),
        normals=np.vstack(normals),
    )


def load_surfaces(path: Path, key: str) -> dict[str, ContactSurface] | None:
    """Read surfaces from a cache file.

    Args:
        path: Cache file.
        key: Expected :func:`surfaces_key`.

    Returns:
        The surfaces by name, in the order they were measured, or None
        when the file is missing, unreadable, of another version or key,
        or malformed.
    """
    arrays = read_cache_arrays(path, "surface")
    if arrays is None:
        return None
    try:
        if (
            int(arrays["version"]) != SURFACE_VERSION
            or str(arrays["key"]) != key
        ):
            logger.debug("surface cache %s stale, measuring", path)
            return None
        names, frames, kinds = (
            arrays["names"],
            arrays["frames"],
            arrays["kinds"],
        )
        offsets, counts = arrays["offsets"], arrays["counts"]
        normal_counts = arrays["normal_counts"]
        points = np.split(arrays["points"], np.cumsum(counts)[:-1])
        normals = np.split(arrays["normals"], np.cumsum(normal_counts)[:-1])
        surfaces = {}
        for k, name in enumerate(names):
            homogeneous = offsets[k]
            surfaces[str(name)] = ContactSurface(
                name=str(name),
                frame=str(frames[k]),
                offset=pin.SE3(homogeneous[:3, :3], homogeneous[:3, 3]),
                points=points[k],
                kind=str(kinds[k]),
                normals=normals[k] if normal_counts[k] else None,
            )
        return surfaces
    except (KeyError, TypeError, ValueError, IndexError) as exn:
        logger.debug("surface cache %s malformed: %s", path, exn)
        return None
