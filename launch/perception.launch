<launch>
  <!-- The perception node: RGB-D + camera_info + tf -> semantic voxel map -> obstacle_cloud,
       clearing_cloud (for move_base / the safety controller), map_cloud, segmentation and
       traversability images (for rviz). Parameters: config/perception.yaml; args override. -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="rgb" default="camera/rgb/image_raw" doc="RGB image topic (sensor_msgs/Image)"/>
  <arg name="depth" default="camera/depth_registered/image_raw" doc="registered depth topic (16UC1 mm or 32FC1 m)"/>
  <arg name="camera_info" default="camera/rgb/camera_info" doc="camera_info of the RGB image"/>
  <arg name="obstacle_cloud" default="obstacle_cloud" doc="output: obstacle cloud (PointCloud2)"/>
  <arg name="clearing_cloud" default="clearing_cloud" doc="output: clearing cloud (PointCloud2)"/>
  <arg name="map_cloud" default="map_cloud" doc="output: coloured voxel cloud for rviz (PointCloud2)"/>
  <arg name="segmentation" default="segmentation" doc="output: colourised segmentation image"/>
  <arg name="traversability" default="traversability" doc="output: traversability image (32FC1)"/>
  <arg name="map_frame" default="odom" doc="fixed frame of the voxel map"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline (all voxels are obstacles)"/>
  <arg name="threshold" default="" doc="P(traversable) above which a plant voxel is free; negative = the bundle's pixel threshold (paper: 0.75); empty: config/perception.yaml's"/>
  <arg name="device" default="cpu" doc="torch device: cpu or cuda"/>
  <arg name="runtime" default="" doc="network runtime: auto, eager or aoti (trav_nav bundle-compile); empty: config/perception.yaml's"/>
  <arg name="threads" default="" doc="torch CPU threads of the network (0: torch's default); empty: config/perception.yaml's"/>
  <arg name="params" default="$(find trav_nav)/config/perception.yaml" doc="parameter file"/>
  <arg name="node_name" default="perception_node" doc="node name"/>
  <arg name="output" default="screen" doc="node output: screen or log"/>

  <node pkg="trav_nav" type="perception_node" name="$(arg node_name)" output="$(arg output)" required="false">
    <rosparam file="$(arg params)" command="load"/>
    <param name="bundle" value="$(arg bundle)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="voxel_map/geometry_only" value="$(arg geometry_only)"/>
    <param if="$(eval arg('threshold') != '')" name="threshold" value="$(arg threshold)"/>
    <param name="device" value="$(arg device)"/>
    <param if="$(eval arg('runtime') != '')" name="runtime" value="$(arg runtime)"/>
    <param if="$(eval arg('threads') != '')" name="threads" value="$(arg threads)" type="int"/>
    <remap from="rgb/image_raw" to="$(arg rgb)"/>
    <remap from="depth_registered/image_raw" to="$(arg depth)"/>
    <remap from="rgb/camera_info" to="$(arg camera_info)"/>
    <remap from="obstacle_cloud" to="$(arg obstacle_cloud)"/>
    <remap from="clearing_cloud" to="$(arg clearing_cloud)"/>
    <remap from="map_cloud" to="$(arg map_cloud)"/>
    <remap from="segmentation" to="$(arg segmentation)"/>
    <remap from="traversability" to="$(arg traversability)"/>
  </node>
</launch>
