"""Robot files from the optional ``robot_descriptions`` package.

`robot_descriptions <https://github.com/robot-descriptions/robot_descriptions.py>`_
exposes each robot as a module, ``robot_descriptions.<name>_description``,
which downloads the robot's repository on first import and provides its
paths: ``URDF_PATH``, ``PACKAGE_PATH`` and ``REPOSITORY_PATH`` (some
modules only have an MJCF model, no ``URDF_PATH``). The package
directories given to Pinocchio are the ones of
``robot_descriptions.loaders.pinocchio``: the package and repository
paths, their parent directories, and the URDF's directory.

The package is imported lazily, only when a description asks for it, so
it stays optional.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import NamedTuple

from .exceptions import InvalidRobotDescriptionError, MissingDependencyError

#: Prefix of the :func:`robots.load_robot` strings naming a module.
PREFIX = "robot_descriptions:"

#: Name of the optional distribution (and of its top-level package).
PACKAGE = "robot_descriptions"


class ModulePaths(NamedTuple):
    """Paths provided by a ``robot_descriptions`` module.

    Attributes:
        urdf: The URDF file.
        srdf: The SRDF file when the module has an ``SRDF_PATH``, else None.
        package_dirs: Directories ``package://`` URIs are looked up in.
    """

    urdf: Path
    srdf: Path | None
    package_dirs: tuple[Path, ...]


def module_paths(module_name: str, source: str | None = None) -> ModulePaths:
    """Import a ``robot_descriptions`` module and read its paths.

    Args:
        module_name: Module name, e.g. ``"icub_description"``.
        source: Description file naming the module, for error messages.

    Returns:
        The module's URDF, SRDF and package directories.

    Raises:
        MissingDependencyError: If ``robot_descriptions`` is not installed.
        InvalidRobotDescriptionError: If the module does not exist or has no
            URDF (key ``"robot_descriptions"``).
    """
    try:
        importlib.import_module(PACKAGE)
    except ModuleNotFoundError as exn:
        if exn.name != PACKAGE:
            raise
        raise MissingDependencyError(
            PACKAGE, f"Robot description module {module_name!r}"
        ) from exn
    qualified = f"{PACKAGE}.{module_name}"
    try:
        module = importlib.import_module(qualified)
    except ModuleNotFoundError as exn:
        if exn.name != qualified:
            raise
        raise InvalidRobotDescriptionError(
            "robot_descriptions",
            module_name,
            "the name of a robot_descriptions module, e.g. 'icub_description'",
            source,
        ) from exn
    urdf = getattr(module, "URDF_PATH", None)
    if not isinstance(urdf, (str, Path)):
        raise InvalidRobotDescriptionError(
            "robot_descriptions",
            module_name,
            "a robot_descriptions module with a URDF_PATH (this one has "
            "none, e.g. an MJCF-only model)",
            source,
        )
    urdf_path = Path(urdf)
    srdf = getattr(module, "SRDF_PATH", None)
    roots = [
        Path(value)
        for value in (
            getattr(module, "PACKAGE_PATH", None),
            getattr(module, "REPOSITORY_PATH", None),
        )
        if isinstance(value, (str, Path))
    ]
    directories = roots + [root.parent for root in roots]
    directories.append(urdf_path.parent)
    unique = tuple(dict.fromkeys(directories))
    return ModulePaths(
        urdf=urdf_path,
        srdf=None if srdf is None else Path(srdf),
        package_dirs=unique,
    )
