# Global costmap: no prior map (the greenhouse is explored as the robot drives), so a fixed
# window in odom around the start pose, built from the same sensors as the local costmap.
# With a localisation system (map -> odom), set global_frame: map and add a static layer.
global_costmap:
  global_frame: odom
  robot_base_frame: base_link
  rolling_window: false
  track_unknown_space: true   # unseen cells are NO_INFORMATION, which navfn (allow_unknown) costs
                              # 253 a cell against 50 for a seen free one: it plans into the unseen
                              # path ahead rather than detouring through the unseen plant rows
  width: 24.0                 # [m] covers a 7.5 m path and the rows around it
  height: 24.0                # [m]
  origin_x: -12.0             # [m] start pose at the centre
  origin_y: -12.0             # [m]
  resolution: 0.05            # [m/cell]
  update_frequency: 2.0       # [Hz]
  publish_frequency: 1.0      # [Hz]
  plugins:
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: low_obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
