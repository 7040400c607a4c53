"""Files in and out: map-server occupancy maps and pictures (more to come, see the README)."""

from .mapserver import FREE_THRESH, OCCUPIED_THRESH, write_map_server

__all__ = ["FREE_THRESH", "OCCUPIED_THRESH", "write_map_server"]
