# Planners used by move_base_params.yaml. A small differential-drive robot, slow speeds as in
# the paper (0.1 m/s forward motion experiment), narrow straight paths between plant rows.
NavfnROS:
  allow_unknown: true         # plan through cells not seen yet (the path behind the leaves); the global
                              # costmap tracks unknown, so such a cell costs 253 against 50 for seen floor
  default_tolerance: 0.2      # [m]
  visualize_potential: false

DWAPlannerROS:
  # Velocity limits (differential drive: no y motion)
  max_vel_x: 0.2              # [m/s]
  min_vel_x: 0.0              # [m/s] never backwards into unseen space
  max_vel_y: 0.0
  min_vel_y: 0.0
  max_vel_trans: 0.2          # [m/s]
  min_vel_trans: 0.08         # [m/s] every trajectory moves: turning radius >= 0.08 / 0.4 = 0.2 m
  max_vel_theta: 0.4          # [rad/s] (0.6 with min_vel_trans 0.05: arcs of 0.1 m radius turned the
                              # robot 90 deg in the path and into a pipe, house 1 path 0)
  min_vel_theta: 1.0          # [rad/s] > max_vel_theta: no turning on the spot. Between pipes 0.29 m
                              # from the body, turning round for a detour hit them (corners reach 0.39 m)
  acc_lim_x: 0.5              # [m/s^2]
  acc_lim_y: 0.0
  acc_lim_theta: 1.5          # [rad/s^2]
  acc_lim_trans: 0.5          # [m/s^2]
  # Goal tolerance
  xy_goal_tolerance: 0.2      # [m]
  yaw_goal_tolerance: 3.2     # [rad] subgoals on a straight path: any heading
  latch_xy_goal_tolerance: true
  # Forward simulation
  sim_time: 2.0               # [s]
  sim_granularity: 0.025      # [m]
  vx_samples: 8
  vy_samples: 1
  vth_samples: 20
  controller_frequency: 5.0   # [Hz] as move_base
  # Trajectory scoring
  path_distance_bias: 32.0
  goal_distance_bias: 20.0
  occdist_scale: 0.02
  forward_point_distance: 0.3 # [m]
  stop_time_buffer: 0.2       # [s]
  scaling_speed: 0.25         # [m/s]
  max_scaling_factor: 0.2
  oscillation_reset_dist: 0.05  # [m]
  publish_traj_pc: false
  publish_cost_grid_pc: false
