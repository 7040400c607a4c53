"""Shared test settings: a hypothesis profile that suits CI's two cores, and helpers."""

import contextlib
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
    """Tolerance of "exact up to the storage precision" for positions rebuilt from the layers.

    Per coordinate: the float32 elevation (≈ 6e-8 relative, so 2e-7·|p|) and the int16 column
    residual (a step of r/65534, carried out along the ray from the robot by the factor
    (D − h)/D ≤ |p| / D, D ≥ 1 m here: so 1e-5·r·(1 + |p|)), |p| the point's distance in metres;
    in z also one step of the int8 row residual, r/254 (half a step of rounding, a whole one at
    a cell edge, where it is clamped inside; a fixed error, set at insert: a
    height never changes under planar motion, so no move adds to it).
    """
    dist = np.linalg.norm(points, axis=-1, keepdims=True)
    tol = 1e-5 * resolution * (1.0 + dist) + 2e-7 * (np.abs(points) + dist)
    tol[..., 2] += resolution / 254.0
    return tol


@pytest.fixture
def default_config():
    from baywindow import Config

    return Config()


@contextlib.contextmanager
def virtual_can_pair(channel: str):
    """Two canopen networks on one python-can ``virtual`` channel: ``(drive_net, host_net)``,
    disconnected afterwards."""
    import canopen

    drive_net, host_net = canopen.Network(), canopen.Network()
    drive_net.connect(interface="virtual", channel=channel)
    host_net.connect(interface="virtual", channel=channel)
    try:
        yield drive_net, host_net
    finally:
        host_net.disconnect()
        drive_net.disconnect()
