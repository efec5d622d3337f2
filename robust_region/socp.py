"""Second-order cone programs of the equilibrium, built for clarabel.

Two families of problems are built here, kept apart from their solution
(:mod:`robust_region.solver`):

* **support problems** (eq. 1, 18, 19, 28, 35): maximize :math:`d^T z` over
  the CoM coordinates :math:`z` such that forces exist for every
  acceleration :math:`g_k`; only the cost vector changes between search
  directions, so one problem serves a whole recursive projection;
* **feasibility problems** at a fixed CoM (eq. 33 stacked over G): maximize
  a friction slack :math:`t` (see :func:`build_feasibility_problem`).

Conic form (clarabel's): minimize :math:`q^T x` subject to
:math:`A x + s = b`, :math:`s \\in \\mathcal{K}`, with the cones in this
order: zero cone (equalities), non-negative cone (force limits), then one
3D second-order cone per contact and force set, and one 4D cone for the
CoM ball.

Scaling: every force is written :math:`f = s_f \\varphi` with
:math:`s_f = m\\|g\\|` [N] (the weight), so that the variables are O(1)
next to CoM coordinates in metres; clarabel otherwise reports
``InsufficientProgress`` on badly scaled stances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .equilibrium import contact_matrix, gravity_matrix, gravity_wrench
from .exceptions import InvalidInputError
from .stance import Stance

#: Cone kinds, in clarabel's order of our rows.
ZERO, NONNEG, SOC = "zero", "nonneg", "soc"


@dataclass(frozen=True)
class ConicProblem:
    """Data of :math:`\\min q^T x` s.t. :math:`A x + s = b, s \\in K`.

    Attributes:
        A: Constraint matrix (CSC).
        b: Right-hand side.
        q: Default cost vector (a support query replaces it).
        cones: Sequence of ``(kind, dim)`` with kind in
            ``{"zero", "nonneg", "soc"}``, matching the rows of ``A``.
        n_vars: Number of variables.
    """

    A: sp.csc_matrix
    b: np.ndarray
    q: np.ndarray
    cones: tuple[tuple[str, int], ...]
    n_vars: int


@dataclass(frozen=True)
class SupportProblem:
    """A support query over the CoM region, as a conic problem.

    The CoM is parametrized by :math:`c = c_{off} + L z`; the first
    ``dimension`` coordinates of :math:`z` are the projected ones (3 for 3D
    regions, 2 for polygons), the others (the height along a prism's axis,
    when a CoM ball needs it) are projected out. Variables are ordered
    ``[z, phi_1, ..., phi_K, (xi)]``.

    Attributes:
        conic: The conic data; its ``q`` is zero (set by the direction).
        stance: The stance it was built from.
        accelerations: Gravito-inertial vectors :math:`g_k`, (K, 3) [m/s^2].
        com_offset: :math:`c_{off}`, shape (3,) [m].
        com_basis: :math:`L`, shape (3, nz) [-].
        dimension: Number of projected coordinates (2 or 3).
        force_scale: :math:`s_f` [N]; forces are ``force_scale * phi``.
        bounds_radius: Radius of the ball G of the bounds formulation
            (eq. 18) [m/s^2], or None for the stacked formulation (eq. 19).
    """

    conic: ConicProblem
    stance: Stance
    accelerations: np.ndarray
    com_offset: np.ndarray
    com_basis: np.ndarray
    force_scale: float
    dimension: int
    bounds_radius: float | None = None

    @property
    def n_com_vars(self) -> int:
        """Number of CoM variables :math:`z` (>= ``dimension``)."""
        return int(self.com_basis.shape[1])

    @property
    def n_force_sets(self) -> int:
        """Number K of force sets (one per acceleration)."""
        return 1 if self.bounds_radius is not None else len(self.accelerations)

    def com(self, x: np.ndarray) -> np.ndarray:
        """CoM [m] of a solution vector ``x``."""
        return self.com_offset + self.com_basis @ x[: self.n_com_vars]

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Contact forces [N] of ``x``, shape (K, n, 3)."""
        n = len(self.stance.contacts)
        start = self.n_com_vars
        phi = x[start : start + 3 * n * self.n_force_sets]
        return self.force_scale * phi.reshape(self.n_force_sets, n, 3)

    def cost(self, direction: npt.ArrayLike) -> np.ndarray:
        """Cost vector :math:`q = -[d; 0]` maximizing :math:`d^T z`."""
        d = np.asarray(direction, dtype=float)
        q = np.zeros(self.conic.n_vars)
        q[: self.dimension] = -d
        return q


class _Rows:
    """Accumulates conic rows block by block (COO triplets)."""

    def __init__(self, n_vars: int) -> None:
        self.n_vars = n_vars
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        self.cones: list[tuple[str, int]] = []
        self.count = 0

    def add(
        self,
        kind: str,
        blocks: list[tuple[int, np.ndarray]],
        rhs: np.ndarray,
    ) -> None:
        """Add rows ``sum_j M_j x[start_j:...] + s = rhs`` in cone ``kind``.

        Args:
            kind: Cone kind.
            blocks: ``(column start, dense matrix)`` pairs.
            rhs: Right-hand side of these rows.
        """
        height = rhs.shape[0]
        for start, matrix in blocks:
            r, c = np.nonzero(matrix)
            self.rows.append(r + self.count)
            self.cols.append(c + start)
            self.vals.append(matrix[r, c])
        self.b.append(rhs)
        if self.cones and self.cones[-1][0] == kind and kind != SOC:
            self.cones[-1] = (kind, self.cones[-1][1] + height)
        else:
            self.cones.append((kind, height))
        self.count += height

    def add_force_limits(
        self,
        stance: Stance,
        start: int,
        K: int,
        *,
        slack: tuple[int, float] | None = None,
    ) -> None:
        """Rows :math:`|\\varphi_{k,ij}| \\le F_{max} / s_f` for each set k.

        Args:
            stance: The stance (its ``force_limit`` must be set).
            start: Column of the first force variable.
            K: Number of force sets, stored one after the other.
            slack: ``(column, c)`` to tighten every bound by
                :math:`c (1 + x_{column})` (bounds formulation).
        """
        assert stance.force_limit is not None
        size = 3 * len(stance.contacts)
        limit = stance.force_limit / stance.weight
        eye = np.eye(size)
        for k in range(K):
            col = start + size * k
            rhs = np.full(size, limit)
            extra = []
            if slack is not None:
                extra = [(slack[0], np.full((size, 1), slack[1]))]
                rhs = rhs - slack[1]
            self.add(NONNEG, [(col, eye), *extra], rhs)
            self.add(NONNEG, [(col, -eye), *extra], rhs)

    def add_friction_cones(
        self,
        stance: Stance,
        start: int,
        K: int,
        *,
        slack: tuple[int, np.ndarray] | None = None,
        offsets: np.ndarray | None = None,
    ) -> None:
        """Cones :math:`\\|T_i^T \\varphi\\| \\le \\mu_i n_i^T \\varphi - e_i`.

        Args:
            stance: The stance.
            start: Column of the first force variable.
            K: Number of force sets.
            slack: ``(column, c)``: subtract :math:`c_i x_{column}` from
                the cone's axis for contact i (one value per contact).
            offsets: :math:`e_i` per contact (default 0).
        """
        n = len(stance.contacts)
        cone_rows = _friction_block(stance)
        for k in range(K):
            for i in range(n):
                blocks = [(start + 3 * n * k + 3 * i, -cone_rows[i])]
                if slack is not None:
                    column = np.zeros((3, 1))
                    column[0, 0] = slack[1][i]
                    blocks.append((slack[0], column))
                rhs = np.zeros(3)
                if offsets is not None:
                    rhs[0] = -offsets[i]
                self.add(SOC, blocks, rhs)

    def build(self, q: np.ndarray) -> ConicProblem:
        A = sp.csc_matrix(
            (
                np.concatenate(self.vals),
                (np.concatenate(self.rows), np.concatenate(self.cols)),
            ),
            shape=(self.count, self.n_vars),
        )
        return ConicProblem(
            A=A,
            b=np.concatenate(self.b),
            q=q,
            cones=tuple(self.cones),
            n_vars=self.n_vars,
        )


def _check_accelerations(accelerations: npt.ArrayLike) -> np.ndarray:
    gs = np.atleast_2d(np.asarray(accelerations, dtype=float))
    if gs.ndim != 2 or gs.shape[1] != 3 or gs.shape[0] == 0:
        raise InvalidInputError(
            "accelerations", accelerations, "expected shape (K, 3)"
        )
    if not np.all(np.isfinite(gs)):
        raise InvalidInputError("accelerations", gs, "non-finite entries")
    return gs


def _com_parametrization(
    height: float | None, axis: np.ndarray | None, with_ball: bool
) -> tuple[np.ndarray, np.ndarray, int]:
    """CoM map ``c = offset + basis z`` and the number of projected dims."""
    if axis is not None:
        # c = (x + rho_x h, y + rho_y h, h): (x, y) is the oblique
        # projection along rho onto c_z = 0 (eq. 34). The height h only
        # matters through the CoM ball: without one it would be a free
        # variable appearing nowhere, which interior-point solvers dislike.
        basis = np.zeros((3, 3 if with_ball else 2))
        basis[:2, :2] = np.eye(2)
        if with_ball:
            basis[:, 2] = [axis[0], axis[1], 1.0]
        return np.zeros(3), basis, 2
    if height is None:
        return np.zeros(3), np.eye(3), 3
    if not np.isfinite(height):
        raise InvalidInputError("height", height, "must be finite")
    return np.array([0.0, 0.0, float(height)]), np.eye(3)[:, :2], 2


def _friction_block(stance: Stance) -> np.ndarray:
    """Rows mapping a contact force to its cone vector ``(mu n.f, T^T f)``."""
    return np.stack(
        [
            np.vstack([c.friction * c.normal, c.tangent_basis().T])
            for c in stance.contacts
        ]
    )


def build_support_problem(
    stance: Stance,
    accelerations: npt.ArrayLike | None = None,
    *,
    height: float | None = None,
    prism_axis: npt.ArrayLike | None = None,
    bounds_radius: float | None = None,
) -> SupportProblem:
    """Build the support SOCP of the (robust) equilibrium region.

    Without ``bounds_radius`` this is the stacked problem (19): for every
    :math:`g_k`, a force set :math:`f_k` with

    .. math::

        A_1 f_k + A_2(g_k) c = T(g_k),\\quad
        \\|B_i f_{k,i}\\| \\le u_i^T f_{k,i},\\quad
        |f_{k,ij}| \\le F_{max},

    and :math:`\\|c - c_0\\| \\le R` when the stance has a CoM ball. The
    force limit applies to **each** force set separately (not to their
    sum), and the ball to the CoM itself.

    With ``bounds_radius`` :math:`r` this is the conservative bounds
    formulation (eq. 8 written as eq. 18): one force set at the stance's
    gravity with the slack :math:`\\xi \\ge \\|c\\|` and

    .. math::

        \\|B_i f_i\\| \\le u_i^T f_i - \\kappa_i (1 + \\xi),\\quad
        \\kappa_i = r m (\\sigma(B A_1^\\dagger)
        + \\mu_i \\sigma(A_1^\\dagger)),

    a per-contact version of eq. (8) that the proof of appendix B supports
    equally (each :math:`\\|B_i x_i\\| \\le \\|B x\\|`). The force limit is
    tightened by the largest change of any force component,
    :math:`|f_{ij}| \\le F_{max} - \\sigma(A_1^\\dagger) m r (1 + \\xi)`, so
    that the perturbed forces :math:`f + A_1^\\dagger \\Delta` of Lemma 4
    respect it too.

    Args:
        stance: Contacts, mass, gravity and safeguards.
        accelerations: Gravito-inertial vectors :math:`g_k`, shape (K, 3)
            [m/s^2]. Defaults to the stance's gravity (static
            equilibrium). Ignored by the bounds formulation, which uses
            the stance's gravity as the ball's centre.
        height: Fix the CoM height :math:`c_z = h` [m] and project on
            :math:`(c_x, c_y)` (eq. 35-36).
        prism_axis: Project obliquely along the axis
            :math:`\rho = (\rho_x, \rho_y, 1)` onto the plane
            :math:`c_z = 0` (the prism base of eq. 28). With a CoM ball, the
            base is that of the ball's part of the prism, which keeps it
            bounded and leaves the intersection with the ball unchanged.
        bounds_radius: Radius :math:`r` [m/s^2] of the ball G for the
            bounds formulation.

    Returns:
        The support problem, with a zero cost vector.

    Raises:
        InvalidInputError: Malformed accelerations, height or radius.
    """
    if accelerations is None or bounds_radius is not None:
        gs = stance.gravity[None, :].copy()
    else:
        gs = _check_accelerations(accelerations)
    if bounds_radius is not None and (
        not np.isfinite(bounds_radius) or bounds_radius < 0
    ):
        raise InvalidInputError(
            "bounds_radius", bounds_radius, "must be finite and >= 0"
        )
    axis = None
    if prism_axis is not None:
        axis = np.asarray(prism_axis, dtype=float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)):
            raise InvalidInputError("prism_axis", prism_axis, "bad axis")
    offset, basis, n_projected = _com_parametrization(
        height, axis, stance.com_ball is not None
    )
    dim = basis.shape[1]
    n = len(stance.contacts)
    K = gs.shape[0]
    scale = stance.weight
    use_xi = bounds_radius is not None
    n_vars = dim + 3 * n * K + (1 if use_xi else 0)
    xi = n_vars - 1
    rows = _Rows(n_vars)
    A1 = contact_matrix(stance)

    # Equalities A1 phi_k + A2(g_k) L z / s = (T(g_k) - A2(g_k) c_off) / s.
    for k, g in enumerate(gs):
        A2 = gravity_matrix(stance.mass, g)
        rows.add(
            ZERO,
            [(dim + 3 * n * k, A1), (0, A2 @ basis / scale)],
            (gravity_wrench(stance.mass, g) - A2 @ offset) / scale,
        )

    if use_xi:
        assert bounds_radius is not None
        A1_pinv = np.linalg.pinv(A1)
        B = np.zeros((3 * n, 3 * n))
        for i, c in enumerate(stance.contacts):
            B[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = np.eye(3) - np.outer(
                c.normal, c.normal
            )
        sigma_a = float(np.linalg.norm(A1_pinv, 2))
        sigma_ba = float(np.linalg.norm(B @ A1_pinv, 2))
        weight_r = stance.mass * bounds_radius / scale  # m r / s [s^-0]
    if stance.force_limit is not None:
        rows.add_force_limits(
            stance,
            dim,
            K,
            slack=(xi, sigma_a * weight_r) if use_xi else None,
        )
    if use_xi:
        # s0 = mu n.phi - kappa (1 + xi) >= ||T^T phi||
        kappa = weight_r * (sigma_ba + stance.frictions * sigma_a)
        rows.add_friction_cones(
            stance, dim, K, slack=(xi, kappa), offsets=kappa
        )
    else:
        rows.add_friction_cones(stance, dim, K)

    if use_xi:
        # ||c|| <= xi with c = c_off + L z.
        block_z = np.vstack([np.zeros((1, dim)), -basis])
        block_xi = np.zeros((4, 1))
        block_xi[0, 0] = -1.0
        rows.add(
            SOC,
            [(0, block_z), (xi, block_xi)],
            np.concatenate([[0.0], offset]),
        )

    if stance.com_ball is not None:
        ball = stance.com_ball
        rows.add(
            SOC,
            [(0, np.vstack([np.zeros((1, dim)), -basis]))],
            np.concatenate([[ball.radius], offset - ball.center]),
        )

    return SupportProblem(
        conic=rows.build(np.zeros(n_vars)),
        stance=stance,
        accelerations=gs,
        com_offset=offset,
        com_basis=basis,
        force_scale=scale,
        dimension=n_projected,
        bounds_radius=bounds_radius,
    )


@dataclass(frozen=True)
class FeasibilityProblem:
    """Robust equilibrium at a fixed CoM as a conic problem.

    Maximize the friction slack :math:`t \\le 1` such that for every
    :math:`g_k` a force set exists with
    :math:`\\|B_i f_{k,i}\\| + s_f t \\le u_i^T f_{k,i}`, the equalities and
    the force limits. The CoM is robust iff :math:`t^* \\ge 0`. Variables
    are ``[phi_1, ..., phi_K, t]``.

    Attributes:
        conic: The conic data (cost = -t).
        stance: The stance.
        accelerations: (K, 3) [m/s^2].
        com: The fixed CoM [m].
        force_scale: :math:`s_f` [N].
    """

    conic: ConicProblem
    stance: Stance
    accelerations: np.ndarray
    com: np.ndarray
    force_scale: float

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Contact forces [N] of ``x``, shape (K, n, 3)."""
        n = len(self.stance.contacts)
        K = len(self.accelerations)
        return self.force_scale * x[: 3 * n * K].reshape(K, n, 3)


def build_feasibility_problem(
    stance: Stance,
    com: npt.ArrayLike,
    accelerations: npt.ArrayLike | None = None,
) -> FeasibilityProblem:
    """Build the fixed-CoM robust equilibrium problem (eq. 33 over G).

    Args:
        stance: Contacts, mass and force limit. The CoM ball is not a
            constraint here (the CoM is fixed): callers check it directly.
        com: The CoM position [m], shape (3,).
        accelerations: (K, 3) gravito-inertial vectors [m/s^2]; defaults to
            the stance's gravity.

    Returns:
        The feasibility problem.
    """
    from ._validation import as_vector

    c = np.array(as_vector("com", com, 3))
    gs = (
        stance.gravity[None, :].copy()
        if accelerations is None
        else _check_accelerations(accelerations)
    )
    n = len(stance.contacts)
    K = gs.shape[0]
    scale = stance.weight
    n_vars = 3 * n * K + 1
    t = n_vars - 1
    rows = _Rows(n_vars)
    A1 = contact_matrix(stance)
    for k, g in enumerate(gs):
        A2 = gravity_matrix(stance.mass, g)
        rows.add(
            ZERO,
            [(3 * n * k, A1)],
            (gravity_wrench(stance.mass, g) - A2 @ c) / scale,
        )
    rows.add(NONNEG, [(t, np.ones((1, 1)))], np.ones(1))
    if stance.force_limit is not None:
        rows.add_force_limits(stance, 0, K)
    rows.add_friction_cones(stance, 0, K, slack=(t, np.ones(n)))
    q = np.zeros(n_vars)
    q[t] = -1.0
    return FeasibilityProblem(
        conic=rows.build(q),
        stance=stance,
        accelerations=gs,
        com=c,
        force_scale=scale,
    )
