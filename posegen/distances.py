r"""Numeric capsule distances at a configuration (active-set checks).

The posture NLP constrains only the capsule pairs (robot-robot and
robot-obstacle) that are close at the start; after a solve, every
candidate pair is measured here, numerically, and the close ones are
added (see :func:`posegen.solve.solve_posture`). Everything is vectorised
NumPy over Pinocchio's forward kinematics, so thousands of pairs cost
well under a millisecond; box and bar obstacles use coal's exact
capsule-box and capsule-capsule distances.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_region.contacts import frame_from_normal

from .environment import HalfSpace, Obstacle


def capsule_world_segments(
    model: pin.Model,
    capsules: Sequence,
    q: npt.ArrayLike,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World end points and radii of capsules at a configuration.

    Args:
        model: Pinocchio model.
        capsules: Capsules (``parent_joint``, local ``a``, ``b``,
            ``radius``).
        q: Configuration (nq,).

    Returns:
        ``A`` (n, 3), ``B`` (n, 3) [m] and radii (n,) [m].
    """
    data = model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    joints = np.array([c.parent_joint for c in capsules], dtype=int)
    rotations = np.array([data.oMi[j].rotation for j in range(model.njoints)])
    origins = np.array([data.oMi[j].translation for j in range(model.njoints)])
    a = np.array([c.a for c in capsules], dtype=float).reshape(-1, 3)
    b = np.array([c.b for c in capsules], dtype=float).reshape(-1, 3)
    A = np.einsum("nij,nj->ni", rotations[joints], a) + origins[joints]
    B = np.einsum("nij,nj->ni", rotations[joints], b) + origins[joints]
    radii = np.array([c.radius for c in capsules], dtype=float)
    return A, B, radii


def segment_distances(
    P0: np.ndarray, P1: np.ndarray, Q0: np.ndarray, Q1: np.ndarray
) -> np.ndarray:
    """Distances (n,) [m] between segments [P0, P1] and [Q0, Q1] (n, 3).

    Exact closest points (Ericson, *Real-Time Collision Detection*,
    section 5.1.9), vectorised, with degenerate segments handled.
    """
    d1 = P1 - P0
    d2 = Q1 - Q0
    r = P0 - Q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    tiny = 1e-18
    denom = a * e - b * b
    s = np.where(
        denom > tiny,
        np.clip((b * f - c * e) / np.maximum(denom, tiny), 0, 1),
        0,
    )
    s = np.where(a > tiny, s, 0.0)
    t = np.where(e > tiny, (b * s + f) / np.maximum(e, tiny), 0.0)
    # Clamp t and recompute s where t left [0, 1].
    low = t < 0
    high = t > 1
    t = np.clip(t, 0, 1)
    s_low = np.where(a > tiny, np.clip(-c / np.maximum(a, tiny), 0, 1), 0.0)
    s_high = np.where(
        a > tiny, np.clip((b - c) / np.maximum(a, tiny), 0, 1), 0.0
    )
    s = np.where(low, s_low, np.where(high, s_high, s))
    # Degenerate segments (Ericson's special cases): a point against a
    # segment, or two points.
    point2 = e <= tiny
    s = np.where(
        point2 & (a > tiny), np.clip(-c / np.maximum(a, tiny), 0, 1), s
    )
    t = np.where(point2, 0.0, t)
    point1 = a <= tiny
    t = np.where(
        point1 & (e > tiny), np.clip(f / np.maximum(e, tiny), 0, 1), t
    )
    s = np.where(point1, 0.0, s)
    closest1 = P0 + s[:, None] * d1
    closest2 = Q0 + t[:, None] * d2
    return np.linalg.norm(closest1 - closest2, axis=1)


def capsule_pair_distances(
    A: np.ndarray,
    B: np.ndarray,
    radii: np.ndarray,
    pairs: Sequence[tuple[int, int]],
) -> np.ndarray:
    """Surface distances (m,) [m] of capsule index pairs (negative: overlap).

    Args:
        A: World segment starts (n, 3) [m].
        B: World segment ends (n, 3) [m].
        radii: Radii (n,) [m].
        pairs: Index pairs.
    """
    if not len(pairs):
        return np.zeros(0)
    index = np.asarray(pairs, dtype=int).reshape(-1, 2)
    i, j = index[:, 0], index[:, 1]
    return segment_distances(A[i], B[i], A[j], B[j]) - radii[i] - radii[j]


def _coal_capsule(a: np.ndarray, b: np.ndarray, radius: float):
    """The coal capsule and transform of a world segment."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    rotation = frame_from_normal(z)
    return (
        coal.Capsule(float(radius), length),
        coal.Transform3s(rotation, 0.5 * (a + b)),
    )


def coal_transform(placement: pin.SE3) -> coal.Transform3s:
    """The coal transform of a Pinocchio placement."""
    return coal.Transform3s(placement.rotation, placement.translation)


def coal_signed_distance(
    shape1: Any,
    transform1: coal.Transform3s,
    shape2: Any,
    transform2: coal.Transform3s,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Signed distance [m] of two coal shapes and their nearest points.

    Negative when they penetrate (EPA depth).

    Returns:
        The distance and the nearest points (3,) [m] on each shape, in the
        world frame.
    """
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    result = coal.DistanceResult()
    distance = coal.distance(
        shape1, transform1, shape2, transform2, request, result
    )
    return (
        float(distance),
        np.array(result.getNearestPoint1(), dtype=float),
        np.array(result.getNearestPoint2(), dtype=float),
    )


def capsule_obstacle_distance(
    a: np.ndarray, b: np.ndarray, radius: float, obstacle: Obstacle
) -> tuple[float, np.ndarray, np.ndarray]:
    """Signed distance [m] of a world capsule to an obstacle.

    Returns:
        The distance (negative: penetration), and the closest points on
        the capsule and on the obstacle (3,) [m].
    """
    if isinstance(obstacle, HalfSpace):
        heights = np.array(
            [obstacle.signed_distance(p[None])[0] for p in (a, b)]
        )
        k = int(np.argmin(heights))
        end = (a, b)[k]
        on_capsule = end - radius * obstacle.normal
        on_obstacle = end - heights[k] * obstacle.normal
        return float(heights[k] - radius), on_capsule, on_obstacle
    geometry, transform = _coal_capsule(a, b, radius)
    shape, placement = obstacle.coal_geometry()
    return coal_signed_distance(
        geometry, transform, shape, coal_transform(placement)
    )


def environment_distances(
    A: np.ndarray,
    B: np.ndarray,
    radii: np.ndarray,
    obstacles: Sequence[Obstacle],
    pairs: Sequence[tuple[int, int]],
) -> np.ndarray:
    """Signed distances (m,) [m] of (capsule, obstacle) index pairs.

    Half-spaces are vectorised (exact: the lower end sphere); boxes and
    bars go through coal.

    Args:
        A: World segment starts (n, 3) [m].
        B: World segment ends (n, 3) [m].
        radii: Radii (n,) [m].
        obstacles: The obstacles indexed by the pairs.
        pairs: ``(capsule index, obstacle index)`` pairs.
    """
    out = np.zeros(len(pairs))
    for row, (k, o) in enumerate(pairs):
        obstacle = obstacles[o]
        if isinstance(obstacle, HalfSpace):
            out[row] = (
                min(
                    float(A[k] @ obstacle.normal),
                    float(B[k] @ obstacle.normal),
                )
                - obstacle.offset
                - radii[k]
            )
        else:
            out[row] = capsule_obstacle_distance(
                A[k], B[k], float(radii[k]), obstacle
            )[0]
    return out
