"""Planar poses, rigid transforms and the geometry of the bay window's panes.

Frames follow ROS REP-103 (x forward, y left, z up, metres, radians). A pose in the plane is
``Pose2D(x, y, yaw)``; the motion between two odometry poses is ``prev⁻¹ ∘ curr`` expressed in
the previous ``base_link``, and a static point ``p`` of the old ``base_link`` is at
``R(−Δyaw)·(p − Δt)`` in the new one (:meth:`Pose2D.inverse_transform_points`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .config import LocalMapConfig, unit_warning

__all__ = ["PANE_NAMES", "Pane", "Pose2D", "bay_window_panes", "between_floats", "cells_per_side",
           "compose_floats", "wrap_angle"]

#: The panes in strip order: column index grows counter-clockwise seen from above.
PANE_NAMES = ("right", "front", "left")


def wrap_angle(angle: float) -> float:
    """Wrap an angle to ``[−π, π)``, radians."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def cells_per_side(extent: float, resolution: float) -> int:
    """Cells along one side of a grid: ``round(extent / resolution) + 1`` (dissertation table 4).

    The extra cell puts a cell centre on both edges: 3 m at 10 cm is 31 cells.
    """
    return round(extent / resolution) + 1


@dataclass(frozen=True)
class Pose2D:
    """A rigid transform of the plane: translation ``(x, y)`` metres, rotation ``yaw`` radians.

    ``pose_a_b`` maps coordinates in frame ``b`` to frame ``a``: ``p_a = R(yaw)·p_b + t``.
    A ``yaw`` beyond ±2π draws a :class:`~baywindow.UnitWarning` (degrees?), once per process.

    Examples
    --------
    >>> a = Pose2D(1.0, 0.0, math.pi / 2)
    >>> b = a.compose(Pose2D(1.0, 0.0, 0.0))
    >>> round(b.x, 12), round(b.y, 12)
    (1.0, 1.0)
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating
                                                         | np.integer):
                raise TypeError(f"Pose2D.{name} = {value!r}: expected a number")
            if not math.isfinite(value):
                raise ValueError(f"Pose2D.{name} = {value!r}: must be finite")
            object.__setattr__(self, name, float(value))
        if abs(self.yaw) > 2.0 * math.pi + 1e-9:
            unit_warning(f"Pose2D.yaw = {self.yaw!r}: radians are expected; beyond 2π it looks "
                         f"like degrees ({math.radians(self.yaw):.4g} rad if it is)",
                         cause="pose-yaw", stacklevel=4)

    def compose(self, other: Pose2D) -> Pose2D:
        """``self ∘ other``: apply ``other`` first, then ``self``."""
        return _derived(*compose_floats(self, other))

    def inverse(self) -> Pose2D:
        """The inverse transform, so that ``p.compose(p.inverse())`` is the identity."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return _derived(-(c * self.x + s * self.y), s * self.x - c * self.y,
                        wrap_angle(-self.yaw))

    @staticmethod
    def between(pose_prev: Pose2D, pose_curr: Pose2D) -> Pose2D:
        """The relative motion ``prev⁻¹ ∘ curr``, expressed in the previous frame."""
        return _derived(*between_floats(pose_prev, pose_curr))

    def as_matrix(self) -> np.ndarray:
        """The 3 × 3 homogeneous matrix of the transform."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    def transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map ``(N, 2)`` or ``(N, 3)`` points through the transform (``z`` unchanged); a new
        float64 array."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] < 2:
            raise ValueError(f"points have shape {pts.shape}: expected (N, 2) or (N, 3)")
        out = np.empty(pts.shape)
        _transform(pts, math.cos(self.yaw), math.sin(self.yaw), self.x, self.y, out)
        return out

    def inverse_transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map points through the inverse transform: ``R(−yaw)·(p − t)`` (``z`` unchanged).

        With ``self`` the robot's motion ``delta``, this is where a static point of the old
        ``base_link`` is in the new one.
        """
        return self.inverse().transform_points(points)


def compose_floats(a: Pose2D, b: Pose2D) -> tuple[float, float, float]:
    """``a.compose(b)`` as ``(x, y, yaw)`` floats, without making a :class:`Pose2D` (the
    Mapper's per-scan arithmetic); :meth:`Pose2D.compose` is built on it."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.yaw + b.yaw)


def between_floats(a: Pose2D, b: Pose2D) -> tuple[float, float, float]:
    """``Pose2D.between(a, b)`` (``a.inverse().compose(b)``) as floats, by the same
    operations; :meth:`Pose2D.between` is built on it. Of checked poses (within 10⁸ m):
    always finite."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    ix, iy, iyaw = -(c * a.x + s * a.y), s * a.x - c * a.y, wrap_angle(-a.yaw)
    c, s = math.cos(iyaw), math.sin(iyaw)
    return ix + c * b.x - s * b.y, iy + s * b.x + c * b.y, wrap_angle(iyaw + b.yaw)


def _derived(x: float, y: float, yaw: float) -> Pose2D:
    """``Pose2D(x, y, yaw)`` for floats computed from poses, with ``yaw`` wrapped: only the
    finiteness check (a microsecond less; a non-finite value gets the full constructor's
    error)."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
        return Pose2D(x, y, yaw)
    p = object.__new__(Pose2D)
    d = p.__dict__
    d["x"] = x
    d["y"] = y
    d["yaw"] = yaw
    return p


@njit(cache=True)
def _transform(points, c, s, x, y, out):
    """``out`` = ``points`` rotated by (``c``, ``s``) = (cos, sin) of the yaw and moved by
    ``(x, y)``; the columns after the second copied."""
    for k in range(points.shape[0]):
        px = points[k, 0]
        py = points[k, 1]
        out[k, 0] = c * px - s * py + x
        out[k, 1] = s * px + c * py + y
        for d in range(2, points.shape[1]):
            out[k, d] = points[k, d]


@dataclass(frozen=True)
class Pane:
    """One vertical grid of the bay window, in ``base_link`` (docs/design.md).

    Attributes
    ----------
    name : str
        ``"right"``, ``"front"`` or ``"left"``.
    index : int
        Position in the strip (0 right, 1 front, 2 left).
    origin : ndarray, shape (3,)
        Centre ``o`` of the pane, metres.
    col_axis : ndarray, shape (3,)
        Unit horizontal vector ``u`` along which the column index grows (counter-clockwise
        seen from above).
    normal : ndarray, shape (3,)
        Unit horizontal inward normal ``n`` (towards the robot); elevation ``h = n·(p − o)``.
    edge_lo, edge_hi : ndarray, shape (2,)
        Horizontal positions of the pane's two outer vertical edges (the outer sides of its
        first and last columns), in increasing azimuth. The pane's sector is the set of
        azimuths between them, seen from the ``base_link`` origin.
    """

    name: str
    index: int
    origin: np.ndarray
    col_axis: np.ndarray
    normal: np.ndarray
    edge_lo: np.ndarray
    edge_hi: np.ndarray

    @property
    def azimuth_lo(self) -> float:
        """Azimuth of the sector's clockwise edge, radians."""
        return math.atan2(self.edge_lo[1], self.edge_lo[0])

    @property
    def azimuth_hi(self) -> float:
        """Azimuth of the sector's counter-clockwise edge, radians."""
        return math.atan2(self.edge_hi[1], self.edge_hi[0])


def bay_window_panes(config: LocalMapConfig) -> tuple[Pane, Pane, Pane]:
    """The three panes (right, front, left) of the bay window described by ``config``.

    Front: centre ``(d, 0, e)``, ``u = (0, 1, 0)``, ``n = (−1, 0, 0)``. Left: hinged on the
    front pane's left edge ``(d, W/2)``, running along ``h = (−sin α, cos α, 0)``, centre
    ``(d, W/2, e) + (W/2)·h``, ``u = h``, ``n = (−cos α, −sin α, 0)``. Right: the mirror image in
    ``y``, with ``u`` pointing towards its hinge so the strip runs counter-clockwise.
    """
    d, e, w, r = config.map_distance, config.map_elevation, config.width, config.map_resolution
    alpha = config.angle_rad
    sa, ca = math.sin(alpha), math.cos(alpha)
    cols = cells_per_side(w, r)
    half_extent = cols * r / 2.0  # centre to the outer side of the edge column

    def pane(name: str, index: int, origin: tuple[float, float, float],
             col_axis: tuple[float, float, float], normal: tuple[float, float, float]) -> Pane:
        o = np.array(origin, dtype=np.float64)
        u = np.array(col_axis, dtype=np.float64)
        n = np.array(normal, dtype=np.float64)
        lo = o[:2] - half_extent * u[:2]
        hi = o[:2] + half_extent * u[:2]
        for a in (o, u, n, lo, hi):
            a.flags.writeable = False
        return Pane(name, index, o, u, n, lo, hi)

    left = pane("left", 2, (d - 0.5 * w * sa, 0.5 * w + 0.5 * w * ca, e), (-sa, ca, 0.0),
                (-ca, -sa, 0.0))
    front = pane("front", 1, (d, 0.0, e), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))
    right = pane("right", 0, (d - 0.5 * w * sa, -0.5 * w - 0.5 * w * ca, e), (sa, ca, 0.0),
                 (-ca, sa, 0.0))
    return right, front, left
