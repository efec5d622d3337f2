"""Input validation helpers shared by the value types of this package.

Each helper converts a user value into a read-only numpy array or a float
and raises :class:`~robust_region.exceptions.InvalidInputError` naming the
field and the value when the input is malformed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .exceptions import InvalidInputError


def frozen(array: np.ndarray) -> np.ndarray:
    """Return ``array`` marked read-only (in place) for storage."""
    array.setflags(write=False)
    return array


def as_vector(field: str, value: Any, size: int) -> np.ndarray:
    """Convert ``value`` to a finite float vector of length ``size``.

    Args:
        field: Field name used in error messages.
        value: Array-like input.
        size: Expected length.

    Returns:
        A new read-only float64 array of shape ``(size,)``.

    Raises:
        InvalidInputError: Wrong shape, non-numeric or non-finite entries.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exn:
        raise InvalidInputError(field, value, "not a numeric vector") from exn
    if array.shape != (size,):
        raise InvalidInputError(
            field, value, f"expected a vector of {size} numbers"
        )
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(field, value, "non-finite entries")
    return frozen(array)


def as_point(field: str, value: Any, bound: float) -> np.ndarray:
    """Convert ``value`` to a point [m] with coordinates within ``bound``.

    Args:
        field: Field name used in error messages.
        value: Array-like input of 3 numbers.
        bound: Largest supported :math:`|x_j|` [m].

    Returns:
        A new read-only float64 array of shape ``(3,)``.

    Raises:
        InvalidInputError: Wrong shape, non-finite entries, or a
            coordinate beyond ``bound`` (outside the supported range:
            such numbers are not an equilibrium problem of a robot but a
            units or data error).
    """
    array = as_vector(field, value, 3)
    if float(np.max(np.abs(array))) > bound:
        raise InvalidInputError(
            field,
            array,
            f"coordinates are out of the supported range |x| <= {bound:g} m",
        )
    return array


def as_matrix(
    field: str,
    value: npt.ArrayLike,
    columns: int,
    *,
    allow_empty: bool = False,
) -> np.ndarray:
    """Convert ``value`` to a finite float matrix with ``columns`` columns.

    Args:
        field: Field name used in error messages.
        value: Array-like input of shape ``(n, columns)`` (a single vector
            of length ``columns`` is accepted as one row).
        columns: Expected number of columns.
        allow_empty: Accept zero rows.

    Returns:
        A new read-only float64 array of shape ``(n, columns)``, n >= 1
        unless ``allow_empty``.

    Raises:
        InvalidInputError: Wrong shape, empty, or non-finite entries.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exn:
        raise InvalidInputError(field, value, "not a numeric array") from exn
    if array.ndim == 1 and array.shape == (columns,):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != columns:
        raise InvalidInputError(field, value, f"expected shape (n, {columns})")
    if array.shape[0] == 0 and not allow_empty:
        raise InvalidInputError(field, value, "at least one row is needed")
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(field, value, "non-finite entries")
    return frozen(array)


def as_positive(field: str, value: Any, *, allow_inf: bool = False) -> float:
    """Convert ``value`` to a float that is > 0 (and finite unless allowed).

    Raises:
        InvalidInputError: Not a number, not positive, or not finite.
    """
    if isinstance(value, bool):
        raise InvalidInputError(field, value, "expected a number")
    try:
        number = float(value)
    except (TypeError, ValueError) as exn:
        raise InvalidInputError(field, value, "expected a number") from exn
    if np.isnan(number) or (np.isinf(number) and not allow_inf):
        raise InvalidInputError(field, value, "must be finite")
    if number <= 0.0:
        raise InvalidInputError(field, value, "must be > 0")
    return number
