# costmap_2d parameters shared by the local and the global costmap (move_base.launch loads this
# file into both namespaces). Units: metres, seconds.
#
# costmap_2d defaults that would silently break us (navigation noetic-devel, ObstacleLayer):
# data_type defaults to PointCloud (not PointCloud2) and clearing defaults to false, so both are
# written out on every source. A cloud that holds only obstacles never clears a cell whose
# obstacle has become free (rays are traced only to returned points), hence the clearing cloud
# of traversable-plant and ground voxels. expected_update_rate is a *period* in seconds; the
# perception node publishes both clouds every cycle (even when empty), so a stalled perception
# node makes move_base stop with "Sensor data is out of date".

# The simulated robot's rectangular body (trav_nav.sim: 0.6 m x 0.5 m), base_link at its centre.
footprint: [[0.3, 0.25], [0.3, -0.25], [-0.3, -0.25], [-0.3, 0.25]]
footprint_padding: 0.02
robot_base_frame: base_link
transform_tolerance: 0.5      # [s] tf may lag this much (perception runs a few Hz on a CPU)

obstacle_layer:
  enabled: true
  combination_method: 1       # max with the layers below
  track_unknown_space: false  # unseen cells are free: the planner may plan into the path ahead
  footprint_clearing_enabled: true
  observation_sources: obstacle_cloud clearing_cloud scan

  # Obstacle points of the semantic voxel map (everything but traversable plant), published in
  # the camera frame so rays start at the camera. Ground voxels are in this cloud too; the
  # height window drops them (and everything above the robot).
  obstacle_cloud:
    topic: obstacle_cloud
    data_type: PointCloud2
    marking: true
    clearing: true
    min_obstacle_height: 0.1  # [m] above the ground voxels' centroids
    max_obstacle_height: 1.0  # [m] robot height + margin: what hangs higher never touches it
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

inflation_layer:
  enabled: true
  inflation_radius: 0.35      # [m] paths between rows are narrow: keep the gradient short
  cost_scaling_factor: 8.0    # [1/m]
