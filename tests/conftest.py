"""Shared test settings: a hypothesis profile that suits CI's two cores, and helpers."""

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=60, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile("ci")


def float_tol(resolution: float, points: np.ndarray) -> np.ndarray:
    """Tolerance of "exact up to float precision" for positions rebuilt from the layers:
    float32 elevation (≈ 6e-8 relative) and int16 residuals (r/131068)."""
    return 1e-5 * resolution + 2e-7 * np.abs(points)


@pytest.fixture
def default_config():
    from baywindow import Config

    return Config()
