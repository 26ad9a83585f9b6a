"""`vpr-play BAG`: publish the query images of a dataset or query bag with their recorded header stamps.

Either layout of `vpr_msgs_py.dataset` plays: a dataset bag (map and queries) or a query bag (the map
apart); a map bag alone is refused with the reason. Compressed queries are decoded and published as
sensor_msgs/Image (rgb8). The player waits until `--wait-for` subscribers have joined the image topic
(so no frame is lost at start), publishes at `--rate` frames per second, and exits when the bag ends.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from vpr_msgs_py.dataset import QUERY_COMPRESSED_TOPIC, QUERY_TOPIC

# Frames the reliable writer keeps for a subscriber that has not acknowledged them. When a subscriber
# dies (kill -9), DDS takes seconds to notice; with a shallow history the writer blocks on the dead
# reader meanwhile and no subscriber gets a frame (soak: 44-54 frames lost at depth 10, once 34 at
# depth 100). 300 frames cover 10 s at 30 frames/s (17 MB of 160 x 120 images).
PLAYER_DEPTH = 300


def query_frames(bag: Path) -> list[tuple[int, str, object]]:
    """(stamp_ns, camera frame id, BGR image) of every query in a dataset or query bag, in stamp order
    ([] for a bag without queries; a map bag is refused with advice, see `vpr_msgs_py.dataset_bags`)."""
    from vpr_msgs_py.dataset_bags import read_query_frames

    return [(f.stamp_ns, f.frame_id, f.image) for f in read_query_frames(bag)]


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.utilities import remove_ros_args
    from sensor_msgs.msg import Image

    from vpr_msgs_py.bags import BagError
    from vpr_msgs_py.images import encode_rgb8
    from vpr_msgs_py.stamps import ns_to_stamp

    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(prog="vpr-play", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--rate", type=float, default=10.0, help="frames per second (default 10)")
    parser.add_argument("--topic", default=QUERY_TOPIC.lstrip("/"),
                        help="image topic, relative so that `--ros-args -r __ns:=/robot1` moves it "
                             f"(default {QUERY_TOPIC.lstrip('/')})")
    parser.add_argument("--wait-for", type=int, default=0, help="subscribers to wait for before playing")
    parser.add_argument("--wait-timeout", type=float, default=120.0)
    parser.add_argument("--first", type=int, default=0, help="first frame to play")
    parser.add_argument("--count", type=int, default=0, help="frames to play (default: all)")
    parser.add_argument("--loop", action="store_true",
                        help="play again from the start; each pass adds one pass's length to the stamps")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (with --loop)")
    args = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        frames = query_frames(args.bag)
    except BagError as error:
        print(f"vpr-play: {error}", file=sys.stderr)
        return 2
    frames = frames[args.first : args.first + args.count if args.count else None]
    if not frames:
        print(f"vpr-play: {args.bag} has no query images on {QUERY_TOPIC} or {QUERY_COMPRESSED_TOPIC}", file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = rclpy.create_node("vpr_play")
    publisher = node.create_publisher(Image, args.topic, QoSProfile(depth=PLAYER_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
    try:
        deadline = time.monotonic() + args.wait_timeout
        while publisher.get_subscription_count() < args.wait_for and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if publisher.get_subscription_count() < args.wait_for:
            node.get_logger().warning(f"only {publisher.get_subscription_count()} of {args.wait_for} subscribers joined; playing anyway")
        time.sleep(0.5)  # let the matched subscriptions settle
        period = 1.0 / args.rate if args.rate > 0 else 0.0
        start = time.monotonic()
        played = 0
        span = frames[-1][0] - frames[0][0] + (frames[1][0] - frames[0][0] if len(frames) > 1 else 1)
        passes = 0
        while True:
            for stamp_ns, frame_id, image in frames:
                if args.duration and time.monotonic() - start >= args.duration:
                    break
                msg = Image()
                msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(stamp_ns + passes * span)
                msg.header.frame_id = frame_id
                msg.encoding, msg.height, msg.width, msg.step, data = encode_rgb8(image)
                msg.data = data.tobytes()
                wait = start + played * period - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                publisher.publish(msg)
                played += 1
            passes += 1
            if not args.loop or (args.duration and time.monotonic() - start >= args.duration):
                break
        node.get_logger().info(f"played {played} frames from {args.bag}")
        time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
