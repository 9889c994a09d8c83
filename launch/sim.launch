<launch>
  <!-- The simulated greenhouse (trav_nav.ros.greenhouse_sim): RGB-D camera, laser, odom, tf, /clock.
       Every node started with this launch file (and any other in the same master) uses sim time. -->
  <arg name="seed" default="0"/>
  <arg name="greenhouse" default="A"/>         <!-- A or B -->
  <arg name="num_paths" default="3"/>
  <arg name="path_length" default="7.5"/>      <!-- [m] each path, 1-50 -->
  <arg name="width" default="320"/>            <!-- image size [px] -->
  <arg name="height" default="240"/>
  <arg name="camera_rate" default="5.0"/>      <!-- [Hz] -->
  <arg name="scan_rate" default="10.0"/>       <!-- [Hz] -->
  <arg name="real_time_factor" default="1.0"/> <!-- 0: as fast as possible -->
  <arg name="start_path" default="0"/>
  <arg name="start_offset" default="-0.8"/>    <!-- [m] along the path; negative: on the headland -->
  <arg name="path_coverage" default="-1.0"/>   <!-- 0..1; < 0: the variant's default -->
  <arg name="obstacles" default="[]"/>         <!-- YAML list, e.g. "[{kind: post, x: 3.0, y: 0.0}]" -->
  <arg name="unseen_objects" default="[]"/>    <!-- objects no training saw (trav_nav.sim.unseen), YAML list,
                                                     e.g. "[{kind: pole, x: 2.5, y: 0.0, radius: 0.04, rgba: [0.3, 0.8, 0.2, 1]}]" -->
  <arg name="look_seed" default="-1"/>         <!-- another look of the house; < 0: the default look -->
  <arg name="noise" default="true"/>

  <param name="/use_sim_time" value="true"/>
  <node pkg="trav_nav" type="greenhouse_sim" name="greenhouse_sim" output="screen" required="true">
    <param name="seed" value="$(arg seed)"/>
    <param name="greenhouse" value="$(arg greenhouse)"/>
    <param name="num_paths" value="$(arg num_paths)"/>
    <param name="path_length" value="$(arg path_length)"/>
    <param name="width" value="$(arg width)"/>
    <param name="height" value="$(arg height)"/>
    <param name="camera_rate" value="$(arg camera_rate)"/>
    <param name="scan_rate" value="$(arg scan_rate)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="start_path" value="$(arg start_path)"/>
    <param name="start_offset" value="$(arg start_offset)"/>
    <param name="path_coverage" value="$(arg path_coverage)"/>
    <rosparam param="obstacles" subst_value="true">$(arg obstacles)</rosparam>
    <rosparam param="unseen_objects" subst_value="true">$(arg unseen_objects)</rosparam>
    <param name="look_seed" value="$(arg look_seed)"/>
    <param name="noise" value="$(arg noise)"/>
  </node>
</launch>
