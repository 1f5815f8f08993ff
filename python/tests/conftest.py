"""Shared fixtures: a seeded random generator and the repository's root."""
import math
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


def lwa3_dh():
    """The LWA3's DH table (thesis Table 3.1) as DQ Robotics takes it:
    theta, d, a, alpha, joint type (0 = revolute)."""
    return np.array(
        [
            [0.0] * 7,
            [0.3, 0.0, 0.328, 0.0, 0.2765, 0.0, 0.1793],
            [0.0] * 7,
            [-math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, 0.0],
            [0.0] * 7,
        ]
    )
