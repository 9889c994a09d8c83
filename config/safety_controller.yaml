# Forward safety controller (trav_nav.ros.safety_controller); keys == SafetyControllerParams fields,
# the mapping `safety` == trav_nav.control.safety.SafetyConfig fields (on the server: ~safety/speed, ...).
# The paper's first navigation experiment: constant 0.1 m/s forward, stop for obstacle points in front.
base_frame: base_link     # frame of the safety box
rate: 20.0                # cmd_vel publishing rate [Hz] (a timer: the watchdog runs when clouds stop)
tf_timeout: 0.05          # wait for the cloud -> base_frame transform at most [s]
safety:                   # the controller (SafetyConfig)
  speed: 0.1              # forward speed while driving [m/s]
  x_min: 0.2              # safety box in base_frame [m]; x forward from the robot centre
  x_max: 0.8              # 0.5 m ahead of the body's front edge (0.3 m): stopping margin
  y_min: -0.3             # right side [m] (body half width 0.25 m + margin)
  y_max: 0.3              # left side [m]
  z_min: 0.1              # bottom of the box [m]; ground voxels (centroids near 0) never block
  z_max: 1.0              # top of the box [m] (above the robot's highest part, camera at 0.7 m)
  min_points: 3           # obstacle points inside the box that block [-]
  cloud_timeout: 0.5      # newest obstacle cloud older than this -> fail-safe stop [s]
  holdoff: 1.0            # box clear this long before the robot resumes [s]
