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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.linalg

from .stance import Stance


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

    Args:
        stance: The stance.
        tol: Relative singular-value threshold [-].
    """
    singular = np.linalg.svd(contact_matrix(stance), compute_uv=False)
    return int(np.sum(singular > tol * max(singular[0], 1.0)))
