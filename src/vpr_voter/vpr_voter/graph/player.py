"""`vpr-play BAG`: publish the query images of a dataset or query bag with their recorded header stamps.

Either layout of `vpr_msgs_py.dataset` plays: a dataset bag (map and queries) or a query bag (the map
apart); a map bag alone is refused with the reason. Compressed queries are decoded and published as
sensor_msgs/Image (rgb8), reliably, at `--rate` frames per second; the player exits when the bag ends
and every reader has acknowledged what it sent.

Before the first frame it waits (at most `--wait` seconds; `--no-wait` plays at once) until the image
topic has `--wait-for` (default 1) matched readers, each ready: a reader that is a technique node (it
publishes ballots) once its ballot writer has matched a reader (its /diagnostics `ballot_subscribers`),
so that the first frames' ballots reach the voter; a best-effort reader (`image_qos:=sensor_data`)
once it has been matched for DISCOVERY_SETTLE_S. While it waits it says, in one line, what it waits
for; with no matched reader at the end it exits with code 1 naming the topic (exit code 2: a bag it
cannot play).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable

from vpr_msgs_py.bags import BagError
from vpr_msgs_py.dataset import QUERY_COMPRESSED_TOPIC, QUERY_TOPIC
from vpr_msgs_py.dataset_bags import read_query_frames
from vpr_msgs_py.diagnostics import ballot_readers
from vpr_msgs_py.images import encode_rgb8
from vpr_msgs_py.stamps import ns_to_stamp

# Frames the reliable writer keeps for a subscriber that has not acknowledged them. When a subscriber
# dies (kill -9), DDS takes seconds to notice; with a shallow history the writer blocks on the dead
# reader meanwhile and no subscriber gets a frame (soak: 44-54 frames lost at depth 10, once 34 at
# depth 100). 300 frames cover 10 s at 30 frames/s (17 MB of 160 x 120 images).
PLAYER_DEPTH = 300
DEFAULT_WAIT_S = 60.0
# DDS matches a writer and a reader on each side apart: the player's writer counts a reader matched
# (get_subscription_count) before the reader's side has matched the writer. A reliable reader recovers
# what it missed meanwhile (the writer resends until it is acknowledged); a best-effort reader drops it,
# and nothing tells the writer when that side has matched. Seconds a best-effort reader must have been
# matched before the first frame: many times the few tens of ms the reader's side takes on one host.
DISCOVERY_SETTLE_S = 1.0
BALLOT_TYPE = "vpr_msgs/msg/Ballot"
EXIT_NO_READER = 1


def query_frames(bag: Path) -> list[tuple[int, str, object]]:
    """(stamp_ns, camera frame id, BGR image) of every query in a dataset or query bag, in stamp order
    ([] for a bag without queries; a map bag is refused with advice, see `vpr_msgs_py.dataset_bags`)."""
    return [(f.stamp_ns, f.frame_id, f.image) for f in read_query_frames(bag)]


class ReaderWait:
    """What the player still waits for before its first frame, asked of the ROS graph and /diagnostics."""

    def __init__(self, node: Any, publisher: Any, wanted: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.node, self.publisher, self.wanted = node, publisher, wanted
        self.ballot_readers: dict[str, int] = {}  # technique node -> readers of its ballots, as it reports
        self.matched_since: dict[bytes, float] = {}  # best-effort reader -> when first seen matched

        def on_diagnostics(msg: Any) -> None:
            for status in msg.status:
                readers = ballot_readers(status.name, {v.key: v.value for v in status.values})
                if readers is not None:
                    self.ballot_readers[readers[0]] = readers[1]

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)

    def waiting_for(self, now: float) -> str:
        """What is not ready yet, in words ("" once ready to play)."""
        from rclpy._rclpy_pybind11 import RCLError
        from rclpy.qos import ReliabilityPolicy

        topic = self.publisher.topic_name
        matched = self.publisher.get_subscription_count()
        if matched < self.wanted:
            return f"a reader on {topic}" if self.wanted == 1 else f"{self.wanted} readers on {topic} ({matched} matched)"
        for info in self.node.get_subscriptions_info_by_topic(topic):
            namespace = "/" + info.node_namespace.strip("/")
            reader = f"{namespace.rstrip('/')}/{info.node_name}"
            try:
                kinds = dict(self.node.get_publisher_names_and_types_by_node(info.node_name, namespace))
            except RCLError:  # its node not discovered yet
                return f"the reader {reader} on {topic} to be discovered"
            if any(BALLOT_TYPE in types for types in kinds.values()) and self.ballot_readers.get(reader, 0) < 1:
                return f"the ballots of {reader} to reach a reader (the voter: still starting, or not running?)"
            if info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT:
                since = self.matched_since.setdefault(bytes(info.endpoint_gid), now)
                if now - since < DISCOVERY_SETTLE_S:
                    return f"the best-effort reader {reader} on {topic} to match this player on its side"
        return ""


def wait_for_readers(node: Any, wait: ReaderWait, bound_s: float, say: Callable[[str], None]) -> str:
    """Spin `node` until `wait` is satisfied or `bound_s` seconds have passed; "" when ready, else what
    it still waits for. Each new reason is said once."""
    import rclpy

    deadline = time.monotonic() + bound_s
    said = ""
    while True:
        now = time.monotonic()
        reason = wait.waiting_for(now)
        if not reason or now >= deadline:
            return reason
        if reason != said:
            say(f"waiting up to {max(deadline - now, 0):.0f} s for {reason}")
            said = reason
        rclpy.spin_once(node, timeout_sec=0.05)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vpr-play", description=__doc__.splitlines()[0])
    p.add_argument("bag", type=Path)
    p.add_argument("--rate", type=float, default=10.0, help="frames per second (default 10)")
    p.add_argument("--topic", default=QUERY_TOPIC.lstrip("/"),
                   help="image topic, relative so that `--ros-args -r __ns:=/robot1` moves it "
                        f"(default {QUERY_TOPIC.lstrip('/')})")
    p.add_argument("--wait", "--wait-timeout", dest="wait", type=float, default=DEFAULT_WAIT_S, metavar="SECONDS",
                   help="wait at most this long for ready readers before the first frame "
                        f"(default {DEFAULT_WAIT_S:g}); exit code 1 when none matched")
    p.add_argument("--no-wait", action="store_true", help="play at once, whoever listens")
    p.add_argument("--wait-for", type=int, default=1, help="matched readers to wait for (default 1)")
    p.add_argument("--first", type=int, default=0, help="first frame to play")
    p.add_argument("--count", type=int, default=0, help="frames to play (default: all)")
    p.add_argument("--loop", action="store_true",
                   help="play again from the start; each pass adds one pass's length to the stamps")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (with --loop)")
    return p


def play(publisher: Any, frames: list, args: argparse.Namespace) -> int:
    """Publish `frames` ((stamp ns, frame id, RGB image)) at `args.rate`, once or, with --loop, until
    --duration, each pass's stamps one pass's length later; the number of frames published."""
    from sensor_msgs.msg import Image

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
            return played


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.utilities import remove_ros_args
    from sensor_msgs.msg import Image

    argv = sys.argv if argv is None else argv
    options = parser()
    args = options.parse_args(remove_ros_args(argv)[1:])
    if args.wait < 0 or args.wait_for < 1:
        options.error("--wait takes seconds >= 0 and --wait-for a count >= 1")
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
    say = lambda text: print(f"vpr-play: {text}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        if not args.no_wait:
            reason = wait_for_readers(node, ReaderWait(node, publisher, args.wait_for), args.wait, say)
            matched = publisher.get_subscription_count()
            if reason and matched < args.wait_for:
                say(f"no reader on {publisher.topic_name} after {args.wait:g} s ({matched} of {args.wait_for} "
                    "matched); nothing played: start the technique nodes that subscribe to it, or pass --no-wait")
                return EXIT_NO_READER
            if reason:
                say(f"still waiting for {reason} after {args.wait:g} s; playing anyway")
        played = play(publisher, frames, args)
        node.get_logger().info(f"played {played} frames from {args.bag}")
        publisher.wait_for_all_acked(Duration(seconds=5.0))  # the reliable readers have every frame
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0

if __name__ == "__main__":
    sys.exit(main())
