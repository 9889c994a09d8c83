# move_base: global planner navfn, local planner DWA (planner_params.yaml). Subgoals come from
# rviz's 2D Nav Goal tool (geometry_msgs/PoseStamped on /move_base_simple/goal).
base_global_planner: navfn/NavfnROS
base_local_planner: dwa_local_planner/DWAPlannerROS
controller_frequency: 5.0     # [Hz]
planner_frequency: 0.2        # [Hz] replan every 5 s (and whenever DWA fails): leaves freed by the map
                              # open the straight path again; a faster rate makes the plan flip between
                              # the path and detours through the rows while the map decides
controller_patience: 15.0     # [s] DWA may find no path while the map is still deciding on leaves
planner_patience: 10.0        # [s]
oscillation_timeout: 30.0     # [s] less than oscillation_distance in this long: run the recoveries
                              # (0 = never: a pinned robot kept its goal ACTIVE for ever)
oscillation_distance: 0.2     # [m]
max_planning_retries: 5       # then the recoveries, then ABORTED
shutdown_costmaps: false
recovery_behavior_enabled: true
clearing_rotation_allowed: false  # no rotating in place between plant rows (pipes 0.29 m from the body)

# Recoveries: clear obstacle_layer (default layer_names is [obstacles], which we do not have: the
# defaults cleared nothing). Conservative first (beyond 1.5 m from the robot), then down to the
# robot's own square. Never low_obstacle_layer: it is the only memory of the pipes beside the
# robot (0.57 m from the path centre); with it cleared (e.g. by the operator's clear_costmaps) a
# robot turning on the spot would no longer know the pipes beside it. No rotate recovery.
recovery_behaviors:
  - {name: conservative_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
  - {name: aggressive_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
conservative_reset:
  reset_distance: 3.0         # [m] side of the square around the robot that is kept
  layer_names: [obstacle_layer]
aggressive_reset:
  reset_distance: 1.0         # [m] keeps the cells under and right beside the body
  layer_names: [obstacle_layer]
