"""Shared fixtures of the gait tests: a shortened gait keeps every test fast."""

import numpy as np
import pytest

from evopolctl.gait.params import GaitParams
from evopolctl.policy import SplinePolicy


@pytest.fixture
def short_params() -> GaitParams:
    """Table 1 walking phases with shortened waits and two walk cycles (about 6 s)."""
    return GaitParams(wait_1=0.2, initialization=0.3, wait_2=0.5, wait_end=0.3, n_cycles=2)


@pytest.fixture
def wavy_policy() -> SplinePolicy:
    """A cyclic policy using most of the height range, two bounces per cycle."""
    return SplinePolicy(np.array([0.5, 0.9, 0.2, 0.8, 0.1, 0.5]), cyclic=True)
