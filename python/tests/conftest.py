"""Shared fixtures: a seeded random generator and the repository's root."""
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture
def rng():
    return np.random.default_rng(20261224)


@pytest.fixture
def root():
    return ROOT
