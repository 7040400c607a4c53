"""A ROS 2 node that maps with baywindow: scans and the sweep motor's joint in, maps out.

    python examples/ros2_node.py --ros-args -p joint_name:=sweep_motor

**Needs a ROS 2 install** (``rclpy``, ``tf2_ros``, ``sensor_msgs``, ``nav_msgs``; the
``GridMap`` output also ``grid_map_msgs``) and ``pip install "baywindow[ros]"``. It is thin
glue, and it is **not tested** here (no ROS 2 in CI): every conversion it makes is a function
of :mod:`baywindow.ros`, tested on rosbags' message types (``tests/test_ros_msgs.py``). rclpy's
messages go to and from those types through their CDR bytes, so the node never converts a
field itself.

* subscribes to ``/scan`` (``sensor_msgs/LaserScan``) and ``/joint_states``
  (``sensor_msgs/JointState``, the joint ``joint_name``);
* looks up ``odom → base_link`` in tf at each scan's first and last beam;
* publishes ``/map`` (``nav_msgs/OccupancyGrid``) and, if ``grid_map_msgs`` is installed,
  ``/grid_map`` (``grid_map_msgs/GridMap``, layers ``floor`` and ``ceiling``) every
  ``publish_period`` seconds.
"""

from __future__ import annotations

import math
from collections import deque

import rclpy
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time
from sensor_msgs.msg import JointState, LaserScan
from tf2_ros import Buffer, TransformException, TransformListener

from baywindow import Config, Mapper, Pose2D, ros
from baywindow.motion import value_on_track


def to_rosbags(msg, typename: str):
    """An rclpy message as the rosbags message that :mod:`baywindow.ros` converts."""
    return ros.typestore().deserialize_cdr(serialize_message(msg), typename)


def to_rclpy(msg, cls):
    """A rosbags message (from :mod:`baywindow.ros`) as an rclpy message of class ``cls``."""
    return deserialize_message(ros.serialize(msg), cls)


class BaywindowNode(Node):
    def __init__(self) -> None:
        super().__init__("baywindow")
        self.declare_parameter("config", "")
        self.declare_parameter("joint_name", "sweep_motor")
        self.declare_parameter("publish_period", 1.0)
        path = self.get_parameter("config").value
        self.mapper = Mapper(Config.from_yaml(path) if path else Config())
        self.joint = self.get_parameter("joint_name").value
        self.angles: deque[tuple[float, float]] = deque(maxlen=200)
        self.tf = Buffer()
        self.tf_listener = TransformListener(self.tf, self)
        self.create_subscription(JointState, "/joint_states", self.on_joints, 50)
        self.create_subscription(LaserScan, "/scan", self.on_scan, 10)
        self.map_pub = self.create_publisher(OccupancyGrid, "/map", 1)
        try:
            from grid_map_msgs.msg import GridMap
        except ImportError:
            self.get_logger().warning("grid_map_msgs is not installed: no /grid_map")
            self.grid_map_cls = None
        else:
            self.grid_map_cls = GridMap
            self.grid_map_pub = self.create_publisher(GridMap, "/grid_map", 1)
        self.create_timer(float(self.get_parameter("publish_period").value), self.publish_maps)

    def on_joints(self, msg: JointState) -> None:
        if self.joint in msg.name:
            k = list(msg.name).index(self.joint)
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            self.angles.append((t, float(msg.position[k])))

    def odom_pose(self, t: float) -> Pose2D | None:
        try:
            tr = self.tf.lookup_transform("odom", "base_link", Time(nanoseconds=int(t * 1e9)))
        except TransformException as exc:
            self.get_logger().warning(f"no odom → base_link at {t:.3f}: {exc}",
                                      throttle_duration_sec=5.0)
            return None
        q = tr.transform.rotation
        return Pose2D(tr.transform.translation.x, tr.transform.translation.y,
                      2.0 * math.atan2(q.z, q.w))

    def on_scan(self, msg: LaserScan) -> None:
        scan = ros.laser_scan_from_msg(to_rosbags(msg, "sensor_msgs/msg/LaserScan"))
        if not self.angles:
            return
        t1 = scan.stamp + (len(scan) - 1) * scan.time_increment
        ts = [t for t, _ in self.angles]
        vs = [a for _, a in self.angles]
        o0, o1 = self.odom_pose(scan.stamp), self.odom_pose(t1)
        if o0 is None or o1 is None:
            return
        self.mapper.process(scan, (value_on_track(scan.stamp, ts, vs),
                                   value_on_track(t1, ts, vs)), o0, o1)

    def publish_maps(self) -> None:
        if self.mapper.scans == 0:
            return
        stamp = self.get_clock().now().nanoseconds * 1e-9
        g = self.mapper.global_map
        self.map_pub.publish(to_rclpy(ros.occupancy_grid_msg(g, stamp=stamp), OccupancyGrid))
        if self.grid_map_cls is not None:
            self.grid_map_pub.publish(to_rclpy(ros.grid_map_msg(g, stamp=stamp),
                                               self.grid_map_cls))


def main() -> None:
    rclpy.init()
    node = BaywindowNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
