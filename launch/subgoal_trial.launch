<launch>
  <!-- One trial of the subgoal navigation experiment (trav_nav.experiments.subgoal_trials runs many):
       sim_navigation.launch + the subgoal_trial node, which sends the subgoals on
       /move_base_simple/goal as rviz's 2D Nav Goal does, writes its result to `result` and ends
       the launch (required). By hand:
         roslaunch trav_nav subgoal_trial.launch subgoals:="[[1.7, 0.0], [4.2, 0.0], [7.0, 0.0]]" result:=/tmp/trial.json -->
  <arg name="bundle" default="" doc="model bundle file (empty: the package's models/trav_nav_default.bundle)"/>
  <arg name="geometry_only" default="false" doc="true: the geometry-only baseline"/>
  <arg name="greenhouse" default="A" doc="greenhouse variant (date) A or B"/>
  <arg name="seed" default="2" doc="house layout and sensor-noise seed (the default bundle was trained on house 0)"/>
  <arg name="start_path" default="0" doc="path the robot starts on"/>
  <arg name="start_offset" default="-0.8" doc="start along the path [m]"/>
  <arg name="obstacles" default="[]" doc="extra obstacles, YAML list"/>
  <arg name="real_time_factor" default="1.0" doc="sim seconds per wall second"/>
  <arg name="subgoals" doc="YAML list of [x, y] in the simulator's world frame"/>
  <arg name="goal_tolerance" default="0.3" doc="[m]"/>
  <arg name="stuck_time" default="40.0" doc="[s] sim time without progress -> intervention, then stuck"/>
  <arg name="timeout" default="300.0" doc="[s] sim time for the trial"/>
  <arg name="kill_time" default="-1.0" doc="[s] kill the perception node this long after the first goal (negative: never)"/>
  <arg name="result" doc="JSON output file"/>
  <arg name="rviz" default="false" doc="start rviz"/>

  <include file="$(find trav_nav)/launch/sim_navigation.launch">
    <arg name="bundle" value="$(arg bundle)"/>
    <arg name="geometry_only" value="$(arg geometry_only)"/>
    <arg name="greenhouse" value="$(arg greenhouse)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="start_path" value="$(arg start_path)"/>
    <arg name="start_offset" value="$(arg start_offset)"/>
    <arg name="obstacles" value="$(arg obstacles)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="rviz" value="$(arg rviz)"/>
  </include>

  <node pkg="trav_nav" type="subgoal_trial" name="subgoal_trial" output="screen" required="true">
    <rosparam param="subgoals" subst_value="true">$(arg subgoals)</rosparam>
    <param name="goal_tolerance" value="$(arg goal_tolerance)"/>
    <param name="stuck_time" value="$(arg stuck_time)"/>
    <param name="timeout" value="$(arg timeout)"/>
    <param name="kill_time" value="$(arg kill_time)"/>
    <param name="result" value="$(arg result)"/>
  </node>
</launch>
