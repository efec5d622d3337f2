"""Shared fixtures of the test suite."""

from __future__ import annotations

import numpy as np
import pytest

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
