# baywindow default configuration: the parameters of the dissertation's section 4.2, plus
# what baywindow adds (compensation, gap_repair, max_range, merge_within, obstacle_threshold,
# drop_threshold, base_height, clearing, integrate_every, obstacle_memory, the sensor mount).
#
# Load it with baywindow.Config.from_yaml("this-file.yaml"); baywindow.Config.default() loads
# the copy installed with the package; `baywindow config --write my_robot.yaml` writes this
# file for you to edit. Lengths are metres, times seconds; only the motor's angles are degrees.
# A missing key takes the value shown here; an unknown key is an error.
#
# !!! SET THE SENSOR MOUNT (section sensor, at the end) FOR YOUR ROBOT !!!
# The defaults put the laser at the origin of base_link (mount_z: 0, on the floor), as the
# dissertation's list has it. With the wrong mount every height in the maps is off.

# Scan → point cloud conversion. The maps take points in base_link only.
converter:
  scan_frame: base_link

# The sliding bay window: three vertical grids (panes) in front of the robot.
local_map:
  map_distance: 4.0         # metres from base_link to the front pane
  map_elevation: 1.0        # metres: height of the panes' centres above base_link
  map_angle: 0.75           # a FRACTION of 90°, not metres: the side panes turn by 67.5°
  map_resolution: 0.1       # metres: cell size
  width: 3.0                # metres: width of each pane
  length: 3.0               # metres: height of each pane
  error_compensation: true  # keep each cell's rounding residuals (exact points, no drift)
  compensation: transform   # motion compensation: transform (exact) or shift (whole cells)
  gap_repair: true          # transform only: fill the one-column gaps a move opens
  max_range: 30.0           # metres: farther points are dropped (wild reflections)
  merge_within: 1.5         # resolutions: readings this close are averaged; 0: closest wins

# The global floor and ceiling maps and the occupancy grid (in the odometry frame).
global_map:
  map_resolution: 0.2       # metres: cell size
  ceiling_threshold: 1.0    # metres above the floor from which a point is ceiling (robot height)
  ceiling_height: 2.0       # metres: base of the ceiling map above the floor
  width: null               # metres along x: an optional bound; null: the map grows with
  length: null              #   what is seen (tiles of 32 x 32 cells); metres along y
  obstacle_threshold: 0.1   # metres: a floor higher than this is an obstacle
  base_height: 0.0          # metres: height of base_link above the floor
  integrate_every: 0.5      # seconds between two folds of the local map into the global map;
                            # a MOVING robot clears much more floor with 0 (every scan)
  drop_threshold: 0.1       # metres: a floor this far below the floor's plane is a drop (occupied)
  obstacle_memory: 5.0      # seconds without a hit before a ray may clear an obstacle's cell
  clearing: rays            # free space from each scan's vertical fan; "window": the bay
                            # window's field of view (horizontal mountings always use it)

# The sweep motor. Angles in DEGREES, as in the dissertation's file.
# The sweep range follows the mode and the local map, not ang_min/ang_max:
#   V_WINDOW ±66.1° (sensor vertical, the bay window's outer edges with the values above),
#   H_WINDOW −32.5° to +7.8° (sensor horizontal, the front pane seen from mount_z 0),
#   OMNI 0° to 360°, SET ang_min to ang_max.
motor:
  mode: V_WINDOW            # V_WINDOW, H_WINDOW, OMNI or SET
  ang_max: 90.0             # degrees; used in mode SET ONLY
  ang_min: -90.0            # degrees; used in mode SET ONLY
  turn_time: 6.67           # seconds per output turn at the profile velocity
  acceleration: 180.0       # degrees/s² of the output shaft

# Where the laser's optical centre sits on the robot, in base_link, metres.
# !!! The defaults (0, 0, 0) are the dissertation's: MEASURE YOUR ROBOT. A sensor 40 cm above
# base_link is mount_z: 0.4 (not 40). examples/config/office_robot.yaml is a real robot's file.
sensor:
  mount_x: 0.0              # metres forward of base_link
  mount_y: 0.0              # metres to the left
  mount_z: 0.0              # metres up (0: at base_link's origin, on the floor!)
  mounting: vertical        # vertical (V_WINDOW, OMNI, SET) or horizontal (H_WINDOW)
