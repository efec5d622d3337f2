"""Exceptions of :mod:`robust_region`.

Every error raised on purpose by this package derives from
:class:`RobustRegionError`, so that callers can catch ours and only ours.
Each subclass carries the offending values as attributes.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class RobustRegionError(Exception):
    """Root of all errors raised by :mod:`robust_region`."""


class InvalidInputError(RobustRegionError, ValueError):
    """A user-supplied value is malformed.

    Attributes:
        field: Name of the offending field (e.g. ``"contacts[2].friction"``).
        value: The offending value.
        reason: What is wrong with it.
    """

    def __init__(self, field: str, value: Any, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field}: {reason} (got {_short(value)})")


class SolverError(RobustRegionError):
    """A convex solver did not return a usable solution.

    Attributes:
        status: The solver's status string (e.g. ``"InsufficientProgress"``).
        direction: The search direction of the failed support query, if any.
    """

    def __init__(
        self,
        status: str,
        direction: np.ndarray | None = None,
        detail: str = "",
    ) -> None:
        self.status = status
        self.direction = None if direction is None else np.array(direction)
        where = ""
        if direction is not None:
            text = np.array2string(np.asarray(direction), precision=4)
            where = f" in direction {text}"
        extra = f": {detail}" if detail else ""
        super().__init__(f"SOCP solver returned status {status}{where}{extra}")


class UnboundedRegionError(SolverError):
    """The support query is unbounded: a safeguard is missing.

    Raised when the projected region is unbounded in some direction, which
    happens for bilateral stances (opposite contact normals) without a CoM
    bounding ball or a force limit (paper section II-B).
    """

    def __init__(self, direction: np.ndarray | None = None) -> None:
        super().__init__(
            "DualInfeasible",
            direction,
            "the region is unbounded in this direction; add a CoM bounding "
            "ball ('com_ball') or a contact force limit ('force_limit') to "
            "the stance",
        )


class InfeasibleError(SolverError):
    """The equilibrium problem has no solution at all.

    Raised when no CoM position admits (robust) equilibrium: the stance has
    no static equilibrium, or no robust equilibrium for the given set of
    accelerations.
    """

    def __init__(self, what: str, direction: np.ndarray | None = None):
        super().__init__("PrimalInfeasible", direction, what)


class EmptyRegionError(RobustRegionError):
    """The region is empty or flat (no interior).

    Attributes:
        reason: Why the region is considered empty.
    """

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class GeometryError(RobustRegionError):
    """A polyhedral computation (qhull or cddlib) failed or is inconsistent."""


class FormatError(RobustRegionError, ValueError):
    """A JSON document does not follow its format.

    Attributes:
        key: Path of the offending key, e.g. ``"contacts[0].normal"``.
    """

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}")


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    if isinstance(value, np.ndarray):
        text = np.array2string(value, precision=6, threshold=12)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class NoEquilibriumError(EmptyRegionError):
    """No CoM position admits (robust) equilibrium for this stance and G.

    Attributes:
        accelerations: The accelerations :math:`g_k` [m/s^2] (K, 3).
    """

    def __init__(self, accelerations: np.ndarray, detail: str = "") -> None:
        self.accelerations = np.atleast_2d(np.asarray(accelerations))
        what = (
            "static equilibrium"
            if len(self.accelerations) == 1
            else f"robust equilibrium for this G "
            f"({len(self.accelerations)} accelerations)"
        )
        extra = f": {detail}" if detail else ""
        super().__init__(f"the stance has no {what}{extra}")


class TooFewSamplesError(EmptyRegionError):
    """Too few robust samples to build their convex hull (validation).

    Attributes:
        n_robust: Number of robust samples.
        n_samples: Number of samples drawn.
    """

    def __init__(self, n_robust: int, n_samples: int) -> None:
        self.n_robust = int(n_robust)
        self.n_samples = int(n_samples)
        super().__init__(
            f"only {self.n_robust} of {self.n_samples} samples are robust "
            "and they span no volume; draw more samples or check that the "
            "test G matches the region"
        )


class ProblemTooLargeError(InvalidInputError):
    """An input would make the computation too long: the size is bounded.

    Attributes:
        field: The offending field (e.g. ``"contacts"``, ``"k"``).
        value: Its size.
        limit: The largest supported size (a module constant).
        advice: How to proceed.
    """

    def __init__(self, field: str, value: Any, limit: Any, advice: str):
        self.limit = limit
        self.advice = advice
        super().__init__(field, value, advice)


class ForceLimitTooLooseError(UnboundedRegionError):
    """The region is bounded only by a force limit out of the supported range.

    Force limits above ``FORCE_LIMIT_RANGE`` times the weight
    (:mod:`robust_region.socp`) are not constraints of the SOCPs; when the
    region without them is unbounded, the region would extend beyond the
    supported range and this error is raised instead.

    Attributes:
        force_limit: The stance's force limit [N].
        weight: The robot's weight :math:`m\\|g\\|` [N].
        ratio: The supported range, in units of the weight [-].
    """

    def __init__(
        self,
        direction: np.ndarray | None,
        force_limit: float,
        weight: float,
        ratio: float,
    ) -> None:
        self.force_limit = force_limit
        self.weight = weight
        self.ratio = ratio
        SolverError.__init__(
            self,
            "DualInfeasible",
            direction,
            f"the region is bounded only by the force limit "
            f"{force_limit:g} N, more than {ratio:g} times the weight "
            f"{weight:g} N (outside the supported range, so it is treated "
            "as no limit); add a CoM bounding ball ('com_ball') or a "
            f"force limit of at most {ratio * weight:g} N",
        )


class OutputError(InvalidInputError):
    """An output cannot be written, or would overwrite an input.

    The message names the whole path: ``<path>: <reason>``.

    Attributes:
        path: The output path, as given.
        field: ``"output"``.
        value: The path.
        reason: What is wrong.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = str(path)
        self.field = "output"
        self.value = self.path
        self.reason = reason
        RobustRegionError.__init__(self, f"{self.path}: {reason}")
