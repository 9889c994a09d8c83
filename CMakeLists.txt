cmake_minimum_required(VERSION 3.0.2)
project(trav_nav)

find_package(catkin REQUIRED)

catkin_python_setup()

catkin_package()

# Executables: thin shims over trav_nav.ros.<node>.main() and the trav_nav CLI.
catkin_install_python(PROGRAMS
  scripts/conversion_echo
  scripts/safety_controller
  scripts/perception_node
  scripts/run_if_installed
  scripts/scan_filter
  scripts/${PROJECT_NAME}
  scripts/greenhouse_sim
  scripts/subgoal_trial
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

install(DIRECTORY config launch models
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  # forward_leaves.test (closed loop through the whole leaf-covered path with the ROS nodes and
  # the trained bundle) is run by hand: whether the robot gets through depends on the bundle
  # freeing every leaf stalk in the path, which the TEM does not always do (README, "Known
  # limitations"), so it cannot gate CI.
  # The in-process trials of the same drive run in CI with ground-truth perception
  # (test/unit/test_experiments_closed_loop.py).
  add_rostest(test/rostest/conversion_roundtrip.test)
  add_rostest(test/rostest/safety_controller.test)
  add_rostest(test/rostest/forward_kill.test)
  add_rostest(test/rostest/forward_post.test)
  add_rostest(test/rostest/forward_unseen_post.test)
  add_rostest(test/rostest/move_base.test)
  add_rostest(test/rostest/scan_filter.test)
  add_rostest(test/rostest/perception_time_jump.test)
  add_rostest(test/rostest/perception_sim.test)
  add_rostest(test/rostest/greenhouse_sim.test)
endif()
