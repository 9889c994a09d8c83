# move_base: global planner navfn, local planner DWA (planner_params.yaml). Subgoals come from
# rviz's 2D Nav Goal tool (geometry_msgs/PoseStamped on /move_base_simple/goal).
base_global_planner: navfn/NavfnROS
base_local_planner: dwa_local_planner/DWAPlannerROS
controller_frequency: 5.0     # [Hz]
planner_frequency: 1.0        # [Hz] replan while driving: leaves are cleared as the map learns
controller_patience: 10.0     # [s]
planner_patience: 5.0         # [s]
oscillation_timeout: 0.0      # [s] 0 = off (the robot drives slowly through leaves)
oscillation_distance: 0.2     # [m]
max_planning_retries: -1
shutdown_costmaps: false
recovery_behavior_enabled: true
clearing_rotation_allowed: false  # no rotating in place between plant rows
conservative_reset_dist: 3.0  # [m]
