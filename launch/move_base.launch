<launch>
  <!-- move_base fed by the perception node's obstacle and clearing clouds and the laser scan.
       The same common costmap parameters go into both costmaps; topics and frames are args.
       optional:=true starts move_base through trav_nav's run_if_installed wrapper, which logs a
       warning and idles where move_base is not installed instead of failing (move_base.test then skips).
       filter_scan:=true (default) puts scan_filter between the laser and the costmaps. -->
  <arg name="obstacle_cloud" default="obstacle_cloud" doc="obstacle cloud of the perception node (PointCloud2)"/>
  <arg name="clearing_cloud" default="clearing_cloud" doc="clearing cloud of the perception node (PointCloud2)"/>
  <arg name="scan" default="scan" doc="laser scan (LaserScan)"/>
  <arg name="odom" default="odom" doc="odometry (nav_msgs/Odometry)"/>
  <arg name="cmd_vel" default="cmd_vel" doc="velocity command output (Twist)"/>
  <arg name="goal" default="/move_base_simple/goal" doc="subgoals (PoseStamped), e.g. rviz 2D Nav Goal"/>
  <arg name="odom_frame" default="odom" doc="global frame of both costmaps"/>
  <arg name="base_frame" default="base_link" doc="robot base frame"/>
  <arg name="optional" default="false" doc="true: skip with a warning when move_base is not installed"/>
  <arg name="filter_scan" default="true" doc="true: the laser source reads scan_filter's output (no returns on traversable plants)"/>

  <arg name="cfg" value="$(find trav_nav)/config"/>
  <arg name="costmap_scan" value="$(eval 'scan_filtered' if arg('filter_scan') else arg('scan'))"/>

  <!-- Leaves hanging into the laser plane would be marked lethal by the 1.0 m laser source:
       drop laser returns on cells the semantic map saw as traversable plant. -->
  <node if="$(arg filter_scan)" pkg="trav_nav" type="scan_filter" name="scan_filter" output="screen">
    <rosparam file="$(arg cfg)/scan_filter.yaml" command="load"/>
    <param name="fixed_frame" value="$(arg odom_frame)"/>
    <remap from="scan" to="$(arg scan)"/>
    <remap from="obstacle_cloud" to="$(arg obstacle_cloud)"/>
    <remap from="clearing_cloud" to="$(arg clearing_cloud)"/>
  </node>

  <group>
    <remap from="obstacle_cloud" to="$(arg obstacle_cloud)"/>
    <remap from="clearing_cloud" to="$(arg clearing_cloud)"/>
    <remap from="scan" to="$(arg costmap_scan)"/>
    <remap from="odom" to="$(arg odom)"/>
    <remap from="cmd_vel" to="$(arg cmd_vel)"/>
    <remap from="move_base_simple/goal" to="$(arg goal)"/>

    <node unless="$(arg optional)" pkg="move_base" type="move_base" name="move_base" output="screen" respawn="false">
      <rosparam file="$(arg cfg)/costmap_common_params.yaml" command="load" ns="global_costmap"/>
      <rosparam file="$(arg cfg)/costmap_common_params.yaml" command="load" ns="local_costmap"/>
      <rosparam file="$(arg cfg)/local_costmap_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/global_costmap_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/move_base_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/planner_params.yaml" command="load"/>
      <param name="global_costmap/global_frame" value="$(arg odom_frame)"/>
      <param name="local_costmap/global_frame" value="$(arg odom_frame)"/>
      <param name="global_costmap/robot_base_frame" value="$(arg base_frame)"/>
      <param name="local_costmap/robot_base_frame" value="$(arg base_frame)"/>
    </node>

    <node if="$(arg optional)" pkg="trav_nav" type="run_if_installed" name="move_base" args="move_base move_base" output="screen" respawn="false">
      <rosparam file="$(arg cfg)/costmap_common_params.yaml" command="load" ns="global_costmap"/>
      <rosparam file="$(arg cfg)/costmap_common_params.yaml" command="load" ns="local_costmap"/>
      <rosparam file="$(arg cfg)/local_costmap_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/global_costmap_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/move_base_params.yaml" command="load"/>
      <rosparam file="$(arg cfg)/planner_params.yaml" command="load"/>
      <param name="global_costmap/global_frame" value="$(arg odom_frame)"/>
      <param name="local_costmap/global_frame" value="$(arg odom_frame)"/>
      <param name="global_costmap/robot_base_frame" value="$(arg base_frame)"/>
      <param name="local_costmap/robot_base_frame" value="$(arg base_frame)"/>
    </node>
  </group>
</launch>
