"""``trav_nav record``: see :mod:`trav_nav.datagen.record`."""

import argparse

from ..base.constants import GREENHOUSE_DATES
from ..datagen.record import TraversalConfig, record
from ..sim.render import SensorRig
from ..sim.simulator import SimulatorConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--greenhouse", choices=GREENHOUSE_DATES, default="B", help="which date of the house (default B)")
    parser.add_argument("--out", help="recording folder to write")
    parser.add_argument("--bag", help="rosbag file to write (RGB-D driver topics, /scan, /odom, /tf, /tf_static)")
    parser.add_argument("--width", type=int, default=320, help="image width [px] (default 320)")
    parser.add_argument("--height", type=int, default=240, help="image height [px] (default 240)")
    parser.add_argument("--rate", type=float, default=5.0, help="camera frame rate [Hz] (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="house and noise seed (default 0)")
    parser.add_argument("--look-seed", type=int, default=None, help="another look of the house (materials, light) drawn from this seed")
    parser.add_argument("--num-paths", type=int, default=3, help="paths in the house (default 3)")
    parser.add_argument("--speed", type=float, default=0.4, help="driving speed [m/s] (default 0.4)")
    parser.add_argument("--max-time", type=float, default=0.0, help="stop after this much sim time [s] (default: whole traversal)")
    parser.add_argument("--no-noise", action="store_true", help="exact images, depth and ranges")


def run(args: argparse.Namespace) -> int:
    if not args.out and not args.bag:
        raise SystemExit("trav_nav record: give --out DIR and/or --bag FILE")
    sim_cfg = SimulatorConfig(
        seed=args.seed,
        greenhouse=args.greenhouse,
        num_paths=args.num_paths,
        look_seed=args.look_seed,
        rig=SensorRig(width=args.width, height=args.height),
        noise=not args.no_noise,
    )
    trav = TraversalConfig(camera_rate=args.rate, speed=args.speed, max_time=args.max_time)
    sink = None
    if args.bag:
        from ..ros.sim_bag import SimBagWriter  # rosbag only when a bag is asked for

        def sink(sim):
            return SimBagWriter(args.bag, sim)

    n = record(sim_cfg, trav, args.out, sink)
    print(f"recorded {n} frames" + (f" to {args.out}" if args.out else "") + (f" and {args.bag}" if args.bag else ""))
    return 0
