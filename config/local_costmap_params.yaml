# Local costmap: a rolling window around the robot in the odometry frame (REP-105).
local_costmap:
  global_frame: odom
  robot_base_frame: base_link
  rolling_window: true
  track_unknown_space: false  # DWA treats NO_INFORMATION under the footprint as a collision; the
                              # camera does not see the first metre, so unknown would block it
  width: 4.0                  # [m]
  height: 4.0                 # [m]
  resolution: 0.05            # [m/cell]
  update_frequency: 5.0       # [Hz]
  publish_frequency: 2.0      # [Hz]
  plugins:
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: low_obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
