"""The forward-motion safety controller (no ROS): stop on obstacle points in a box ahead."""
