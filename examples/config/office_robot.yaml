# A realistic robot to start from: base_link 10 cm above the floor (the wheel axles), the URG-04LX
# 35 cm above base_link (45 cm above the floor), tipped on its side and swept by the motor in
# V_WINDOW at the dissertation's 6.67 s per turn; 10 cm local and global maps; free space from
# each scan's vertical fan; integration after every scan (a driving robot). This is what the
# `office` scenario runs (baywindow.sim.experiments.office_robot_config). Measure your own robot:
# base_height and the sensor's mount are the two values a wrong map most often comes from.
# Load with baywindow.Config.from_yaml(path). Keys not given take the defaults.

local_map:
  map_resolution: 0.1       # metres
  map_distance: 4.0         # metres from base_link to the front pane
  map_elevation: 1.0        # metres: height of the panes' centre row in base_link
  width: 3.0
  length: 3.0

global_map:
  map_resolution: 0.1       # metres
  base_height: 0.10         # metres: base_link above the floor
  obstacle_threshold: 0.1   # metres: higher is an obstacle
  ceiling_threshold: 1.0    # metres: the robot's height; higher goes to the ceiling map
  drop_threshold: 0.1       # metres: deeper is a drop
  clearing: rays
  integrate_every: 0.0      # seconds: every scan
  obstacle_memory: 1.0      # seconds: the window re-asserts what it still holds every scan

motor:
  mode: V_WINDOW            # sweeps ±66.1° with this window
  turn_time: 6.67           # seconds per output turn (the dissertation's)

sensor:
  mount_x: 0.0
  mount_y: 0.0
  mount_z: 0.35             # metres above base_link
  mounting: vertical
