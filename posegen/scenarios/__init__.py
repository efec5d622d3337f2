"""Scenario files shipped with posegen (section IX pairs and more).

The JSON files of this folder are package data, so they are found in an
installed wheel as in the source tree; the command line accepts their
bare names wherever it takes a scenario file::

    posegen solve talos_feet_hand --robust --out R.json

=====================  ==================================================
``talos_feet``         both feet, the right one on a 0.15 m step
``talos_feet_hand``    both feet and the right hand on a wall
``talos_foot_hand``    the left foot and the right hand on a table edge
``talos_squeeze_box``  both feet and two palms squeezing a box
``talos_bar_grasp``    both feet and both grippers grasping a rail at 1 m
``g1_feet_palm``       g1: both feet and the right palm on a table
``romeo_step_hand``    romeo: a foot on a 0.1 m step, the left palm on a
                       wall
=====================  ==================================================
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ["scenario_file", "scenario_path", "shipped_scenarios"]


def shipped_scenarios() -> tuple[str, ...]:
    """Names of the shipped scenarios, sorted."""
    folder = resources.files(__name__)
    return tuple(
        sorted(
            entry.name.removesuffix(".json")
            for entry in folder.iterdir()
            if entry.name.endswith(".json")
        )
    )


def scenario_path(name: str) -> Path:
    """Path of a shipped scenario file.

    Args:
        name: A name of :func:`shipped_scenarios`, with or without
            ``.json``.

    Raises:
        KeyError: Unknown name (the message lists the shipped ones).
    """
    stem = name.removesuffix(".json")
    if stem not in shipped_scenarios():
        raise KeyError(
            f"no shipped scenario {name!r}; shipped: "
            f"{', '.join(shipped_scenarios())}"
        )
    return Path(str(resources.files(__name__) / f"{stem}.json"))


def scenario_file(path: str | os.PathLike[str]) -> Path:
    """A scenario path as given, or the shipped scenario of that name.

    ``path`` is returned unchanged when it exists or has a folder part; a
    bare shipped name (e.g. ``talos_feet``) that is no file of the
    current folder is the shipped file.
    """
    given = Path(path)
    if given.exists() or given.parent != Path("."):
        return given
    try:
        return scenario_path(given.name)
    except KeyError:
        return given
