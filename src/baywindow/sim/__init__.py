"""The simulator: scenes with a numba ray caster, a URG-04LX on the sweep motor, a robot on a
path with odometry, ground truth, and the dissertation's experiments scored against it."""

from .scene import Scene, building, closed_room, open_place, person, table
from .simulator import URG04LX, Frame, Path, Simulation

__all__ = ["URG04LX", "Frame", "Path", "Scene", "Simulation", "building", "closed_room",
           "open_place", "person", "table"]
