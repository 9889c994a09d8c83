"""conversion_echo: re-publishes images and clouds after a round trip through numpy.

It exercises :mod:`trav_nav.ros.conversions` through real topics (the rostest
``test/rostest/conversion_roundtrip.test``) and is handy to check a sensor's messages.

Subscribes:
    image_in (sensor_msgs/Image): any encoding of ``conversions.IMAGE_ENCODINGS``.
    cloud_in (sensor_msgs/PointCloud2): FLOAT32 x, y, z and optional rgb, label, traversability.
Publishes:
    image_out (sensor_msgs/Image): the same pixels, encoding and header; little endian, unpadded.
    cloud_out (sensor_msgs/PointCloud2): the same points and optional fields, in the
        ``points_to_cloud`` layout.
Parameters (~):
    skip_nans (bool, default false): drop points with a non-finite x, y or z from clouds.
    queue_size (int, default 2): subscriber and publisher queue length [messages].
    buff_size (int, default 16777216): subscriber receive buffer [bytes].

A malformed message is logged (throttled) and dropped; the node keeps running.
"""

from dataclasses import dataclass

import rospy
from sensor_msgs.msg import Image, PointCloud2

from trav_nav.ros.conversions import ConversionError, cloud_to_points, image_to_numpy, numpy_to_image, points_to_cloud
from trav_nav.ros.params import load_params


@dataclass
class ConversionEchoParams:
    skip_nans: bool = False  # drop non-finite points from clouds
    queue_size: int = 2  # [messages]
    buff_size: int = 2**24  # [bytes]

    @classmethod
    def from_ros(cls) -> "ConversionEchoParams":
        """Fill the fields from the private (~) parameters of the same names."""
        return load_params(cls, "conversion_echo")


class ConversionEchoNode:
    def __init__(self, params: ConversionEchoParams):
        self.params = params
        self.image_pub = rospy.Publisher("image_out", Image, queue_size=params.queue_size)
        self.cloud_pub = rospy.Publisher("cloud_out", PointCloud2, queue_size=params.queue_size)
        self.image_sub = rospy.Subscriber("image_in", Image, self._on_image, queue_size=params.queue_size, buff_size=params.buff_size)
        self.cloud_sub = rospy.Subscriber("cloud_in", PointCloud2, self._on_cloud, queue_size=params.queue_size, buff_size=params.buff_size)

    def _on_image(self, msg: Image) -> None:
        try:
            out = numpy_to_image(image_to_numpy(msg), msg.encoding, header=msg.header)
        except ConversionError as exc:
            rospy.logwarn_throttle(5.0, f"conversion_echo: dropped an image: {exc}")
            return
        self.image_pub.publish(out)

    def _on_cloud(self, msg: PointCloud2) -> None:
        try:
            points, extras = cloud_to_points(msg, skip_nans=self.params.skip_nans)
            out = points_to_cloud(
                points,
                header=msg.header,
                rgb=extras.get("rgb"),
                label=extras.get("label"),
                traversability=extras.get("traversability"),
            )
        except ConversionError as exc:
            rospy.logwarn_throttle(5.0, f"conversion_echo: dropped a cloud: {exc}")
            return
        self.cloud_pub.publish(out)


def main() -> None:
    rospy.init_node("conversion_echo")
    ConversionEchoNode(ConversionEchoParams.from_ros())
    rospy.spin()
