r"""Certificates of support SOCP solutions, checked for a given stance.

A support query of a robust region (the stacked SOCP 19 of
:mod:`robust_region.socp`) returns a primal-dual pair :math:`(x, z)`:
the extremal CoM with its contact forces, and the multipliers that prove
its optimality. Such a pair, found for one stance, can be checked for
another one with the same structure (the same number of contacts and
accelerations, the same safeguards), without solving anything:
:func:`certify` tells whether the forces still certify the CoM (inner
certificate) and turns the multipliers into an upper bound of the new
support function by weak duality (outer certificate). This is what
:mod:`robust_region.update` reuses after a contact shift.

The problem's structure is read from its conic data
(:func:`support_layout`), blockwise:

.. math::

    \min_x q^T x \quad\text{s.t.}\quad A x + s = b,\;
    s \in \{0\}^{6K} \times \mathbb{R}_+^{6nK} \times \mathcal{Q}_3^{nK}
    \times \mathcal{Q}_4,

with :math:`x = [\hat z; \varphi_1; \dots; \varphi_K]` (scaled CoM and
forces, see :mod:`robust_region.equilibrium`), the equilibrium rows
:math:`\hat A_1 \varphi_k + \hat A_2(\hat g_k) \hat z = \hat T_k`, the
force limits :math:`|\varphi_{k,ij}| \le \rho` (when the SOCP has them),
the friction cones :math:`C_i \varphi_{k,i} \in \mathcal{Q}_3` and the
CoM ball (when there is one); :func:`convert_state` moves solutions
between the units of two stances.

This module uses plain numpy; the only backend (clarabel) stays in
:mod:`robust_region.solver`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .equilibrium import StanceUnits
from .exceptions import InvalidInputError
from .socp import NONNEG, SOC, ZERO, SupportProblem


@dataclass(frozen=True)
class SupportLayout:
    """The block structure of a recursive support problem (SOCP 19).

    Attributes:
        n_contacts: Number n of contacts.
        n_sets: Number K of force sets (accelerations).
        A1: :math:`\\hat A_1`, shape (6, 3n) [-].
        A2: :math:`\\hat A_2(\\hat g_k) L` for each set, shape (K, 6, 3).
        beq: Right-hand sides of the equilibrium rows, shape (K, 6).
        limit: Force limit :math:`\\rho = F_{max} / W` of the SOCP's rows,
            or None when it has none (no limit, or a deferred one).
        bound: Force limit that every feasible force meets, rows or not
            (:math:`\\rho`, or the deferred limit), or None [-].
        friction: Friction blocks :math:`C_i` (rows :math:`\\mu_i n_i^T`,
            :math:`t_{1,i}^T`, :math:`t_{2,i}^T`), shape (n, 3, 3).
        ball_matrix: CoM ball rows :math:`M` (4, 3), or None.
        ball_rhs: Their right-hand side :math:`h` (4,), or None.
        n_vars: Number of variables :math:`3 + 3nK`.
        n_rows: Number of rows of :math:`A`.
    """

    n_contacts: int
    n_sets: int
    A1: np.ndarray
    A2: np.ndarray
    beq: np.ndarray
    limit: float | None
    bound: float | None
    friction: np.ndarray
    ball_matrix: np.ndarray | None
    ball_rhs: np.ndarray | None
    n_vars: int
    n_rows: int

    @property
    def box_rows(self) -> slice:
        """Rows of the force limits (empty without them)."""
        start = 6 * self.n_sets
        size = 0 if self.limit is None else 6 * self.n_contacts * self.n_sets
        return slice(start, start + size)

    @property
    def cone_rows(self) -> slice:
        """Rows of the friction cones."""
        start = self.box_rows.stop
        return slice(start, start + 3 * self.n_contacts * self.n_sets)

    @property
    def ball_rows(self) -> slice:
        """Rows of the CoM ball (empty without one)."""
        start = self.cone_rows.stop
        return slice(start, start + (0 if self.ball_rhs is None else 4))

    def bounds(self) -> np.ndarray:
        """Bounds :math:`X_j \\ge |x_j|` on the feasible set (inf if none).

        The forces are bounded by the force limit (:math:`|\\varphi_j|
        \\le \\rho`), the CoM coordinates by the CoM ball
        (:math:`\\|\\hat z - \\hat c_0\\| \\le \\hat R`).
        """
        out = np.full(self.n_vars, np.inf)
        if self.bound is not None:
            out[3:] = self.bound
        if self.ball_rhs is not None:
            assert self.ball_matrix is not None
            # Ball rows: s = h - M z = [R; zeta - c0] / l with M = [0; -I]
            # on the CoM coordinates: |z_j - centre_j| <= R.
            radius = float(self.ball_rhs[0])
            centre = self.ball_rhs[1:]
            out[:3] = np.abs(centre) + radius
        return out


def support_layout(problem: SupportProblem) -> SupportLayout:
    """Read the block structure of a support problem from its conic data.

    Args:
        problem: A problem of
            :func:`~robust_region.socp.build_support_problem` for a 3D
            region (no height, prism axis or bounds radius).

    Returns:
        Its layout.

    Raises:
        InvalidInputError: A problem of another family (2D, prisms,
            bounds formulation) or with an unexpected structure.
    """
    n = len(problem.stance.contacts)
    K = problem.n_force_sets
    if (
        problem.dimension != 3
        or problem.n_com_vars != 3
        or problem.bounds_radius is not None
    ):
        raise InvalidInputError(
            "problem",
            problem.dimension,
            "only the 3D stacked support problem (SOCP 19) is supported",
        )
    conic = problem.conic
    cones = list(conic.cones)
    with_limit = len(cones) > 1 and cones[1][0] == NONNEG
    with_ball = problem.stance.com_ball is not None
    expected = [(ZERO, 6 * K)]
    if with_limit:
        expected.append((NONNEG, 6 * n * K))
    expected += [(SOC, 3)] * (n * K)
    if with_ball:
        expected.append((SOC, 4))
    if cones != expected or conic.n_vars != 3 + 3 * n * K:
        raise InvalidInputError(
            "problem", conic.cones, "unexpected cone structure"
        )
    A = conic.A.toarray()
    b = np.asarray(conic.b, dtype=float)
    A1 = A[:6, 3 : 3 + 3 * n].copy()
    A2 = np.stack([A[6 * k : 6 * k + 6, :3] for k in range(K)])
    beq = b[: 6 * K].reshape(K, 6).copy()
    row = 6 * K
    limit = None
    if with_limit:
        limit = float(b[row])
        row += 6 * n * K
    friction = -np.stack(
        [
            A[row + 3 * i : row + 3 * i + 3, 3 + 3 * i : 6 + 3 * i]
            for i in range(n)
        ]
    )
    row += 3 * n * K
    ball_matrix = ball_rhs = None
    if with_ball:
        ball_matrix = A[row : row + 4, :3].copy()
        ball_rhs = b[row : row + 4].copy()
    bound = limit
    deferred = conic.deferred
    if deferred is not None:
        bound = deferred.force_limit / deferred.weight
    layout = SupportLayout(
        n_contacts=n,
        n_sets=K,
        A1=A1,
        A2=A2,
        beq=beq,
        limit=limit,
        bound=bound,
        friction=friction,
        ball_matrix=ball_matrix,
        ball_rhs=ball_rhs,
        n_vars=conic.n_vars,
        n_rows=A.shape[0],
    )
    # The layout is read from the data: check that it rebuilds it.
    rebuilt = _dense_matrix(layout)
    if rebuilt.shape != A.shape or not np.array_equal(rebuilt, A):
        raise InvalidInputError(
            "problem", conic.cones, "unexpected constraint matrix"
        )
    return layout


def _dense_matrix(layout: SupportLayout) -> np.ndarray:
    """The constraint matrix :math:`A` of a layout (for checks)."""
    n, K = layout.n_contacts, layout.n_sets
    A = np.zeros((layout.n_rows, layout.n_vars))
    for k in range(K):
        cols = slice(3 + 3 * n * k, 3 + 3 * n * (k + 1))
        A[6 * k : 6 * k + 6, :3] = layout.A2[k]
        A[6 * k : 6 * k + 6, cols] = layout.A1
    box = layout.box_rows
    if layout.limit is not None:
        eye = np.eye(3 * n)
        for k in range(K):
            cols = slice(3 + 3 * n * k, 3 + 3 * n * (k + 1))
            start = box.start + 6 * n * k
            A[start : start + 3 * n, cols] = eye
            A[start + 3 * n : start + 6 * n, cols] = -eye
    start = layout.cone_rows.start
    for k in range(K):
        for i in range(n):
            col = 3 + 3 * n * k + 3 * i
            A[start : start + 3, col : col + 3] = -layout.friction[i]
            start += 3
    if layout.ball_matrix is not None:
        A[layout.ball_rows, :3] = layout.ball_matrix
    return A


# -- states in other units ----------------------------------------------------


def _row_transform(units: StanceUnits) -> np.ndarray:
    """:math:`R` with scaled equilibrium rows = :math:`R` x SI rows (6x6).

    The SI rows are the force and the moment about the world origin; the
    scaled ones the force over :math:`W` and the moment about :math:`p`
    over :math:`\\ell W`.
    """
    p = units.origin
    skew = np.array(
        [[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]]
    )
    E = np.eye(6)
    E[3:, :3] = -skew
    D = np.diag([1.0] * 3 + [1.0 / units.length] * 3) / units.weight
    return D @ E


def convert_state(
    layout: SupportLayout,
    old: StanceUnits,
    new: StanceUnits,
    x: np.ndarray,
    s: np.ndarray,
    z: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Express primal-dual states solved in units ``old`` in units ``new``.

    With :math:`c = p + \\ell \\hat z` and the scaled rows an invertible
    transformation :math:`R` of the SI rows (module
    :mod:`robust_region.equilibrium`), a state of one scaling is one of
    the other: :math:`\\hat z' = (p + \\ell \\hat z - p') / \\ell'`,
    forces unchanged (same weight), slacks and duals such that every
    product :math:`\\ell\\, z^T s` (a duality gap in metres) is kept:
    equality duals :math:`y' = (\\ell / \\ell') R'^{-T} R^T y`, limit and
    friction duals times :math:`\\ell / \\ell'`, ball slacks times
    :math:`\\ell / \\ell'` (its duals unchanged).

    Args:
        layout: Layout of the problems (the same in both units).
        old: Units of the given states.
        new: Units to express them in.
        x: Primal variables, shape (N, n_vars).
        s: Slacks, shape (N, n_rows).
        z: Duals, shape (N, n_rows).

    Returns:
        ``(x, s, z)`` in the new units (new arrays).

    Raises:
        InvalidInputError: The weights differ (another mass or gravity).
    """
    if not np.isclose(old.weight, new.weight, rtol=1e-12, atol=0.0):
        raise InvalidInputError(
            "weight", new.weight, f"differs from the old {old.weight}"
        )
    x, s, z = x.copy(), s.copy(), z.copy()
    if np.array_equal(old.origin, new.origin) and old.length == new.length:
        return x, s, z
    ratio = old.length / new.length
    x[:, :3] = (old.origin + old.length * x[:, :3] - new.origin) / new.length
    K = layout.n_sets
    R_old, R_new = _row_transform(old), _row_transform(new)
    T = ratio * np.linalg.solve(R_new.T, R_old.T)
    y = z[:, : 6 * K].reshape(-1, K, 6)
    z[:, : 6 * K] = np.einsum("ab,nkb->nka", T, y).reshape(-1, 6 * K)
    rows = slice(layout.box_rows.start, layout.cone_rows.stop)
    z[:, rows] *= ratio
    s[:, layout.ball_rows] *= ratio
    return x, s, z


# -- batched linear maps -----------------------------------------------------


def _mv(M: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Batched matrix-vector products :math:`M u` (broadcasting).

    Written as a sum over the (few) columns: numpy's ``matmul`` costs
    about 50 ns per tiny matrix, several times these elementwise passes.
    """
    out = M[..., 0] * u[..., None, 0]
    for j in range(1, M.shape[-1]):
        out = out + M[..., j] * u[..., None, j]
    return out


def _t(M: np.ndarray) -> np.ndarray:
    """Batched transpose of the last two axes."""
    return np.swapaxes(M, -1, -2)


def _a1_phi(layout: SupportLayout, phi: np.ndarray) -> np.ndarray:
    """:math:`\\hat A_1 \\varphi_k`, (N, K, n, 3) to (N, K, 6)."""
    N, K = phi.shape[:2]
    return phi.reshape(N, K, -1) @ layout.A1.T


def _a1t_y(layout: SupportLayout, y: np.ndarray) -> np.ndarray:
    """:math:`\\hat A_{1,i}^T y_k`, (N, K, 6) to (N, K, n, 3)."""
    N, K = y.shape[:2]
    return (y @ layout.A1).reshape(N, K, -1, 3)


def _a2_z(layout: SupportLayout, zh: np.ndarray) -> np.ndarray:
    """:math:`\\hat A_{2,k} \\hat z`, (N, 3) to (N, K, 6)."""
    K = layout.n_sets
    return (zh @ layout.A2.reshape(6 * K, 3).T).reshape(-1, K, 6)


# -- certificates -------------------------------------------------------------


@dataclass(frozen=True)
class Certificates:
    """Checked bounds of the support function in N directions.

    Everything is in the SI units of the problem they were checked on.

    Attributes:
        points: CoMs :math:`c_j` [m], shape (N, 3); a row is certified in
            the region where ``feasible`` holds.
        forces: Their force certificates :math:`f_{j,k,i}` [N], shape
            (N, K, n, 3).
        lower: :math:`d_j^T c_j` [m] (a lower bound of the support value
            where ``feasible``), shape (N,).
        upper: Dual bounds :math:`\\bar h_j \\ge \\max_{c \\in P} d_j^T c`
            [m], shape (N,) (inf when no bound could be certified).
        feasible: Whether each force certificate passed, shape (N,).
    """

    points: np.ndarray
    forces: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    feasible: np.ndarray


#: Largest violation of a friction cone, a force limit or the CoM ball
#: accepted in a certificate, in the units of the SOCP (the weight
#: :math:`m\|g\|` for forces, the stance's length :math:`\ell` for the
#: ball) [-]: clarabel's own solutions are about 1e-9 inside or outside;
#: :func:`~robust_region.feasibility.is_in_equilibrium` accepts 1e-7.
FEASIBILITY_TOL = 1e-8


def certify(
    problem: SupportProblem,
    layout: SupportLayout,
    directions: np.ndarray,
    x: np.ndarray,
    z: np.ndarray,
    *,
    feasibility_tol: float = FEASIBILITY_TOL,
) -> Certificates:
    r"""Check candidate primal-dual pairs of the support SOCPs.

    Nothing about the candidates is trusted:

    * **Primal** (inner certificate). The forces are first moved onto the
      equilibrium equations exactly, :math:`\varphi_k \leftarrow
      \varphi_k + \Gamma \hat A_1^T (\hat A_1 \Gamma \hat A_1^T)^{-1}
      r_k` with :math:`r_k` the residual and :math:`\Gamma` weighting
      each contact by its friction margin (forces with room move, forces
      on their cone's boundary do not). The CoM is in the region iff the
      corrected forces meet every friction cone, force limit (also a
      deferred one) and the CoM ball, which is checked within
      ``feasibility_tol``.
    * **Dual** (outer certificate). For any :math:`z` with
      :math:`z_{box} \ge 0`, :math:`z_{cone}, z_{ball}` in their cones
      (candidates are projected there) and any feasible :math:`x`,
      :math:`-q^T x = z^T(A x - b) - r^T x + \dots \le b^T z +
      \sum_j |r_j| X_j` where :math:`r = A^T z + q` is the dual residual
      and :math:`X_j \ge |x_j|` bounds the feasible set (force limit,
      CoM ball). So :math:`\bar h = d^T p + \ell\,(b^T z + \sum_j |r_j|
      X_j)` bounds the support value :math:`\max_{c \in P} d^T c` [m]
      from above, whatever the candidate: weak duality. A residual on a
      column without a bound :math:`X_j` makes the bound infinite.

    Args:
        problem: The support problem (the new stance's).
        layout: Its layout.
        directions: Unit directions :math:`d_j`, shape (N, 3).
        x: Candidate primal solutions (N, n_vars), the problem's units.
        z: Candidate duals (N, n_rows).
        feasibility_tol: Accepted violation (units of the SOCP) [-].

    Returns:
        The certificates.
    """
    d = np.asarray(directions, dtype=float)
    N = d.shape[0]
    n, K = layout.n_contacts, layout.n_sets
    conic = problem.conic
    zh = x[:, :3]
    phi = x[:, 3:].reshape(N, K, n, 3).copy()
    C = layout.friction
    # -- primal: exact equilibrium, then cones, limits and ball.
    margin = _cone_margin(_mv(C, phi))
    weight = np.maximum(margin, 0.0) + 1e-12  # (N, K, n)
    residual = layout.beq - _a1_phi(layout, phi) - _a2_z(layout, zh)
    A1i = layout.A1.reshape(6, n, 3).transpose(1, 0, 2)  # (n, 6, 3)
    gram = np.einsum("nki,iac->nkac", weight, A1i @ _t(A1i))
    step = np.linalg.solve(gram, residual[..., None])[..., 0]
    phi += weight[..., None] * _a1t_y(layout, step)
    after = layout.beq - _a1_phi(layout, phi) - _a2_z(layout, zh)
    violation = np.abs(after).reshape(N, -1).max(axis=1)
    cone = -_cone_margin(_mv(C, phi))
    violation = np.maximum(violation, cone.reshape(N, -1).max(axis=1))
    if layout.bound is not None:
        excess = np.abs(phi).reshape(N, -1).max(axis=1) - layout.bound
        violation = np.maximum(violation, excess)
    if layout.ball_rhs is not None:
        assert layout.ball_matrix is not None
        ball = layout.ball_rhs - zh @ layout.ball_matrix.T
        violation = np.maximum(violation, -_cone_margin(ball))
    finite = np.isfinite(x).all(axis=1) & np.isfinite(phi).reshape(N, -1).all(
        1
    )
    feasible = finite & (violation <= feasibility_tol)
    # -- dual: project into the cones, then weak duality.
    zz = z.copy()
    box, cones, balls = layout.box_rows, layout.cone_rows, layout.ball_rows
    zz[:, box] = np.maximum(zz[:, box], 0.0)
    cz = zz[:, cones].reshape(N, -1, 3)
    cz[..., 0] = np.maximum(cz[..., 0], np.linalg.norm(cz[..., 1:], axis=-1))
    zz[:, cones] = cz.reshape(N, -1)
    if layout.ball_rhs is not None:
        bz = zz[:, balls]
        bz[:, 0] = np.maximum(bz[:, 0], np.linalg.norm(bz[:, 1:], axis=-1))
        zz[:, balls] = bz
    q = np.zeros((N, layout.n_vars))
    q[:, :3] = -d
    r = np.asarray(conic.A.T @ zz.T).T + q
    bounds = layout.bounds()
    with np.errstate(invalid="ignore"):
        slack = np.where(r != 0.0, np.abs(r) * bounds, 0.0).sum(axis=1)
    dual = zz @ np.asarray(conic.b, dtype=float) + slack
    dual = np.where(np.isfinite(zz).all(axis=1), dual, np.inf)
    # -- SI units: c = z0 + l zhat (3D regions: L = I, c_off = 0).
    length = problem.length_scale
    offset = problem.point_offset
    points = offset + length * zh
    base = d @ offset
    lower = base + length * np.einsum("nj,nj->n", d, zh)
    upper = base + length * dual
    forces = problem.force_scale * phi
    return Certificates(points, forces, lower, upper, feasible)


def _cone_margin(u: np.ndarray) -> np.ndarray:
    """:math:`u_0 - \\|u_1\\|` over the last axis (>= 0 in the cone)."""
    return u[..., 0] - np.sqrt(np.sum(u[..., 1:] ** 2, axis=-1))
