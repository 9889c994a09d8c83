# costmap_2d parameters shared by the local and the global costmap (move_base.launch loads this
# file into both namespaces). Units: metres, seconds. Each value was chosen by measurement with
# the real move_base 1.17.3 in the simulated greenhouse (README, "Subgoal navigation").
#
# costmap_2d defaults that would silently break us (navigation noetic-devel, ObstacleLayer):
# data_type defaults to PointCloud (not PointCloud2) and clearing defaults to false, so both are
# written out on every source. A cloud that holds only obstacles never clears a cell whose
# obstacle has become free (rays are traced only to returned points), hence the clearing cloud
# of traversable-plant and ground voxels. expected_update_rate is a *period* in seconds; the
# perception node publishes both clouds every cycle (even when empty), so a stalled perception
# node makes move_base stop with "Sensor data is out of date".
#
# The layers are named in move_base_params.yaml's recovery behaviours (layer_names): a rename
# here must be made there too, or the recoveries clear nothing.

# The simulated robot's rectangular body (trav_nav.sim: 0.6 m x 0.5 m), base_link at its centre.
footprint: [[0.3, 0.25], [0.3, -0.25], [-0.3, -0.25], [-0.3, 0.25]]
footprint_padding: 0.02       # [m] padded body 0.64 x 0.54: circumscribed radius 0.42, inscribed 0.27
robot_base_frame: base_link
transform_tolerance: 0.5      # [s] tf may lag this much (perception runs a few Hz on a CPU)

obstacle_layer:
  enabled: true
  combination_method: 1       # max with the layers below
  footprint_clearing_enabled: true
  observation_sources: obstacle_cloud clearing_cloud scan

  # Obstacle points of the semantic voxel map (everything but traversable plant), published in
  # the camera frame so rays start at the camera. Ground voxels are in this cloud too; the
  # height window drops them, and everything above the robot's body.
  obstacle_cloud:
    topic: obstacle_cloud
    data_type: PointCloud2
    marking: true
    clearing: true
    min_obstacle_height: 0.1  # [m] above the ground voxels' centroids (floor voxels: z < 0.05)
    max_obstacle_height: 0.6  # [m] the body's top is at 0.54 m: leaves higher up never touch it, so they must not block the path
    obstacle_range: 3.0       # [m] mark up to (the voxel map is local, a few metres)
    raytrace_range: 3.5       # [m] clear up to
    expected_update_rate: 1.0 # [s] period; perception publishes every cycle (target 0.1-0.2 s)
    observation_persistence: 0.0
    inf_is_valid: false

  # Free voxels (traversable plant + ground) for ray-tracing only: clears the cells of leaves
  # that were marked before the map judged them traversable.
  clearing_cloud:
    topic: clearing_cloud
    data_type: PointCloud2
    marking: false
    clearing: true
    min_obstacle_height: -0.5 # [m] <= 0 so that ground points (z ~ 0) are kept for clearing
    max_obstacle_height: 2.0  # [m]
    obstacle_range: 3.0       # [m] (unused: marking is off)
    raytrace_range: 3.5       # [m]
    expected_update_rate: 1.0 # [s]
    observation_persistence: 0.0
    inf_is_valid: false

  # 2D laser (UTM-30LX-like): covers the camera's blind spot near the robot. As in the paper,
  # it marks only within 1.0 m; it clears further. +Inf = no return = free ray (REP-117).
  scan:
    topic: scan
    data_type: LaserScan
    marking: true
    clearing: true
    min_obstacle_height: 0.0  # [m]
    max_obstacle_height: 2.0  # [m]
    obstacle_range: 1.0       # [m] the paper's LRF limit
    raytrace_range: 3.0       # [m] > obstacle_range
    inf_is_valid: true
    expected_update_rate: 0.5 # [s] the laser publishes at 10-40 Hz
    observation_persistence: 0.0

# Floor-level structure (heating pipes at z 0.09-0.15 m, their supports, hoses on reels): below
# the laser plane (0.3 m) and, beside the robot, in the camera's blind spot (the camera sees the
# floor from about 1 m ahead). In obstacle_layer the laser's 2D rays (270 deg, at 0.3 m) pass over
# the pipes beside the robot and clear their cells, so a pipe beside the robot vanished from the
# costmap. This layer marks what the camera saw in the floor band and clears only along the
# camera's own rays (+-35 deg ahead of it): a pipe cell beside or behind the robot stays marked
# until the footprint covers it, a recovery clears the layer, or the window rolls past it; a
# cell in view is cleared and re-marked from the current clouds every update.
low_obstacle_layer:
  enabled: true
  combination_method: 1
  footprint_clearing_enabled: true
  observation_sources: low_obstacle_cloud low_clearing_cloud
  low_obstacle_cloud:
    topic: obstacle_cloud
    data_type: PointCloud2
    marking: true
    clearing: false
    # The band holds the heating pipes' voxel centroids and lies above the floor's and soil's
    # (z < 0.05 m); few leaf voxels in the path fall in it (bench/bench_floor_band.py measures it).
    min_obstacle_height: 0.07 # [m]
    max_obstacle_height: 0.2  # [m] the pipes' tops (0.146) + a voxel's centroid spread
    obstacle_range: 2.5       # [m]
    raytrace_range: 3.0       # [m] (unused: clearing is off)
    expected_update_rate: 1.0 # [s]
    observation_persistence: 0.0
    inf_is_valid: false
  low_clearing_cloud:
    topic: clearing_cloud
    data_type: PointCloud2
    marking: false
    clearing: true
    min_obstacle_height: -0.5 # [m]
    max_obstacle_height: 2.0  # [m]
    obstacle_range: 3.0       # [m] (unused: marking is off)
    raytrace_range: 3.5       # [m]
    expected_update_rate: 1.0 # [s]
    observation_persistence: 0.0
    inf_is_valid: false

inflation_layer:
  enabled: true
  inflation_radius: 0.55      # [m] > circumscribed radius 0.42; between pipes 1.14 m apart the
                              # cost is lowest on the centre line, where the robot may turn in place
  cost_scaling_factor: 10.0   # [1/m] centre line of a path between pipes: cost ~15 of 252
