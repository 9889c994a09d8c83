<launch>
  <!-- The closed-loop forward-motion demo with ROS: simulated greenhouse + perception + the
       forward safety controller (the paper's first navigation experiment), rviz optional.
       roslaunch trav_nav demo.launch rviz:=true
       roslaunch trav_nav demo.launch geometry_only:=true     (the baseline: stops at the leaves)
       roslaunch trav_nav demo.launch obstacles:="[{kind: post, x: 3.0, y: 0.0}]"  (stops before it) -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline"/>
  <arg name="greenhouse" default="A" doc="greenhouse variant A or B"/>
  <arg name="seed" default="0" doc="house layout and sensor-noise seed"/>
  <arg name="obstacles" default="[]" doc="extra obstacles, YAML list"/>
  <arg name="unseen_objects" default="[]" doc="objects no training saw (trav_nav.sim.unseen), YAML list"/>
  <arg name="look_seed" default="-1" doc="another look of the house; negative: the default look"/>
  <arg name="start_offset" default="-0.8" doc="start along the path [m]"/>
  <arg name="real_time_factor" default="1.0" doc="sim seconds per wall second"/>
  <arg name="camera_rate" default="5.0" doc="RGB-D rate [Hz]"/>
  <arg name="speed" default="0.1" doc="forward speed [m/s]"/>
  <arg name="device" default="cpu" doc="torch device for the network"/>
  <arg name="runtime" default="" doc="network runtime: auto, eager or aoti (trav_nav bundle-compile); empty: config/perception.yaml's"/>
  <arg name="threads" default="" doc="torch CPU threads of the network (0: torch's default); empty: config/perception.yaml's"/>
  <arg name="rviz" default="false" doc="start rviz with config/trav_nav.rviz"/>

  <include file="$(find trav_nav)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="greenhouse" value="$(arg greenhouse)"/>
    <arg name="obstacles" value="$(arg obstacles)"/>
    <arg name="unseen_objects" value="$(arg unseen_objects)"/>
    <arg name="look_seed" value="$(arg look_seed)"/>
    <arg name="start_offset" value="$(arg start_offset)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="camera_rate" value="$(arg camera_rate)"/>
  </include>

  <include file="$(find trav_nav)/launch/forward_motion.launch">
    <arg name="bundle" value="$(arg bundle)"/>
    <arg name="geometry_only" value="$(arg geometry_only)"/>
    <arg name="speed" value="$(arg speed)"/>
    <arg name="device" value="$(arg device)"/>
    <arg name="runtime" value="$(arg runtime)"/>
    <arg name="threads" value="$(arg threads)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find trav_nav)/config/trav_nav.rviz"/>
</launch>
