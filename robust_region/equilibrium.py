"""Equilibrium matrices of the paper's appendix A and their stacked form.

With contact forces :math:`f = [f_1; \\dots; f_n]` [N] applied by the
environment at points :math:`r_i` [m], a robot of mass :math:`m` [kg] with
CoM :math:`c` [m] under the gravito-inertial acceleration :math:`g`
[m/s^2] is in static equilibrium iff (eq. 42-49)

.. math::

    A_1 f + A_2(g) c = T(g), \\qquad \\|B_i f_i\\| \\le u_i^T f_i,

with

.. math::

    A_1 = \\begin{bmatrix} I_3 & \\cdots & I_3 \\\\
          [r_1]_\\times & \\cdots & [r_n]_\\times \\end{bmatrix},\\quad
    A_2(g) = \\begin{bmatrix} 0 \\\\ -m [g]_\\times \\end{bmatrix},\\quad
    T(g) = \\begin{bmatrix} -m g \\\\ 0 \\end{bmatrix},\\quad
    B_i = I_3 - n_i n_i^T,\\quad u_i = \\mu_i n_i.

The force rows say :math:`\\sum f_i + m g = 0`, the moment rows (about the
world origin) :math:`\\sum r_i \\times f_i + c \\times m g = 0`.

**Units of the solver.** The SOCPs are not built in SI units but in units
of the stance (:class:`StanceUnits`): forces in units of the weight
:math:`W = m\\|g\\|`, lengths relative to a reference point :math:`p`
(near the centre of the contacts) in units of the stance's size
:math:`\\ell` (both rounded, see :func:`stance_units`),
accelerations in units of :math:`\\|g\\|`. With
:math:`\\varphi_i = f_i / W`, :math:`\\rho_i = (r_i - p) / \\ell`,
:math:`\\zeta = (c - p) / \\ell` and :math:`\\hat g = g / \\|g\\|`, the
force rows divided by :math:`W` and the moment rows about :math:`p`
divided by :math:`\\ell W` read

.. math::

    \\hat A_1 \\varphi + \\hat A_2(\\hat g) \\zeta = \\hat T(\\hat g),\\quad
    \\hat A_1 = \\begin{bmatrix} I_3 & \\cdots & I_3 \\\\
          [\\rho_1]_\\times & \\cdots & [\\rho_n]_\\times
          \\end{bmatrix},\\quad
    \\hat A_2(\\hat g) = A_2(\\hat g)|_{m=1},\\quad
    \\hat T(\\hat g) = T(\\hat g)|_{m=1},

an invertible row transformation of the SI system (the moment about
:math:`p` is the moment about the origin minus :math:`p \\times` the force
rows), so the solution set is the same. The mass disappears, every entry
is O(1) whatever the mass, the size of the stance or its distance to the
origin, and only the force limit remains as the ratio
:math:`F_{max} / W`. The friction cones are homogeneous and do not
change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.linalg

from .stance import Stance


@dataclass(frozen=True)
class StanceUnits:
    """The units in which the equilibrium SOCPs are solved.

    Attributes:
        origin: Reference point :math:`p` of lengths and moments [m]: the
            centre of the contacts' bounding box, rounded to a multiple of
            :math:`10 \\ell` (so 0 for a stance of metres near the world
            origin).
        length: Length unit :math:`\\ell > 0` [m]: the largest distance
            of a contact to that centre, rounded to a power of ten (1 m for
            a single contact point).
        weight: Force unit :math:`W = m \\|g\\|` [N].
        acceleration: Acceleration unit :math:`\\|g\\|` [m/s^2] (the
            stance's gravity).
    """

    origin: np.ndarray
    length: float
    weight: float
    acceleration: float

    def to_length(self, point: npt.ArrayLike) -> np.ndarray:
        """Normalized coordinates :math:`(x - p) / \\ell` of points [m]."""
        return (np.asarray(point, dtype=float) - self.origin) / self.length


def stance_units(stance: Stance) -> StanceUnits:
    """The units :math:`(p, \\ell, W, \\|g\\|)` of ``stance``'s SOCPs.

    Args:
        stance: The stance.

    Returns:
        Its units; see the module docstring for the scaled equations.
    """
    positions = np.array([c.position for c in stance.contacts])
    center = 0.5 * (positions.min(axis=0) + positions.max(axis=0))
    size = float(np.max(np.linalg.norm(positions - center, axis=1)))
    # Coincident contacts (a single point) have no size: the rank test
    # rejects them for regions, and fixed-CoM problems are fine in metres.
    if not size > 0.0:
        size = 1.0
    # Snapped to a power of ten, and the origin to a grid of 10 lengths:
    # the scaled entries stay within about 30, and a stance of metres near
    # the world origin keeps p = 0, l = 1 m, i.e. exactly the SI problem
    # (its interior-point iterations are not perturbed by re-scaling).
    length = float(10.0 ** np.round(np.log10(size)))
    grid = 10.0 * length
    origin = grid * np.round(center / grid)
    acceleration = float(np.linalg.norm(stance.gravity))
    return StanceUnits(
        origin=origin,
        length=length,
        weight=stance.weight,
        acceleration=acceleration,
    )


def normalized_contact_matrix(
    stance: Stance, units: StanceUnits | None = None
) -> np.ndarray:
    """Matrix :math:`\\hat A_1` of the scaled equations, shape (6, 3n) [-].

    .. math::

        \\hat A_1 = \\begin{bmatrix} I_3 & \\cdots & I_3 \\\\
        [\\rho_1]_\\times & \\cdots & [\\rho_n]_\\times \\end{bmatrix},
        \\qquad \\rho_i = (r_i - p) / \\ell.

    Args:
        stance: The stance.
        units: Its units (default: :func:`stance_units`).
    """
    u = stance_units(stance) if units is None else units
    rho = u.to_length(np.array([c.position for c in stance.contacts]))
    n = len(rho)
    out = np.zeros((6, 3 * n))
    out[:3] = np.tile(np.eye(3), n)
    # [rho]_x = [[0, -z, y], [z, 0, -x], [-y, x, 0]] for each contact.
    x, y, z = rho.T
    out[3, 1::3], out[3, 2::3] = -z, y
    out[4, 0::3], out[4, 2::3] = z, -x
    out[5, 0::3], out[5, 1::3] = -y, x
    return out


def skew(vector: npt.ArrayLike) -> np.ndarray:
    """Skew-symmetric matrix: :math:`[v]_\\times w = v \\times w`."""
    x, y, z = np.asarray(vector, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def contact_matrix(stance: Stance) -> np.ndarray:
    """Matrix :math:`A_1` (eq. 44), shape (6, 3n) [-] and [m]."""
    blocks = [
        np.vstack([np.eye(3), skew(c.position)]) for c in stance.contacts
    ]
    return np.hstack(blocks)


def gravity_matrix(mass: float, gravity: npt.ArrayLike) -> np.ndarray:
    """Matrix :math:`A_2(g) = [0; -m [g]_\\times]` (eq. 45), shape (6, 3)."""
    out = np.zeros((6, 3))
    out[3:] = -mass * skew(gravity)
    return out


def gravity_wrench(mass: float, gravity: npt.ArrayLike) -> np.ndarray:
    """Vector :math:`T(g) = [-m g; 0]` (eq. 43), shape (6,) [N]."""
    out = np.zeros(6)
    out[:3] = -mass * np.asarray(gravity, dtype=float)
    return out


def friction_matrices(stance: Stance) -> tuple[np.ndarray, np.ndarray]:
    """Friction cone data :math:`B` and :math:`u` (eq. 46, 48).

    Returns:
        ``(B, u)`` with ``B`` the block-diagonal (3n, 3n) matrix of
        :math:`I - n_i n_i^T` and ``u`` the (3n,) stack of
        :math:`\\mu_i n_i`; contact :math:`i` is in its cone iff
        :math:`\\|B_i f_i\\| \\le u_i^T f_i`.
    """
    blocks = [
        np.eye(3) - np.outer(c.normal, c.normal) for c in stance.contacts
    ]
    B = scipy.linalg.block_diag(*blocks)
    u = np.concatenate([c.friction * c.normal for c in stance.contacts])
    return B, u


class StackedEquilibrium(NamedTuple):
    """Stacked equilibrium of eq. (10)-(15) for accelerations :math:`g_k`.

    :math:`\\Phi F + \\Psi c = \\Gamma`, :math:`\\|\\Lambda_i F\\| \\le
    \\Upsilon_i F` for every contact of every force set.

    Attributes:
        Phi: ``diag(A1, ..., A1)``, shape (6K, 3nK).
        Psi: ``[A2(g_1); ...; A2(g_K)]``, shape (6K, 3).
        Gamma: ``[T(g_1); ...; T(g_K)]``, shape (6K,).
        Lambda: ``diag(B, ..., B)``, shape (3nK, 3nK).
        Upsilon: ``[u; ...; u]``, shape (3nK,).
    """

    Phi: np.ndarray
    Psi: np.ndarray
    Gamma: np.ndarray
    Lambda: np.ndarray
    Upsilon: np.ndarray


def stacked_equilibrium(
    stance: Stance, accelerations: npt.ArrayLike
) -> StackedEquilibrium:
    """Stack the equilibrium of ``stance`` for every acceleration (eq. 10).

    Args:
        stance: The contacts and mass (its own gravity is not used).
        accelerations: Gravito-inertial vectors :math:`g_k`, shape (K, 3)
            [m/s^2]; each replaces gravity in eq. (2).

    Returns:
        The stacked matrices.
    """
    gs = np.atleast_2d(np.asarray(accelerations, dtype=float))
    A1 = contact_matrix(stance)
    B, u = friction_matrices(stance)
    K = gs.shape[0]
    return StackedEquilibrium(
        Phi=scipy.linalg.block_diag(*([A1] * K)),
        Psi=np.vstack([gravity_matrix(stance.mass, g) for g in gs]),
        Gamma=np.concatenate([gravity_wrench(stance.mass, g) for g in gs]),
        Lambda=scipy.linalg.block_diag(*([B] * K)),
        Upsilon=np.tile(u, K),
    )


def contact_rank(stance: Stance, *, tol: float = 1e-9) -> int:
    """Rank of :math:`A_1`: 6 unless the contacts are collinear (or fewer).

    The rank is computed on :math:`\\hat A_1` (moments about the contacts'
    centre, lengths in units of the stance's size), which has the same
    rank as :math:`A_1` (an invertible row transformation) but does not
    depend on where the stance is or on its size: in metres about the
    origin, a stance 1e5 m away looked collinear.

    Args:
        stance: The stance.
        tol: Relative singular-value threshold [-].
    """
    A1 = normalized_contact_matrix(stance)
    singular = np.linalg.svd(A1, compute_uv=False)
    return int(np.sum(singular > tol * max(singular[0], 1.0)))
