<launch>
  <!-- Subgoal navigation in the simulated greenhouse (the paper's second navigation experiment):
       greenhouse_sim (sets /use_sim_time) + perception_node + scan_filter + move_base, rviz optional.
         roslaunch trav_nav sim_navigation.launch rviz:=true
       then give subgoals with rviz's "2D Nav Goal" tool (fixed frame odom). Baseline:
         roslaunch trav_nav sim_navigation.launch geometry_only:=true
       A post behind the leaves:
         roslaunch trav_nav sim_navigation.launch obstacles:="[{kind: post, x: 3.6, y: 0.0}]" -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline"/>
  <arg name="threshold" default="" doc="P(traversable) above which a plant voxel is free (empty: config/perception.yaml's)"/>
  <arg name="greenhouse" default="A" doc="greenhouse variant (date) A or B"/>
  <arg name="seed" default="0" doc="house layout and sensor-noise seed"/>
  <arg name="start_path" default="0" doc="path the robot starts on"/>
  <arg name="start_offset" default="-0.8" doc="start along the path [m] (negative: on the headland)"/>
  <arg name="obstacles" default="[]" doc="extra obstacles, YAML list"/>
  <arg name="real_time_factor" default="1.0" doc="sim seconds per wall second"/>
  <arg name="camera_rate" default="5.0" doc="RGB-D rate [Hz]"/>
  <arg name="device" default="cpu" doc="torch device for the network"/>
  <arg name="runtime" default="" doc="network runtime: auto, eager or aoti (trav_nav bundle-compile); empty: config/perception.yaml's"/>
  <arg name="threads" default="" doc="torch CPU threads of the network (0: torch's default); empty: config/perception.yaml's"/>
  <arg name="filter_scan" default="true" doc="true: the laser source reads scan_filter's output"/>
  <arg name="rviz" default="false" doc="start rviz with config/trav_nav.rviz"/>

  <include file="$(find trav_nav)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="greenhouse" value="$(arg greenhouse)"/>
    <arg name="start_path" value="$(arg start_path)"/>
    <arg name="start_offset" value="$(arg start_offset)"/>
    <arg name="obstacles" value="$(arg obstacles)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="camera_rate" value="$(arg camera_rate)"/>
  </include>

  <include file="$(find trav_nav)/launch/perception.launch">
    <arg name="bundle" value="$(arg bundle)"/>
    <arg name="geometry_only" value="$(arg geometry_only)"/>
    <arg name="threshold" value="$(arg threshold)"/>
    <arg name="device" value="$(arg device)"/>
    <arg name="runtime" value="$(arg runtime)"/>
    <arg name="threads" value="$(arg threads)"/>
  </include>

  <include file="$(find trav_nav)/launch/move_base.launch">
    <arg name="filter_scan" value="$(arg filter_scan)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find trav_nav)/config/trav_nav.rviz"/>
</launch>
