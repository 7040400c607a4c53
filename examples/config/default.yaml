# baywindow default configuration: the parameters of dissertation section 4.2
# plus what the design adds (compensation, max_range, merge_within, obstacle_threshold, base_height,
# sensor mount). Load with baywindow.Config.from_yaml(path).

# Scan → point cloud conversion. The maps take points in base_link only.
converter:
  scan_frame: base_link

# The sliding bay window (dissertation 4.2, /local_map). Metres.
local_map:
  map_distance: 4.0
  map_elevation: 1.0
  map_angle: 0.75
  map_resolution: 0.1
  width: 3.0
  length: 3.0
  error_compensation: true
  compensation: transform
  max_range: 30.0
  merge_within: 1.5      # resolutions; 0: closest wins only (the dissertation)

# The global floor and ceiling maps (dissertation 4.2, /global_map). Metres.
global_map:
  map_resolution: 0.2
  ceiling_threshold: 1.0
  ceiling_height: 2.0
  width: 20.0
  length: 20.0
  obstacle_threshold: 0.1
  base_height: 0.0

# The sweep motor (/motor). Angles in DEGREES, as in the dissertation's file.
motor:
  mode: V_WINDOW
  ang_max: 90.0
  ang_min: -90.0
  turn_time: 6.67
  acceleration: 180.0

# Where the laser sits on the robot (base_link), metres; vertical or horizontal.
sensor:
  mount_x: 0.0
  mount_y: 0.0
  mount_z: 0.0
  mounting: vertical
