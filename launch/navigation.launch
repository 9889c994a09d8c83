<launch>
  <!-- Subgoal navigation as in the paper's move_base experiment: perception (obstacle and
       clearing clouds) + move_base (costmaps from the clouds and a 1.0 m laser) + rviz.
       Give subgoals with rviz's "2D Nav Goal" tool (PoseStamped on /move_base_simple/goal).
       For a robot (or a bag): this file never sets /use_sim_time; a simulator's launch file does
       (sim.launch), and sim_navigation.launch joins the two. -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="rgb" default="camera/rgb/image_raw" doc="RGB image topic"/>
  <arg name="depth" default="camera/depth_registered/image_raw" doc="registered depth topic (16UC1 mm or 32FC1 m)"/>
  <arg name="camera_info" default="camera/rgb/camera_info" doc="camera_info of the RGB image"/>
  <arg name="scan" default="scan" doc="laser scan topic"/>
  <arg name="odom" default="odom" doc="odometry topic"/>
  <arg name="cmd_vel" default="cmd_vel" doc="velocity command output"/>
  <arg name="obstacle_cloud" default="obstacle_cloud" doc="obstacle cloud between perception and move_base"/>
  <arg name="clearing_cloud" default="clearing_cloud" doc="clearing cloud between perception and move_base"/>
  <arg name="map_frame" default="odom" doc="fixed frame of the voxel map and the costmaps"/>
  <arg name="base_frame" default="base_link" doc="robot base frame"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline"/>
  <arg name="device" default="cpu" doc="torch device for the network"/>
  <arg name="runtime" default="" doc="network runtime: auto, eager or aoti (trav_nav bundle-compile); empty: config/perception.yaml's"/>
  <arg name="threads" default="" doc="torch CPU threads of the network (0: torch's default); empty: config/perception.yaml's"/>
  <arg name="rviz" default="true" doc="start rviz with config/trav_nav.rviz"/>
  <arg name="optional_move_base" default="false" doc="true: idle with a warning where move_base is not installed"/>

  <include file="$(find trav_nav)/launch/perception.launch">
    <arg name="bundle" value="$(arg bundle)"/>
    <arg name="rgb" value="$(arg rgb)"/>
    <arg name="depth" value="$(arg depth)"/>
    <arg name="camera_info" value="$(arg camera_info)"/>
    <arg name="obstacle_cloud" value="$(arg obstacle_cloud)"/>
    <arg name="clearing_cloud" value="$(arg clearing_cloud)"/>
    <arg name="map_frame" value="$(arg map_frame)"/>
    <arg name="geometry_only" value="$(arg geometry_only)"/>
    <arg name="device" value="$(arg device)"/>
    <arg name="runtime" value="$(arg runtime)"/>
    <arg name="threads" value="$(arg threads)"/>
  </include>

  <include file="$(find trav_nav)/launch/move_base.launch">
    <arg name="obstacle_cloud" value="$(arg obstacle_cloud)"/>
    <arg name="clearing_cloud" value="$(arg clearing_cloud)"/>
    <arg name="scan" value="$(arg scan)"/>
    <arg name="odom" value="$(arg odom)"/>
    <arg name="cmd_vel" value="$(arg cmd_vel)"/>
    <arg name="odom_frame" value="$(arg map_frame)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="optional" value="$(arg optional_move_base)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find trav_nav)/config/trav_nav.rviz"/>
</launch>
