"""``trav_nav bag-to-recording``: see :mod:`trav_nav.ros.bag_recording`."""

import logging

from ..ros.bag_recording import BagTopics, convert_bag


def add_arguments(parser) -> None:
    d = BagTopics()
    parser.add_argument("--bag", required=True, help="input rosbag")
    parser.add_argument("--out", required=True, help="output recording folder")
    parser.add_argument("--rgb-topic", default=d.rgb)
    parser.add_argument("--depth-topic", default=d.depth, help="depth registered to the RGB camera (16UC1 mm or 32FC1 m)")
    parser.add_argument("--camera-info-topic", default=d.camera_info)
    parser.add_argument("--map-frame", default="odom", help="fixed frame of the trajectory (odom or map)")
    parser.add_argument("--base-frame", default="base_link")
    parser.add_argument("--max-dt", type=float, default=0.03, help="max RGB/depth stamp difference [s]")
    parser.add_argument("--every", type=int, default=1, help="keep every n-th RGB-D pair")


def run(args) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    topics = BagTopics(rgb=args.rgb_topic, depth=args.depth_topic, camera_info=args.camera_info_topic)
    try:
        summary = convert_bag(args.bag, args.out, topics, args.map_frame, args.base_frame, args.max_dt, args.every)
    except (OSError, ValueError) as exc:
        print(f"trav_nav bag-to-recording: {exc}")
        return 1
    print(f"{args.out}: {summary['frames']} frames ({summary})")
    return 0
