<launch>
  <!-- The paper's first navigation experiment on a robot: perception + the forward safety
       controller (constant 0.1 m/s; stops for obstacle points in a box in front of the robot,
       for a stale obstacle cloud and for missing tf). Remap the topics to your robot's.
       /use_sim_time is left alone: sim.launch sets it for the simulator (demo.launch). -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="rgb" default="camera/rgb/image_raw" doc="RGB image topic"/>
  <arg name="depth" default="camera/depth_registered/image_raw" doc="registered depth topic (16UC1 mm or 32FC1 m)"/>
  <arg name="camera_info" default="camera/rgb/camera_info" doc="camera_info of the RGB image"/>
  <arg name="obstacle_cloud" default="obstacle_cloud" doc="obstacle cloud between perception and the controller"/>
  <arg name="clearing_cloud" default="clearing_cloud" doc="clearing cloud of the perception node"/>
  <arg name="cmd_vel" default="cmd_vel" doc="velocity command output (geometry_msgs/Twist)"/>
  <arg name="map_frame" default="odom" doc="fixed frame of the voxel map"/>
  <arg name="base_frame" default="base_link" doc="frame of the safety box"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline (all voxels are obstacles)"/>
  <arg name="speed" default="0.1" doc="forward speed [m/s]"/>
  <arg name="device" default="cpu" doc="torch device for the network"/>
  <arg name="runtime" default="" doc="network runtime: auto, eager or aoti (trav_nav bundle-compile); empty: config/perception.yaml's"/>
  <arg name="threads" default="" doc="torch CPU threads of the network (0: torch's default); empty: config/perception.yaml's"/>
  <arg name="safety_params" default="$(find trav_nav)/config/safety_controller.yaml" doc="safety controller parameters"/>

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

  <node pkg="trav_nav" type="safety_controller" name="safety_controller" output="screen">
    <rosparam file="$(arg safety_params)" command="load"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="safety/speed" value="$(arg speed)"/>
    <remap from="obstacle_cloud" to="$(arg obstacle_cloud)"/>
    <remap from="cmd_vel" to="$(arg cmd_vel)"/>
  </node>
</launch>
