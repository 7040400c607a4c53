"""Shared test settings: a hypothesis profile that suits CI's two cores, and helpers."""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=60, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("deep", max_examples=400, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.data_too_large])
# HYPOTHESIS_PROFILE=deep for a longer search than CI's
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def float_tol(resolution: float, points: np.ndarray) -> np.ndarray:
    """Tolerance of "exact up to float precision" for positions rebuilt from the layers.

    Per coordinate: the float32 elevation (≈ 6e-8 relative, so 2e-7·|p|) and the int16 column
    residual (a step of r/65534, carried out along the ray from the robot by the factor
    (D − h)/D ≤ |p| / D, D ≥ 1 m here: so 1e-5·r·(1 + |p|)), |p| the point's distance in metres.
    """
    dist = np.linalg.norm(points, axis=-1, keepdims=True)
    return 1e-5 * resolution * (1.0 + dist) + 2e-7 * (np.abs(points) + dist)


@pytest.fixture
def default_config():
    from baywindow import Config

    return Config()
