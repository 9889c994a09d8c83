"""trav_nav: navigation through traversable plants (Matsuzaki et al., IEEE Access 2022).

The package is a ROS-free core (everything here except :mod:`trav_nav.ros`) plus thin
ROS 1 adapters in :mod:`trav_nav.ros`. Importing :mod:`trav_nav` never imports rospy.
"""

__version__ = "0.1.0"
