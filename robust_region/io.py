"""JSON formats: stance files and ``robust_region/region-v1`` results.

Stance file (all lengths in m, mass in kg, gravity in m/s^2, forces in N)::

    {"mass": 38.0, "gravity": [0, 0, -9.81],
     "contacts": [{"position": [0.1, 0.2, 0.0], "normal": [0, 0, 1],
                   "friction": 0.5, "name": "optional"}],
     "com_ball": {"center": [0, 0, 0.8], "radius": 1.0},
     "force_limit": 800.0}

``com_ball`` and ``force_limit`` are optional. Region file::

    {"format": "robust_region/region-v1", "dimension": 2,
     "method": "recursive",
     "inner": {"vertices": [...], "A": [...], "b": [...]},
     "outer": {"vertices": [...], "A": [...], "b": [...]},
     "measure_inner": 0.0, "measure_outer": 0.0,
     "iterations": 0, "solver_calls": 0, "time_s": 0.0,
     "converged": true, "gap": 0.0, "tol": 0.001, "abs_tol": 0.0,
     "stop_reason": "tol"}

with ``A x <= b`` in world coordinates [m]; optional keys ``height`` [m],
``accelerations`` [m/s^2], ``radius`` [m/s^2], ``timings`` [s] and
``directions`` (unit rows, the start of a region for a nearby stance;
see :attr:`~robust_region.region.Region.directions`).

``converged`` says whether the refinement met the request: ``gap``, the
relative gap :math:`(M_{out} - M_{in}) / M_{in}` [-] of the areas [m^2]
or volumes [m^3], is at most ``tol`` [-], or the absolute gap at most
``abs_tol`` [m^2 or m^3], or nothing was left to refine. ``stop_reason``
is one of ``"tol"``, ``"abs_tol"``, ``"exact"``, ``"max_iter"`` and
``"time_limit"``. The writer always writes these five keys; documents
written before they existed are still read: ``tol`` and ``stop_reason``
are then ``None``, ``abs_tol`` is 0, and ``converged`` is inferred as
``gap <= tol`` (or ``<= abs_tol``) when ``tol`` is given, else False: a
region is never claimed to meet a request nobody recorded.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .contacts import Contact
from .exceptions import FormatError
from .files import read_json, write_json
from .polygon import Polygon
from .region import STOP_REASONS, Region
from .stance import ComBall, Stance

REGION_FORMAT = "robust_region/region-v1"


def _require(data: Mapping[str, Any], key: str, path: str) -> Any:
    if key not in data:
        raise FormatError(f"{path}{key}", "missing key")
    return data[key]


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FormatError(key, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise FormatError(key, f"non-finite value {value!r}")
    return float(value)


def _vector(value: Any, key: str, size: int) -> list[float]:
    if not isinstance(value, list) or len(value) != size:
        raise FormatError(
            key, f"expected a list of {size} numbers, got {value!r}"
        )
    return [_number(v, f"{key}[{i}]") for i, v in enumerate(value)]


def _object(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, dict):
        raise FormatError(key, f"expected an object, got {value!r}")
    return value


def stance_from_dict(data: Any) -> Stance:
    """Parse a stance document.

    Args:
        data: The decoded JSON document.

    Returns:
        The validated stance.

    Raises:
        FormatError: A key is missing or has the wrong type (the message
            names the key).
        InvalidInputError: A value is invalid (e.g. friction <= 0).
    """
    root = _object(data, "stance")
    mass = _number(_require(root, "mass", ""), "mass")
    gravity = _vector(_require(root, "gravity", ""), "gravity", 3)
    raw_contacts = _require(root, "contacts", "")
    if not isinstance(raw_contacts, list):
        raise FormatError("contacts", "expected a list of contacts")
    contacts = []
    for i, item in enumerate(raw_contacts):
        key = f"contacts[{i}]"
        entry = _object(item, key)
        name = entry.get("name", "")
        if not isinstance(name, str):
            raise FormatError(
                f"{key}.name", f"expected a string, got {name!r}"
            )
        contacts.append(
            Contact(
                _vector(
                    _require(entry, "position", f"{key}."),
                    f"{key}.position",
                    3,
                ),
                _vector(
                    _require(entry, "normal", f"{key}."), f"{key}.normal", 3
                ),
                _number(
                    _require(entry, "friction", f"{key}."), f"{key}.friction"
                ),
                name,
                field_prefix=key,
            )
        )
    ball = None
    if root.get("com_ball") is not None:
        entry = _object(root["com_ball"], "com_ball")
        ball = ComBall(
            _vector(
                _require(entry, "center", "com_ball."), "com_ball.center", 3
            ),
            _number(_require(entry, "radius", "com_ball."), "com_ball.radius"),
        )
    limit = None
    if root.get("force_limit") is not None:
        limit = _number(root["force_limit"], "force_limit")
    return Stance(mass, gravity, contacts, ball, limit)


def stance_to_dict(stance: Stance) -> dict[str, Any]:
    """Stance document of ``stance`` (inverse of :func:`stance_from_dict`)."""
    out: dict[str, Any] = {
        "mass": stance.mass,
        "gravity": stance.gravity.tolist(),
        "contacts": [c.to_dict() for c in stance.contacts],
    }
    if stance.com_ball is not None:
        out["com_ball"] = {
            "center": stance.com_ball.center.tolist(),
            "radius": stance.com_ball.radius,
        }
    if stance.force_limit is not None:
        out["force_limit"] = stance.force_limit
    return out


def load_stance(path: str | Path) -> Stance:
    """Read a stance JSON file (see the module docstring)."""
    return stance_from_dict(read_json(path))


def save_stance(stance: Stance, path: str | Path) -> None:
    """Write ``stance`` as a stance JSON file (atomically)."""
    write_json(path, stance_to_dict(stance), indent=2)


def _set_to_dict(convex: Any) -> dict[str, Any]:
    return {
        "vertices": np.asarray(convex.vertices).tolist(),
        "A": np.asarray(convex.A).tolist(),
        "b": np.asarray(convex.b).tolist(),
    }


def region_to_dict(region: Region) -> dict[str, Any]:
    """``robust_region/region-v1`` document of ``region``."""
    out: dict[str, Any] = {
        "format": REGION_FORMAT,
        "dimension": region.dimension,
        "method": region.method,
        "inner": _set_to_dict(region.inner),
        "outer": _set_to_dict(region.outer),
        "measure_inner": region.measure_inner,
        "measure_outer": region.measure_outer,
        "iterations": region.iterations,
        "solver_calls": region.solver_calls,
        "time_s": region.time_s,
        "timings": dict(region.timings),
        "converged": bool(region.converged),
        "gap": region.relative_gap,
        "tol": region.tol,
        "abs_tol": region.abs_tol,
        "stop_reason": region.stop_reason,
    }
    if region.height is not None:
        out["height"] = region.height
    if region.accelerations is not None:
        out["accelerations"] = np.asarray(region.accelerations).tolist()
    if region.radius is not None:
        out["radius"] = region.radius
    if region.directions is not None:
        out["directions"] = np.asarray(region.directions).tolist()
    return out


def _matrix(value: Any, key: str, columns: int) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise FormatError(key, "expected a non-empty list of rows")
    rows = [
        _vector(row, f"{key}[{i}]", columns) for i, row in enumerate(value)
    ]
    return np.array(rows)


def _set_from_dict(data: Any, key: str, dimension: int) -> Any:
    entry = _object(data, key)
    vertices = _matrix(
        _require(entry, "vertices", f"{key}."), f"{key}.vertices", dimension
    )
    A = _matrix(_require(entry, "A", f"{key}."), f"{key}.A", dimension)
    raw_b = _require(entry, "b", f"{key}.")
    b = np.array(_vector(raw_b, f"{key}.b", len(A)))
    for name, array in (("vertices", vertices), ("A", A), ("b", b)):
        array.setflags(write=False)
    if dimension == 2:
        return Polygon(vertices, A, b)
    from .polyhedron import Polyhedron

    return Polyhedron(A, b, vertices)


def _optional_number(root: Mapping[str, Any], key: str) -> float | None:
    """``root[key]`` as a finite number >= 0, or None if absent or null."""
    if root.get(key) is None:
        return None
    value = _number(root[key], key)
    if value < 0:
        raise FormatError(key, f"expected a number >= 0, got {value!r}")
    return value


def _convergence(
    root: Mapping[str, Any], relative_gap: float, absolute_gap: float
) -> dict[str, Any]:
    """The ``converged``, ``tol``, ``abs_tol`` and ``stop_reason`` fields.

    ``gap`` is checked to be a number when present; the region's gap is
    recomputed from its sets. Without ``converged``, it is inferred from
    ``tol`` (and ``abs_tol``) when given, else False (see the module
    docstring).
    """
    tol = _optional_number(root, "tol")
    abs_tol = _optional_number(root, "abs_tol") or 0.0
    _optional_number(root, "gap")
    reason = root.get("stop_reason")
    if reason is not None and reason not in STOP_REASONS:
        raise FormatError(
            "stop_reason",
            f"expected one of {sorted(STOP_REASONS)}, got {reason!r}",
        )
    if root.get("converged") is not None:
        converged = root["converged"]
        if not isinstance(converged, bool):
            raise FormatError(
                "converged", f"expected true or false, got {converged!r}"
            )
    elif tol is not None:
        converged = relative_gap <= tol or absolute_gap <= abs_tol
    else:
        converged = False
    return {
        "converged": converged,
        "tol": tol,
        "abs_tol": abs_tol,
        "stop_reason": reason,
    }


def region_from_dict(data: Any) -> Region:
    """Parse a ``robust_region/region-v1`` document.

    Documents without the convergence keys (written by earlier versions)
    are read; ``converged`` is then inferred as described in the module
    docstring.

    Raises:
        FormatError: Wrong format tag, missing keys or wrong types.
    """
    root = _object(data, "region")
    tag = _require(root, "format", "")
    if tag != REGION_FORMAT:
        raise FormatError("format", f"expected {REGION_FORMAT!r}, got {tag!r}")
    dimension = _require(root, "dimension", "")
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise FormatError("dimension", f"expected 2 or 3, got {dimension!r}")
    method = _require(root, "method", "")
    if method not in ("recursive", "bounds", "prisms"):
        raise FormatError("method", f"unknown method {method!r}")
    timings = root.get("timings", {})
    accelerations = root.get("accelerations")
    inner = _set_from_dict(_require(root, "inner", ""), "inner", dimension)
    outer = _set_from_dict(_require(root, "outer", ""), "outer", dimension)
    measures = [
        float(convex.area) if dimension == 2 else float(convex.volume)
        for convex in (inner, outer)
    ]
    absolute_gap = measures[1] - measures[0]
    convergence = _convergence(
        root,
        absolute_gap / measures[0] if measures[0] > 0 else math.inf,
        absolute_gap,
    )
    return Region(
        dimension=int(dimension),
        method=str(method),
        inner=inner,
        outer=outer,
        iterations=int(
            _number(_require(root, "iterations", ""), "iterations")
        ),
        solver_calls=int(
            _number(_require(root, "solver_calls", ""), "solver_calls")
        ),
        time_s=_number(_require(root, "time_s", ""), "time_s"),
        timings={
            str(k): _number(v, f"timings.{k}")
            for k, v in _object(timings, "timings").items()
        },
        height=(
            None
            if root.get("height") is None
            else _number(root["height"], "height")
        ),
        accelerations=(
            None
            if accelerations is None
            else _matrix(accelerations, "accelerations", 3)
        ),
        radius=(
            None
            if root.get("radius") is None
            else _number(root["radius"], "radius")
        ),
        directions=_directions(root.get("directions")),
        **convergence,
    )


def _directions(value: Any) -> np.ndarray | None:
    """The optional ``directions`` key: unit rows (3), or None."""
    if value is None:
        return None
    directions = _matrix(value, "directions", 3)
    norms = np.linalg.norm(directions, axis=1)
    if not np.allclose(norms, 1.0, rtol=0.0, atol=1e-9):
        bad = int(np.argmax(np.abs(norms - 1.0)))
        raise FormatError(
            f"directions[{bad}]", f"expected a unit vector, norm {norms[bad]}"
        )
    directions.setflags(write=False)
    return directions


def save_region(region: Region, path: str | Path) -> None:
    """Write ``region`` as a ``robust_region/region-v1`` file (atomically)."""
    write_json(path, region_to_dict(region))


def load_region(path: str | Path) -> Region:
    """Read a ``robust_region/region-v1`` JSON file."""
    return region_from_dict(read_json(path))
