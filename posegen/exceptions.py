"""Exceptions of :mod:`posegen`.

Every error raised on purpose by this package derives from
:class:`PosegenError`, so that callers can catch ours and only ours. Each
subclass carries the offending values as attributes.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

from robust_region.exceptions import InvalidInputError as _RegionInputError


class PosegenError(Exception):
    """Root of all errors raised by :mod:`posegen`."""


class UnsupportedJointError(PosegenError):
    """A joint of the robot model has a type we cannot express symbolically.

    Attributes:
        joint_name: Name of the joint in the Pinocchio model.
        shortname: Pinocchio type of the joint, e.g. ``"JointModelSpherical"``.
    """

    def __init__(self, joint_name: str, shortname: str) -> None:
        self.joint_name = joint_name
        self.shortname = shortname
        super().__init__(
            f"Joint '{joint_name}' has unsupported type {shortname}; "
            "supported types are JointModelFreeFlyer, JointModelR{X,Y,Z}, "
            "JointModelRevoluteUnaligned, JointModelRUB{X,Y,Z}, "
            "JointModelRevoluteUnboundedUnaligned, JointModelP{X,Y,Z} and "
            "JointModelPrismaticUnaligned"
        )


class UnknownFrameError(PosegenError, KeyError):
    """A frame name or index is not in the robot model.

    Attributes:
        name: The requested frame name (or index).
        valid: All valid frame names of the model, in model order.
        close: The valid names closest to ``name`` (possibly empty).
    """

    def __init__(self, name: str | int, valid: Sequence[str]) -> None:
        self.name = name
        self.valid = list(valid)
        self.close = (
            difflib.get_close_matches(str(name), self.valid, n=5, cutoff=0.5)
            if isinstance(name, str)
            else []
        )
        hint = (
            f"did you mean {', '.join(repr(c) for c in self.close)}?"
            if self.close
            else f"valid frames are {_listing(self.valid)}"
        )
        super().__init__(f"Unknown frame {name!r}: {hint}")

    def __str__(self) -> str:
        # KeyError.__str__ would repr() the message and add quotes.
        return str(self.args[0])


class InvalidInputError(PosegenError, _RegionInputError):
    """A user-supplied value is malformed (wrong shape, out of range...).

    The same error as :class:`robust_region.exceptions.InvalidInputError`
    (it is caught by either package's handlers), rooted in
    :class:`PosegenError`.

    Attributes:
        field: Name of the offending argument (e.g. ``"forces"``).
        value: The offending value.
        reason: What is wrong with it.
    """


def _listing(names: Sequence[str], limit: int = 20) -> str:
    """Comma-separated names, truncated after ``limit`` entries."""
    shown = ", ".join(repr(n) for n in names[:limit])
    more = len(names) - limit
    return shown + (f", ... ({more} more)" if more > 0 else "")


class PostureSolveError(PosegenError):
    """IPOPT did not return a valid posture.

    Attributes:
        status: IPOPT ``return_status``, e.g.
            ``"Infeasible_Problem_Detected"``, or our own reason
            (``"Mesh_Penetration"``, ``"Collision_Active_Set_Not_Converged"``).
        iterations: Iterations done.
        worst_group: Constraint group with the largest violation at the
            returned point (e.g. ``"contact"``), or None if none is violated.
        violations: Largest violation of every group (scaled NLP units).
        details: ``(group, largest violation, where)`` of every violated
            group, worst first (``where`` names the contact, pair, joint
            or obstacle of the worst row).
        relaxation: From the elastic re-solve (when it ran): the slack
            each group needed to become feasible (NLP units); the groups
            with a positive slack must be relaxed. None if not run.
    """

    def __init__(
        self,
        status: str,
        iterations: int,
        worst_group: str | None,
        violations: dict[str, float],
        details: Sequence[tuple[str, float, str]] = (),
        relaxation: dict[str, float] | None = None,
    ) -> None:
        self.status = status
        self.iterations = iterations
        self.worst_group = worst_group
        self.violations = dict(violations)
        self.details = list(details)
        self.relaxation = None if relaxation is None else dict(relaxation)
        #: The posture problem of the failed solve (with its active set),
        #: when known.
        self.problem: Any = None
        #: The last iterate (decision vector of ``problem``), when known.
        self.x: Any = None
        if self.details:
            worst = "violated: " + "; ".join(
                f"{group} {value:.3g} at {where}"
                for group, value, where in self.details
            )
        elif worst_group is not None:
            worst = (
                f"worst violated group {worst_group!r} "
                f"({self.violations.get(worst_group, float('nan')):.3g})"
            )
        else:
            worst = "no constraint violated"
        message = (
            f"Posture solve failed with status {status} after {iterations} "
            f"iterations; {worst}"
        )
        if self.relaxation is not None:
            needed = [
                f"{group} ({value:.3g})"
                for group, value in sorted(
                    self.relaxation.items(), key=lambda item: -item[1]
                )
                if value > 0
            ]
            message += (
                "; elastic re-solve: feasible only by relaxing "
                + ", ".join(needed)
                if needed
                else "; elastic re-solve: feasible without relaxing any "
                "group (a better start may solve it)"
            )
        super().__init__(message)


class ScenarioError(PosegenError, ValueError):
    """A scenario document is malformed.

    Attributes:
        key: Path of the offending key, e.g. ``"contacts[1].surface"``.
        reason: What is wrong with it.
    """

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"scenario key {key!r}: {reason}")


class ViewerError(PosegenError):
    """The MeshCat viewer failed: server start-up, export or a request.

    The message says which step failed and, for a server that did not
    start, ends with the server's error output.
    """


class DemoError(PosegenError):
    """The demo cannot run: a missing piece of the pipeline or a scenario.

    Attributes:
        step: What the demo was doing (e.g. ``"compare talos_feet"``).
    """

    def __init__(self, step: str, reason: str) -> None:
        self.step = step
        super().__init__(f"demo step {step!r} failed: {reason}")
