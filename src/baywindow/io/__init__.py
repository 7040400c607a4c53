"""Files in and out: lossless map files, map-server occupancy maps, point clouds (PCD, PLY),
ROS bags (:mod:`baywindow.io.bag`, optional extra ``ros``) and pictures
(:mod:`baywindow.io.plot`, optional extra ``plot``)."""

from .mapfile import MapFileError, load_map, maps_equal, save_map
from .mapserver import (
           FREE_THRESH,
           OCCUPIED_THRESH,
           MapServerError,
           export_map_server,
           read_map_server,
           write_map_server,
)
from .pointcloud import map_points, write_pcd, write_ply

__all__ = ["FREE_THRESH", "OCCUPIED_THRESH", "MapFileError", "MapServerError",
           "export_map_server", "load_map",
           "map_points", "maps_equal", "read_map_server", "save_map", "write_map_server",
           "write_pcd", "write_ply"]
