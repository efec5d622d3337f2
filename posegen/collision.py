r"""Symbolic (CasADi SX) distances between capsules, for NLP constraints.

A capsule is the set of points within ``radius`` of a segment
:math:`[a, b]` fixed in the frame of a joint. Any object with the
attributes ``name``, ``parent_joint``, ``a``, ``b`` (3-vectors in the
parent joint frame, in [m]) and ``radius`` (in [m]) will do, such as the
``robots`` package's ``Capsule``; see :class:`CapsuleLike`.

Two formulations of the capsule-capsule distance are offered:

``method="segment"`` (default): exact.
    The closest points of the two segments are found in closed form
    (Ericson, *Real-Time Collision Detection*, 2005, section 5.1.9) with
    hard clamps of the segment parameters to :math:`[0, 1]`. The value is
    the exact surface-to-surface distance :math:`d = \|P(s^*) - Q(t^*)\| -
    r_1 - r_2`, so constraints on it are exact. Since :math:`d^2` is the
    minimum of a convex quadratic over :math:`[0, 1]^2`, Danskin's
    (envelope) theorem makes it continuously differentiable wherever that
    minimiser is unique, i.e. everywhere except at exactly parallel
    overlapping segments, where it has a concave kink (the minimum of two
    smooth branches); its second derivatives jump where a clamp becomes
    active. The automatic derivative through the clamps is the envelope
    gradient. IPOPT copes with these (a kink is met only when the
    constraint is active at a parallel configuration).

``method="spheres"``: smooth and conservative.
    Each capsule is covered by a chain of :math:`n` spheres centred on its
    segment, with spacing :math:`\delta \le L / (n - 1)` and inflated
    radius :math:`R = \sqrt{r^2 + (\delta / 2)^2}` so that the union
    contains the capsule. The distance is a log-sum-exp soft minimum of
    the sphere-sphere distances
    :math:`d_{ij} = \|c_i - c_j\| - R_1 - R_2`:

    .. math::

        \tilde d = -\frac{1}{\beta} \log \sum_{ij} e^{-\beta d_{ij}}

    which is :math:`C^\infty` and a *lower* bound of the true distance
    (covering sets are closer than the sets they cover, and the soft
    minimum is below the minimum):

    .. math::

        d - (R_1 - r_1) - (R_2 - r_2) - \frac{\ln(n_1 n_2)}{\beta}
        \le \tilde d \le d.

    The number of spheres is chosen so that :math:`R - r` is at most
    ``sphere_tolerance``.

Square roots are regularised as :math:`\sqrt{x^2 + \epsilon^2} - \epsilon`
(``eps``, in [m]), which is below the true norm by at most
:math:`\epsilon` and differentiable at 0.
"""

from __future__ import annotations

import functools
import math
from typing import Literal, Protocol

import casadi as ca
import numpy as np
import numpy.typing as npt

from .exceptions import InvalidInputError
from .kinematics import SymbolicKinematics

#: Regularisation of the Euclidean norm at zero, in [m].
DEFAULT_EPS: float = 1e-9

#: Default bound on the inflation of each sphere-chain radius, in [m].
DEFAULT_SPHERE_TOLERANCE: float = 0.005

#: Default sharpness of the soft minimum of sphere distances, in [1/m].
DEFAULT_SHARPNESS: float = 500.0


class CapsuleLike(Protocol):
    """What this module needs from a capsule.

    Attributes:
        name: Name of the capsule (for error messages).
        parent_joint: Index of the joint whose frame carries the capsule.
        a: First end of the segment (3,) in the joint frame, in [m].
        b: Second end of the segment (3,) in the joint frame, in [m].
        radius: Radius in [m].
    """

    @property
    def name(self) -> str:
        """Name of the capsule."""

    @property
    def parent_joint(self) -> int:
        """Index of the parent joint."""

    @property
    def a(self) -> npt.ArrayLike:
        """First segment end [m]."""

    @property
    def b(self) -> npt.ArrayLike:
        """Second segment end [m]."""

    @property
    def radius(self) -> float:
        """Radius [m]."""


def _endpoints(capsule: CapsuleLike) -> tuple[np.ndarray, np.ndarray]:
    """Validated local endpoints of a capsule.

    Args:
        capsule: The capsule.

    Returns:
        The endpoints ``a`` and ``b`` (3,) in the joint frame, in [m].

    Raises:
        InvalidInputError: If an endpoint is not a finite 3-vector or the
            radius is negative.
    """
    ends = []
    for field in ("a", "b"):
        value = np.asarray(getattr(capsule, field), dtype=float).reshape(-1)
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise InvalidInputError(
                f"{capsule.name}.{field}", value, "expected a finite 3-vector"
            )
        ends.append(value)
    if not capsule.radius >= 0.0:
        raise InvalidInputError(
            f"{capsule.name}.radius", capsule.radius, "expected >= 0 [m]"
        )
    return ends[0], ends[1]


def capsule_segment_sx(
    kin: SymbolicKinematics, capsule: CapsuleLike
) -> tuple[ca.SX, ca.SX]:
    r"""World positions of the two ends of a capsule's segment.

    .. math::

        a_w = {}^oR_i a + {}^op_i, \qquad b_w = {}^oR_i b + {}^op_i

    Args:
        kin: Symbolic kinematics of the robot.
        capsule: The capsule (see :class:`CapsuleLike`).

    Returns:
        ``(a_w, b_w)``, each (3, 1) in [m], functions of ``kin.q``.

    Raises:
        InvalidInputError: If the capsule is malformed or its joint index
            is out of range.
    """
    a, b = _endpoints(capsule)
    rotation, position = kin.joint_placement(capsule.parent_joint)
    return (
        position + rotation @ ca.DM(a),
        position + rotation @ ca.DM(b),
    )


def _norm(vector: ca.SX, eps: float) -> ca.SX:
    r"""Regularised norm :math:`\sqrt{\|v\|^2 + \epsilon^2} - \epsilon`."""
    return ca.sqrt(ca.sumsqr(vector) + eps * eps) - eps


def _clamp01(value: ca.SX) -> ca.SX:
    """Clamp to :math:`[0, 1]`."""
    return ca.fmin(ca.fmax(value, 0.0), 1.0)


def segment_distance_sx(
    p1: ca.SX,
    q1: ca.SX,
    p2: ca.SX,
    q2: ca.SX,
    length1: float,
    length2: float,
    *,
    eps: float = DEFAULT_EPS,
) -> ca.SX:
    r"""Exact distance between segments :math:`[p_1, q_1]`, :math:`[p_2, q_2]`.

    With :math:`d_1 = q_1 - p_1`, :math:`d_2 = q_2 - p_2`,
    :math:`r = p_1 - p_2`, the closest points are :math:`p_1 + s d_1` and
    :math:`p_2 + t d_2` where (Ericson's algorithm)

    .. math::

        s_0 = \mathrm{clamp}\left(\frac{b f - c e}{a e - b^2}\right), \quad
        t = \frac{b s_0 + f}{e}, \quad
        s = \begin{cases}
            \mathrm{clamp}(-c / a) & t < 0 \\
            \mathrm{clamp}((b - c) / a) & t > 1 \\
            s_0 & \text{otherwise}
        \end{cases}

    and :math:`t` is then clamped to :math:`[0, 1]`, with :math:`a = d_1
    \cdot d_1`, :math:`b = d_1 \cdot d_2`, :math:`c = d_1 \cdot r`,
    :math:`e = d_2 \cdot d_2`, :math:`f = d_2 \cdot r`. For parallel
    segments (:math:`a e = b^2`) any :math:`s_0 \in [0, 1]` gives the
    right answer, so the denominator is only kept away from zero.

    The segment lengths are passed as numbers because for capsules fixed
    in a body they do not depend on the configuration; zero lengths
    (spheres) select the point-segment or point-point formula.

    Args:
        p1: First end of segment 1 (3, 1) in [m].
        q1: Second end of segment 1 (3, 1) in [m].
        p2: First end of segment 2 (3, 1) in [m].
        q2: Second end of segment 2 (3, 1) in [m].
        length1: :math:`\|q_1 - p_1\|` in [m].
        length2: :math:`\|q_2 - p_2\|` in [m].
        eps: Regularisation of the norm at zero, in [m].

    Returns:
        Distance between the segments in [m] (scalar ``ca.SX``).
    """
    tiny = 1e-12  # [m^2]: below this squared length a segment is a point
    a, e = length1 * length1, length2 * length2
    kind = ("point" if a <= tiny else "segment") + (
        "_point" if e <= tiny else "_segment"
    )
    return _segment_template(kind, eps)(p1, q1, p2, q2, a, e)


@functools.lru_cache(maxsize=None)
def _segment_template(kind: str, eps: float) -> ca.Function:
    """Segment distance compiled once, then inlined by calling it on SX.

    Calling an SX ``ca.Function`` on SX arguments substitutes its graph,
    which is several times faster than rebuilding the expression from
    Python for each of the hundreds of capsule pairs of a humanoid.

    Args:
        kind: ``"<1>_<2>"`` with each of ``point`` or ``segment``.
        eps: Regularisation of the norm at zero, in [m].

    Returns:
        Function ``(p1, q1, p2, q2, a, e) -> distance`` with ``a`` and
        ``e`` the squared lengths of the segments in [m^2].
    """
    p1, q1, p2, q2 = (ca.SX.sym(name, 3) for name in ("p1", "q1", "p2", "q2"))
    a, e = ca.SX.sym("a"), ca.SX.sym("e")
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    if kind == "point_point":
        distance = _norm(r, eps)
    elif kind == "point_segment":
        t = _clamp01(ca.dot(d2, r) / e)
        distance = _norm(r - t * d2, eps)
    elif kind == "segment_point":
        s = _clamp01(-ca.dot(d1, r) / a)
        distance = _norm(r + s * d1, eps)
    else:
        b, c, f = ca.dot(d1, d2), ca.dot(d1, r), ca.dot(d2, r)
        # Relative floor: parallel segments give any s0 in [0, 1] anyway.
        denom = ca.fmax(a * e - b * b, 1e-12 * a * e)
        s0 = _clamp01((b * f - c * e) / denom)
        t_num = b * s0 + f
        s = ca.if_else(
            t_num < 0.0,
            _clamp01(-c / a),
            ca.if_else(t_num > e, _clamp01((b - c) / a), s0),
        )
        t = _clamp01(t_num / e)
        distance = _norm(r + s * d1 - t * d2, eps)
    return ca.Function(
        f"segment_distance_{kind}",
        [p1, q1, p2, q2, a, e],
        [distance],
        ["p1", "q1", "p2", "q2", "a", "e"],
        ["distance"],
    )


def _sphere_chain(
    a: np.ndarray, b: np.ndarray, radius: float, tolerance: float
) -> tuple[np.ndarray, float]:
    r"""Parameters and radius of a sphere chain covering a capsule.

    Spheres centred at :math:`a + s_k (b - a)`, :math:`s_k = k / (n - 1)`,
    with radius :math:`R = \sqrt{r^2 + (\delta/2)^2}`, cover the capsule;
    :math:`n` is the smallest count with :math:`R - r \le` ``tolerance``.

    Args:
        a: First end (3,) in [m].
        b: Second end (3,) in [m].
        radius: Capsule radius in [m].
        tolerance: Bound on :math:`R - r` in [m].

    Returns:
        The parameters :math:`s_k` (n,) and the radius :math:`R` in [m].
    """
    length = float(np.linalg.norm(b - a))
    max_spacing = 2.0 * math.sqrt((radius + tolerance) ** 2 - radius**2)
    count = 1 if length == 0.0 else math.ceil(length / max_spacing) + 1
    spacing = 0.0 if count == 1 else length / (count - 1)
    return (
        np.linspace(0.0, 1.0, count),
        math.sqrt(radius**2 + (spacing / 2.0) ** 2),
    )


def capsule_distance_sx(
    kin: SymbolicKinematics,
    capsule1: CapsuleLike,
    capsule2: CapsuleLike,
    *,
    method: Literal["segment", "spheres"] = "segment",
    eps: float = DEFAULT_EPS,
    sphere_tolerance: float = DEFAULT_SPHERE_TOLERANCE,
    sharpness: float = DEFAULT_SHARPNESS,
) -> ca.SX:
    r"""Signed surface-to-surface distance between two capsules.

    .. math::

        d = \min_{s, t \in [0, 1]} \|P(s) - Q(t)\| - r_1 - r_2

    negative when they interpenetrate (then it is the segment distance
    minus the radii, not the penetration depth). See the module docstring
    for the two methods and their smoothness and conservativeness.

    Args:
        kin: Symbolic kinematics of the robot.
        capsule1: First capsule (see :class:`CapsuleLike`).
        capsule2: Second capsule.
        method: ``"segment"`` (exact, :math:`C^1` but at parallel
            segments) or ``"spheres"`` (smooth lower bound).
        eps: Regularisation of norms at zero, in [m].
        sphere_tolerance: For ``"spheres"``: bound on the inflation of each
            sphere radius over the capsule radius, in [m].
        sharpness: For ``"spheres"``: :math:`\beta` of the soft minimum, in
            [1/m]; the soft minimum is at most :math:`\ln(n_1 n_2)/\beta`
            below the minimum.

    Returns:
        The distance in [m], a scalar ``ca.SX`` of ``kin.q``.

    Raises:
        InvalidInputError: If a capsule is malformed, or ``method``,
            ``sphere_tolerance`` or ``sharpness`` is invalid.
    """
    a1, b1 = _endpoints(capsule1)
    a2, b2 = _endpoints(capsule2)
    p1, q1 = capsule_segment_sx(kin, capsule1)
    p2, q2 = capsule_segment_sx(kin, capsule2)
    if method == "segment":
        distance = segment_distance_sx(
            p1,
            q1,
            p2,
            q2,
            float(np.linalg.norm(b1 - a1)),
            float(np.linalg.norm(b2 - a2)),
            eps=eps,
        )
        return distance - capsule1.radius - capsule2.radius
    if method != "spheres":
        raise InvalidInputError(
            "method", method, "expected 'segment' or 'spheres'"
        )
    if not sphere_tolerance > 0.0:
        raise InvalidInputError(
            "sphere_tolerance", sphere_tolerance, "expected > 0 [m]"
        )
    if not sharpness > 0.0:
        raise InvalidInputError("sharpness", sharpness, "expected > 0 [1/m]")
    s1, radius1 = _sphere_chain(a1, b1, capsule1.radius, sphere_tolerance)
    s2, radius2 = _sphere_chain(a2, b2, capsule2.radius, sphere_tolerance)
    centres1 = [p1 + s * (q1 - p1) for s in s1]
    centres2 = [p2 + s * (q2 - p2) for s in s2]
    distances = ca.vertcat(
        *[
            _norm(c1 - c2, eps) - radius1 - radius2
            for c1 in centres1
            for c2 in centres2
        ]
    )
    # Shift by the hard minimum so that exp() neither under- nor
    # overflows; the shift cancels exactly in value and derivatives.
    shift = ca.mmin(distances)
    return (
        shift
        - ca.log(ca.sum1(ca.exp(-sharpness * (distances - shift)))) / sharpness
    )


def capsule_ground_clearances_sx(
    kin: SymbolicKinematics,
    capsule: CapsuleLike,
    ground_height: float = 0.0,
) -> ca.SX:
    r"""Heights of the two end spheres of a capsule above a ground plane.

    .. math::

        h_a = a_{w,z} - r - h, \qquad h_b = b_{w,z} - r - h

    The capsule is above the plane :math:`z = h` if and only if both are
    non-negative; as two smooth NLP constraints this avoids the kink of
    :func:`capsule_ground_distance_sx` when the segment is horizontal.

    Args:
        kin: Symbolic kinematics of the robot.
        capsule: The capsule (see :class:`CapsuleLike`).
        ground_height: Height :math:`h` of the plane, in [m].

    Returns:
        ``(h_a, h_b)`` (2, 1) in [m].

    Raises:
        InvalidInputError: If the capsule is malformed.
    """
    return capsule_halfspace_clearances_sx(
        kin, capsule, (0.0, 0.0, 1.0), ground_height
    )


def capsule_ground_distance_sx(
    kin: SymbolicKinematics,
    capsule: CapsuleLike,
    ground_height: float = 0.0,
) -> ca.SX:
    r"""Height of the lowest point of a capsule above a ground plane.

    .. math::

        d = \min(a_{w,z}, b_{w,z}) - r - h

    Exact, with a kink where :math:`a_{w,z} = b_{w,z}`; prefer
    :func:`capsule_ground_clearances_sx` for NLP constraints.

    Args:
        kin: Symbolic kinematics of the robot.
        capsule: The capsule (see :class:`CapsuleLike`).
        ground_height: Height :math:`h` of the plane, in [m].

    Returns:
        The signed distance in [m] (negative below the plane).

    Raises:
        InvalidInputError: If the capsule is malformed.
    """
    clearances = capsule_ground_clearances_sx(kin, capsule, ground_height)
    return ca.fmin(clearances[0], clearances[1])


def _column(value: npt.ArrayLike | ca.SX, size: int) -> ca.SX | ca.DM:
    """A (size, 1) column: SX as given, numbers as DM."""
    if isinstance(value, ca.SX):
        return ca.reshape(value, size, 1)
    return ca.DM(np.asarray(value, dtype=float).reshape(size))


def capsule_halfspace_clearances_sx(
    kin: SymbolicKinematics,
    capsule: CapsuleLike,
    normal: npt.ArrayLike | ca.SX,
    offset: float | ca.SX,
) -> ca.SX:
    r"""Clearances of a capsule's two end spheres above a half-space.

    .. math::

        c_a = n^T a_w - r - h, \qquad c_b = n^T b_w - r - h

    The capsule is outside the solid :math:`n^T x \le h` (at distance
    :math:`\min(c_a, c_b)`, exactly) iff both are non-negative; two smooth
    rows avoid the kink of the minimum.

    Args:
        kin: Symbolic kinematics of the robot.
        capsule: The capsule (see :class:`CapsuleLike`).
        normal: Outward unit normal :math:`n` (3,) [-] (numbers or an
            NLP parameter).
        offset: :math:`h` [m].

    Returns:
        ``(c_a, c_b)`` (2, 1) [m].
    """
    a_w, b_w = capsule_segment_sx(kin, capsule)
    n = _column(normal, 3)
    shift = capsule.radius + offset
    return ca.vertcat(ca.dot(n, a_w) - shift, ca.dot(n, b_w) - shift)


def separating_plane_rows_sx(
    kin: SymbolicKinematics,
    capsule: CapsuleLike,
    points: npt.ArrayLike | ca.SX,
    point_radius: float | ca.SX,
    w: ca.SX,
    beta: ca.SX,
) -> ca.SX:
    r"""Rows (all >= margin-free 0) certifying a capsule off a convex set.

    A convex obstacle :math:`O = \mathrm{conv}(v_k) \oplus B(R)` (a box:
    its corners, :math:`R = 0`; a bar: its axis ends and radius) and a
    capsule of segment :math:`[a_w, b_w]` and radius :math:`r` are at
    least :math:`\delta` apart iff a plane :math:`w^T x = \beta` with
    :math:`\|w\| \le 1` separates them with

    .. math::

        w^T a_w - \beta - r \ge \delta, \quad w^T b_w - \beta - r \ge
        \delta, \quad \beta - w^T v_k - R \ge 0, \quad 1 - \|w\|^2 \ge 0

    (the plane's distance to each capsule end is :math:`(w^T a_w -
    \beta)/\|w\| \ge w^T a_w - \beta`). The rows are smooth (bilinear)
    in :math:`(q, w, \beta)`.

    Args:
        kin: Symbolic kinematics of the robot.
        capsule: The capsule.
        points: Obstacle generators :math:`v_k` (k, 3) [m] (numbers or
            an NLP parameter).
        point_radius: :math:`R` [m].
        w: Plane normal variable (3, 1).
        beta: Plane offset variable (1, 1) [m].

    Returns:
        ``(c_a, c_b, s_1..s_k, u)``: the two capsule clearances (compare
        with :math:`\delta`), then the obstacle side rows and the norm row
        (compare with 0).
    """
    a_w, b_w = capsule_segment_sx(kin, capsule)
    rows = [
        ca.dot(w, a_w) - beta - capsule.radius,
        ca.dot(w, b_w) - beta - capsule.radius,
    ]
    generators = (
        points
        if isinstance(points, ca.SX)
        else ca.DM(np.atleast_2d(np.asarray(points, dtype=float)))
    )
    for k in range(generators.shape[0]):
        rows.append(beta - ca.dot(w, generators[k, :].T) - point_radius)
    rows.append(1.0 - ca.sumsqr(w))
    return ca.vertcat(*rows)
