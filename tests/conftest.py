"""Shared fixtures of the test suite."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from robust_region.examples import flat_feet_stance, paper_stance


@pytest.fixture(scope="session")
def paper():
    """The paper's 3-contact stance."""
    return paper_stance()


@pytest.fixture(scope="session")
def flat_feet():
    """Two flat feet on the ground."""
    return flat_feet_stance()


@pytest.fixture
def rng():
    """A seeded random generator."""
    return np.random.default_rng(20180201)


# Property tests are derandomized so that CI runs are reproducible; set
# HYPOTHESIS_PROFILE=explore to search new examples during development.
settings.register_profile("default", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
