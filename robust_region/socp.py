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

Units: the problems are solved in the units of the stance
(:class:`~robust_region.equilibrium.StanceUnits`): every force is
:math:`f = W \\varphi` with :math:`W = m\\|g\\|` [N] (the weight), every
CoM coordinate :math:`z = z_0 + \\ell \\hat z` with :math:`z_0` the
contacts' centre and :math:`\\ell` their size [m], and moments are taken
about that centre (the scaled equations of
:mod:`robust_region.equilibrium`). The mass then drops out, every entry
is O(1), and a stance of any mass, size or distance to the origin gives
the same well-conditioned problem; clarabel otherwise reports
``InsufficientProgress`` on badly scaled stances. Results (CoMs, support
points, forces) are converted back to SI units by the problem objects.

Force limits: a limit :math:`F_{max} >` :data:`FORCE_LIMIT_RANGE`
:math:`W` bounds only forces that no equilibrium of interest needs, and
as solver data it ruins the conditioning (clarabel's tolerances are
relative to :math:`\\|b\\|`: on the paper's stance support points lose
accuracy from about :math:`10^{10} W` and fail from :math:`10^{11} W`,
and above :math:`10^{20}` its presolver drops the rows, after which it
refuses the cost updates). Such a limit is not
given to the solver: the problem is solved without it and every solution
is checked against it afterwards (:class:`DeferredRows`). This is exact:
a solution of the relaxed problem that meets the limit is a solution of
the limited one (the relaxation's optimum is an upper bound attained by a
feasible point), and one that does not is reported. So a huge limit
("1e30 = no limit") gives exactly the region without a limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from .contacts import MAX_COORDINATE, frames_from_normals
from .equilibrium import (
    StanceUnits,
    contact_matrix,
    gravity_matrix,
    gravity_wrench,
    normalized_contact_matrix,
    stance_units,
)
from .exceptions import InvalidInputError, ProblemTooLargeError
from .stance import Stance

#: Cone kinds, in clarabel's order of our rows.
ZERO, NONNEG, SOC = "zero", "nonneg", "soc"

#: Force limits above this multiple of the weight :math:`m\\|g\\|` are
#: checked on each solution instead of being constraints of the SOCP [-].
#: Limits up to about 1e8 W solve accurately (support points within
#: 1e-8 m of the unlimited ones on the paper's stance, the grasp and the
#: sphere stances of :mod:`robust_region.examples`); the range keeps two
#: orders of magnitude of margin. Squeezing stances pay for loose limits
#: in iterations (their internal forces grow towards the limit: about
#: +8 % iterations at 1e6 W, +20 % at 1e8 W on the grasp).
FORCE_LIMIT_RANGE = 1e6

#: Largest number of force variables :math:`3 n K` of one SOCP (n
#: contacts, K force sets) [-]. Measured with clarabel 0.11 on this
#: project's 2-core machine (random contacts with a CoM ball and a force
#: limit; medians of 5 support SOCPs): 1,000 contacts (3,000 variables)
#: take 0.04-0.07 s per SOCP, 5,000 (15,000) 0.3-0.4 s, 10,000 (30,000)
#: 0.7-0.9 s and 20,000 (60,000) 1.4-2.5 s, about linear in the size. The
#: static polygon needed 67 SOCPs (2.6 s) at 1,000 contacts and 105 (40 s)
#: at 5,000; the robust polyhedron of 1,000 contacts and a 4-vertex G
#: (12,000 variables) needed 507 SOCPs of 0.26 s (134 s). This limit keeps
#: one region within a few minutes.
MAX_FORCE_VARIABLES = 15_000

#: Accelerations :math:`g_k` longer than this multiple of the stance's
#: :math:`\\|g\\|` are out of the supported range [-].
MAX_ACCELERATION_RATIO = 1e6


class Triplets(NamedTuple):
    """A sparse block as COO triplets (scipy's constructors cost ~50 us).

    Attributes:
        rows: Row indices within the block.
        cols: Column indices within the block.
        vals: Values (zeros are dropped by :class:`_Rows`).
    """

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray


Block = tuple[int, "np.ndarray | Triplets"]


@dataclass(frozen=True)
class DeferredRows:
    """Rows :math:`A_d x \\le b_d` checked on solutions, not solved for.

    Holds the force limits above :data:`FORCE_LIMIT_RANGE` times the
    weight (see the module docstring).

    Attributes:
        A: Row matrix (CSR), in the problem's variables.
        b: Bounds [-] (units of the weight).
        force_limit: The stance's force limit :math:`F_{max}` [N].
        weight: The weight :math:`W` [N].
    """

    A: sp.csr_matrix
    b: np.ndarray
    force_limit: float
    weight: float

    def violation(self, x: np.ndarray) -> float:
        """Largest :math:`(A_d x - b_d)_j` (<= 0 when met) [-]."""
        return float(np.max(self.A @ x - self.b))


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
        deferred: Rows checked on every solution instead of being
            constraints (a force limit far above the weight), or None.
    """

    A: sp.csc_matrix
    b: np.ndarray
    q: np.ndarray
    cones: tuple[tuple[str, int], ...]
    n_vars: int
    deferred: DeferredRows | None = None


@dataclass(frozen=True)
class SupportProblem:
    """A support query over the CoM region, as a conic problem.

    The CoM is parametrized by :math:`c = c_{off} + L z` [m]; the first
    ``dimension`` coordinates of :math:`z` are the projected ones (3 for 3D
    regions, 2 for polygons), the others (the height along a prism's axis,
    when a CoM ball needs it) are projected out. The solver's variables
    are ``[zhat, phi_1, ..., phi_K, (xi)]`` in the units of the stance:
    :math:`z = z_0 + \\ell \\hat z` and :math:`f_k = W \\varphi_k`.

    Attributes:
        conic: The conic data; its ``q`` is zero (set by the direction).
        stance: The stance it was built from.
        accelerations: Gravito-inertial vectors :math:`g_k`, (K, 3) [m/s^2].
        com_offset: :math:`c_{off}`, shape (3,) [m].
        com_basis: :math:`L`, shape (3, nz) [-].
        force_scale: :math:`W` [N]; forces are ``force_scale * phi``.
        dimension: Number of projected coordinates (2 or 3).
        point_offset: :math:`z_0`, shape (nz,) [m].
        length_scale: :math:`\\ell` [m].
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
    point_offset: np.ndarray
    length_scale: float
    bounds_radius: float | None = None

    @property
    def n_com_vars(self) -> int:
        """Number of CoM variables :math:`z` (>= ``dimension``)."""
        return int(self.com_basis.shape[1])

    @property
    def n_force_sets(self) -> int:
        """Number K of force sets (one per acceleration)."""
        return 1 if self.bounds_radius is not None else len(self.accelerations)

    def point(self, x: np.ndarray) -> np.ndarray:
        """Projected coordinates :math:`z_{1..dim}` [m] of a solution ``x``."""
        dim = self.dimension
        return self.point_offset[:dim] + self.length_scale * x[:dim]

    def com(self, x: np.ndarray) -> np.ndarray:
        """CoM [m] of a solution vector ``x``."""
        nz = self.n_com_vars
        z = self.point_offset + self.length_scale * x[:nz]
        return self.com_offset + self.com_basis @ z

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Contact forces [N] of ``x``, shape (K, n, 3)."""
        n = len(self.stance.contacts)
        start = self.n_com_vars
        phi = x[start : start + 3 * n * self.n_force_sets]
        return self.force_scale * phi.reshape(self.n_force_sets, n, 3)

    def cost(self, direction: npt.ArrayLike) -> np.ndarray:
        """Cost vector :math:`q = -[d; 0]` maximizing :math:`d^T z`.

        :math:`d^T z = d^T z_0 + \\ell d^T \\hat z` with :math:`\\ell > 0`:
        maximizing :math:`d^T \\hat z` is the same problem.
        """
        d = np.asarray(direction, dtype=float)
        q = np.zeros(self.conic.n_vars)
        q[: self.dimension] = -d
        return q


def _triplets(
    matrix: np.ndarray | Triplets,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and value arrays of the non-zero entries of ``matrix``."""
    if isinstance(matrix, Triplets):
        keep = matrix.vals != 0
        return matrix.rows[keep], matrix.cols[keep], matrix.vals[keep]
    dense = np.asarray(matrix)
    r, c = np.nonzero(dense)
    return r, c, dense[r, c]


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
        # Rows checked on solutions instead of solved for, with the
        # (force limit [N], weight [N]) they come from.
        self.deferred: _Rows | None = None
        self.deferred_limit = (0.0, 1.0)

    def add(
        self,
        kind: str,
        blocks: list[Block],
        rhs: np.ndarray,
        *,
        cone_dim: int | None = None,
    ) -> None:
        """Add rows ``sum_j M_j x[start_j:...] + s = rhs`` in cone ``kind``.

        Args:
            kind: Cone kind.
            blocks: ``(column start, dense matrix or Triplets)`` pairs.
            rhs: Right-hand side of these rows.
            cone_dim: For ``kind == SOC``, split the rows into cones of
                this dimension (default: one cone of all the rows).
        """
        height = rhs.shape[0]
        for start, matrix in blocks:
            r, c, v = _triplets(matrix)
            self.rows.append(r + self.count)
            self.cols.append(c + start)
            self.vals.append(v)
        self.b.append(rhs)
        if kind == SOC:
            dim = height if cone_dim is None else cone_dim
            self.cones.extend([(SOC, dim)] * (height // dim))
        elif self.cones and self.cones[-1][0] == kind:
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
        slack: tuple[int, float, float] | None = None,
    ) -> None:
        """Rows :math:`|\\varphi_{k,ij}| \\le F_{max} / W` for each set k.

        Limits above :data:`FORCE_LIMIT_RANGE` :math:`W` go to the
        deferred rows (checked on solutions, see the module docstring).

        Args:
            stance: The stance (its ``force_limit`` must be set).
            start: Column of the first force variable.
            K: Number of force sets, stored one after the other.
            slack: ``(column, a, c)`` to tighten every bound by
                :math:`c + a\\, x_{column}` (bounds formulation).
        """
        assert stance.force_limit is not None
        size = 3 * len(stance.contacts)
        limit = stance.force_limit / stance.weight
        target = self
        if not limit <= FORCE_LIMIT_RANGE:  # also catches limit = inf
            if self.deferred is None:
                self.deferred = _Rows(self.n_vars)
            self.deferred_limit = (stance.force_limit, stance.weight)
            target = self.deferred
        index = np.arange(size)
        both = Triplets(
            rows=np.arange(2 * size),
            cols=np.concatenate([index, index]),
            vals=np.concatenate([np.ones(size), -np.ones(size)]),
        )
        extra: list[Block] = []
        rhs = np.full(2 * size, limit)
        if slack is not None:
            extra = [(slack[0], np.full((2 * size, 1), slack[1]))]
            rhs = rhs - slack[2]
        for k in range(K):
            target.add(NONNEG, [(start + size * k, both), *extra], rhs)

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

        All :math:`nK` 3D cones are written at once (one sparse block).

        Args:
            stance: The stance.
            start: Column of the first force variable.
            K: Number of force sets.
            slack: ``(column, c)``: subtract :math:`c_i x_{column}` from
                the cone's axis for contact i (one value per contact).
            offsets: :math:`e_i` per contact (default 0).
        """
        n = len(stance.contacts)
        cones = np.tile(-_friction_block(stance), (K, 1, 1))  # (nK, 3, 3)
        base = 3 * np.arange(n * K)
        rows = np.broadcast_to(
            base[:, None, None] + np.arange(3)[None, :, None], cones.shape
        )
        cols = np.broadcast_to(
            base[:, None, None] + np.arange(3)[None, None, :], cones.shape
        )
        block = Triplets(rows.ravel(), cols.ravel(), cones.ravel())
        blocks: list[Block] = [(start, block)]
        if slack is not None:
            column = np.zeros((3 * n * K, 1))
            column[base, 0] = np.tile(slack[1], K)
            blocks.append((slack[0], column))
        rhs = np.zeros(3 * n * K)
        if offsets is not None:
            rhs[base] = -np.tile(offsets, K)
        self.add(SOC, blocks, rhs, cone_dim=3)

    def _matrix(self, fmt: str) -> sp.spmatrix:
        shape = (self.count, self.n_vars)
        if not self.vals:
            return (
                sp.csc_matrix(shape) if fmt == "csc" else sp.csr_matrix(shape)
            )
        coo = sp.coo_matrix(
            (
                np.concatenate(self.vals),
                (np.concatenate(self.rows), np.concatenate(self.cols)),
            ),
            shape=shape,
        )
        return coo.tocsc() if fmt == "csc" else coo.tocsr()

    def build(self, q: np.ndarray) -> ConicProblem:
        """The conic problem of the rows added so far, with cost ``q``."""
        deferred = None
        if self.deferred is not None:
            deferred = DeferredRows(
                A=self.deferred._matrix("csr"),
                b=np.concatenate(self.deferred.b),
                force_limit=self.deferred_limit[0],
                weight=self.deferred_limit[1],
            )
        return ConicProblem(
            A=self._matrix("csc"),
            b=np.concatenate(self.b),
            q=q,
            cones=tuple(self.cones),
            n_vars=self.n_vars,
            deferred=deferred,
        )


def check_size(stance: Stance, n_sets: int) -> None:
    """Refuse SOCPs above :data:`MAX_FORCE_VARIABLES` force variables.

    Args:
        stance: The stance (n contacts).
        n_sets: Number K of force sets (accelerations).

    Raises:
        ProblemTooLargeError: :math:`3 n K >` ``MAX_FORCE_VARIABLES``.
    """
    n = len(stance.contacts)
    size = 3 * n * n_sets
    if size > MAX_FORCE_VARIABLES:
        raise ProblemTooLargeError(
            "contacts",
            size,
            MAX_FORCE_VARIABLES,
            f"{n} contacts x {n_sets} accelerations need {size} force "
            f"variables per SOCP, more than the supported "
            f"{MAX_FORCE_VARIABLES}; keep only the corners of each contact "
            "surface (the convex hull of a contact area gives the same "
            "region) or use fewer accelerations",
        )


def _check_accelerations(
    accelerations: npt.ArrayLike, units: StanceUnits
) -> np.ndarray:
    """Validate (K, 3) accelerations [m/s^2] and check their scale."""
    gs = np.atleast_2d(np.asarray(accelerations, dtype=float))
    if gs.ndim != 2 or gs.shape[1] != 3 or gs.shape[0] == 0:
        raise InvalidInputError(
            "accelerations", accelerations, "expected shape (K, 3)"
        )
    if not np.all(np.isfinite(gs)):
        raise InvalidInputError("accelerations", gs, "non-finite entries")
    with np.errstate(over="ignore"):
        ratio = float(np.max(np.linalg.norm(gs, axis=1))) / units.acceleration
    if not ratio <= MAX_ACCELERATION_RATIO:
        raise InvalidInputError(
            "accelerations",
            gs,
            f"|g_k| must be at most {MAX_ACCELERATION_RATIO:g} times the "
            f"stance's gravity |g| = {units.acceleration:g} m/s^2",
        )
    return gs


def _scaled_gravity(
    units: StanceUnits, g: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The scaled :math:`\\hat A_2(\\hat g)` and :math:`\\hat T(\\hat g)`.

    With :math:`\\hat g = g / \\|g_s\\|`, :math:`g_s` the stance's gravity.

    Args:
        units: The stance's units (:math:`|g|` is its gravity's norm).
        g: Acceleration [m/s^2], shape (3,).
    """
    g_hat = np.asarray(g, dtype=float) / units.acceleration
    return gravity_matrix(1.0, g_hat), gravity_wrench(1.0, g_hat)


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
    if not np.isfinite(height) or abs(height) > MAX_COORDINATE:
        raise InvalidInputError(
            "height",
            height,
            f"must be finite and within +-{MAX_COORDINATE:g} m",
        )
    return np.array([0.0, 0.0, float(height)]), np.eye(3)[:, :2], 2


def _friction_block(stance: Stance) -> np.ndarray:
    """Rows mapping a contact force to its cone vector ``(mu n.f, T^T f)``.

    Returns:
        Shape (n, 3, 3): for contact i the rows :math:`\\mu_i n_i^T`,
        :math:`t_{1,i}^T`, :math:`t_{2,i}^T` (the tangents of
        :meth:`~robust_region.contacts.Contact.tangent_basis`).
    """
    normals = stance.normals
    out = np.empty((len(normals), 3, 3))
    out[:, 0] = stance.frictions[:, None] * normals
    out[:, 1:] = frames_from_normals(normals)[:, :, :2].transpose(0, 2, 1)
    return out


def _bounds_constants(
    stance: Stance, bounds_radius: float
) -> tuple[float, np.ndarray]:
    """Constants of the bounds formulation (eq. 18), world frame, SI.

    Returns:
        ``(a, kappa)``: the force-limit tightening
        :math:`a = \\sigma(A_1^\\dagger) m r / W` and the cone offsets
        :math:`\\kappa_i = (m r / W)(\\sigma(B A_1^\\dagger) + \\mu_i
        \\sigma(A_1^\\dagger))`, both per unit of :math:`1 + \\xi` with
        :math:`\\xi \\ge \\|c\\|` [m] (units of the weight).
    """
    A1_pinv = np.linalg.pinv(contact_matrix(stance))  # (3n, 6)
    n = len(stance.contacts)
    blocks = A1_pinv.reshape(n, 3, 6)
    normals = stance.normals
    # (I - n n^T) P_i for each contact block P_i, without the dense B.
    projected = blocks - np.einsum("ia,ib,ibk->iak", normals, normals, blocks)
    sigma_a = float(np.linalg.norm(A1_pinv, 2))
    sigma_ba = float(np.linalg.norm(projected.reshape(3 * n, 6), 2))
    weight_r = bounds_radius / float(np.linalg.norm(stance.gravity))
    return sigma_a * weight_r, weight_r * (
        sigma_ba + stance.frictions * sigma_a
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
    sum), and the ball to the CoM itself. The equalities are solved in
    the scaled form of :mod:`robust_region.equilibrium` (same solutions).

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
    respect it too. As in the paper, :math:`A_1`, :math:`\\xi` and
    :math:`\\|c\\|` are those of the world frame in metres (the bound
    depends on the frame); only the variables are scaled
    (:math:`\\xi = \\ell \\hat \\xi`).

    Args:
        stance: Contacts, mass, gravity and safeguards.
        accelerations: Gravito-inertial vectors :math:`g_k`, shape (K, 3)
            [m/s^2]. Defaults to the stance's gravity (static
            equilibrium). Ignored by the bounds formulation, which uses
            the stance's gravity as the ball's centre.
        height: Fix the CoM height :math:`c_z = h` [m] and project on
            :math:`(c_x, c_y)` (eq. 35-36).
        prism_axis: Project obliquely along the axis
            :math:`\\rho = (\\rho_x, \\rho_y, 1)` onto the plane
            :math:`c_z = 0` (the prism base of eq. 28). With a CoM ball, the
            base is that of the ball's part of the prism, which keeps it
            bounded and leaves the intersection with the ball unchanged.
        bounds_radius: Radius :math:`r` [m/s^2] of the ball G for the
            bounds formulation.

    Returns:
        The support problem, with a zero cost vector.

    Raises:
        InvalidInputError: Malformed accelerations, height or radius.
        ProblemTooLargeError: More than :data:`MAX_FORCE_VARIABLES`
            force variables.
    """
    units = stance_units(stance)
    if accelerations is None or bounds_radius is not None:
        gs = stance.gravity[None, :].copy()
    else:
        gs = _check_accelerations(accelerations, units)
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
    check_size(stance, K)
    ell = units.length
    # z = z0 + ell zhat with L z0 the closest CoM to the contacts' centre;
    # the scaled CoM (c - p) / ell = o + L zhat.
    z0 = np.linalg.lstsq(basis, units.origin - offset, rcond=None)[0]
    o = units.to_length(offset + basis @ z0)
    use_xi = bounds_radius is not None
    n_vars = dim + 3 * n * K + (1 if use_xi else 0)
    xi = n_vars - 1
    rows = _Rows(n_vars)
    A1 = normalized_contact_matrix(stance, units)

    # Equalities A1 phi_k + A2(g_k) L zhat = T(g_k) - A2(g_k) o (scaled).
    for k, g in enumerate(gs):
        A2, T = _scaled_gravity(units, g)
        rows.add(
            ZERO,
            [(dim + 3 * n * k, A1), (0, A2 @ basis)],
            T - A2 @ o,
        )

    if use_xi:
        assert bounds_radius is not None
        limit_slope, kappa = _bounds_constants(stance, bounds_radius)
        # Tightenings c (1 + xi) with xi = ell xihat [m].
        if stance.force_limit is not None:
            rows.add_force_limits(
                stance,
                dim,
                K,
                slack=(xi, limit_slope * ell, limit_slope),
            )
        # s0 = mu n.phi - kappa (1 + ell xihat) >= ||T^T phi||
        rows.add_friction_cones(
            stance, dim, K, slack=(xi, kappa * ell), offsets=kappa
        )
        # ||c|| <= ell xihat with c = p + ell (o + L zhat): the bound of
        # eq. (8) is about the world origin.
        block_z = np.vstack([np.zeros((1, dim)), -basis])
        block_xi = np.zeros((4, 1))
        block_xi[0, 0] = -1.0
        rows.add(
            SOC,
            [(0, block_z), (xi, block_xi)],
            np.concatenate([[0.0], units.origin / ell + o]),
        )
    else:
        if stance.force_limit is not None:
            rows.add_force_limits(stance, dim, K)
        rows.add_friction_cones(stance, dim, K)

    if stance.com_ball is not None:
        ball = stance.com_ball
        rows.add(
            SOC,
            [(0, np.vstack([np.zeros((1, dim)), -basis]))],
            np.concatenate(
                [[ball.radius / ell], o - units.to_length(ball.center)]
            ),
        )

    return SupportProblem(
        conic=rows.build(np.zeros(n_vars)),
        stance=stance,
        accelerations=gs,
        com_offset=offset,
        com_basis=basis,
        force_scale=units.weight,
        dimension=n_projected,
        point_offset=z0,
        length_scale=ell,
        bounds_radius=bounds_radius,
    )


@dataclass(frozen=True)
class FeasibilityProblem:
    """Robust equilibrium at a fixed CoM as a conic problem.

    Maximize the friction slack :math:`t \\le 1` such that for every
    :math:`g_k` a force set exists with
    :math:`\\|B_i f_{k,i}\\| + W t \\le u_i^T f_{k,i}`, the equalities and
    the force limits. The CoM is robust iff :math:`t^* \\ge 0`. Variables
    are ``[phi_1, ..., phi_K, t]`` (forces in units of the weight
    :math:`W`; the equalities in the scaled form of
    :mod:`robust_region.equilibrium`, whose right-hand side is affine in
    the CoM).

    Attributes:
        conic: The conic data (cost = -t).
        stance: The stance.
        accelerations: (K, 3) [m/s^2].
        com: The fixed CoM [m].
        force_scale: :math:`W` [N].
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


def check_com(com: npt.ArrayLike, field: str = "com") -> np.ndarray:
    """Validate a CoM position [m] within :data:`MAX_COORDINATE`.

    Raises:
        InvalidInputError: Wrong shape, non-finite, or out of range.
    """
    from ._validation import as_point

    return np.array(as_point(field, com, MAX_COORDINATE))


def build_feasibility_problem(
    stance: Stance,
    com: npt.ArrayLike,
    accelerations: npt.ArrayLike | None = None,
) -> FeasibilityProblem:
    """Build the fixed-CoM robust equilibrium problem (eq. 33 over G).

    Args:
        stance: Contacts, mass and force limit. The CoM ball is not a
            constraint here (the CoM is fixed): callers check it directly.
        com: The CoM position [m], shape (3,), within
            :data:`~robust_region.contacts.MAX_COORDINATE`.
        accelerations: (K, 3) gravito-inertial vectors [m/s^2]; defaults to
            the stance's gravity.

    Returns:
        The feasibility problem.

    Raises:
        InvalidInputError: Malformed CoM or accelerations.
        ProblemTooLargeError: More than :data:`MAX_FORCE_VARIABLES`
            force variables.
    """
    c = check_com(com)
    units = stance_units(stance)
    gs = (
        stance.gravity[None, :].copy()
        if accelerations is None
        else _check_accelerations(accelerations, units)
    )
    n = len(stance.contacts)
    K = gs.shape[0]
    check_size(stance, K)
    n_vars = 3 * n * K + 1
    t = n_vars - 1
    rows = _Rows(n_vars)
    A1 = normalized_contact_matrix(stance, units)
    zeta = units.to_length(c)
    for k, g in enumerate(gs):
        A2, T = _scaled_gravity(units, g)
        rows.add(ZERO, [(3 * n * k, A1)], T - A2 @ zeta)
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
        force_scale=units.weight,
    )
