# Local costmap: a rolling window around the robot in the odometry frame (REP-105).
local_costmap:
  global_frame: odom
  robot_base_frame: base_link
  rolling_window: true
  width: 4.0                  # [m]
  height: 4.0                 # [m]
  resolution: 0.05            # [m/cell]
  update_frequency: 5.0       # [Hz]
  publish_frequency: 2.0      # [Hz]
  plugins:
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
