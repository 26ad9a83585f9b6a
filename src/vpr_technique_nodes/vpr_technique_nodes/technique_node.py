"""Node `technique`: run one VPR technique on incoming images and publish its top-K ballot.

Subscribes sensor_msgs/Image (sensor-data QoS, or reliable with image_qos:=reliable; or
CompressedImage with compressed:=true) and
publishes vpr_msgs/Ballot (reliable) with the image's header unchanged. Images it cannot decode are
skipped with one warning per kind of problem every 10 s; a reference set it cannot load stops it
at start with the reason.

    ros2 run vpr_technique_nodes technique --ros-args -p technique:=hog -p reference:=bags/corridor
"""
from __future__ import annotations

import sys
import time

from vpr_msgs_py.dataset import BALLOT_TOPIC, QUERY_COMPRESSED_TOPIC, QUERY_TOPIC
from vpr_msgs_py.node_main import run_node

PARAMETERS = [
    ("technique", "hog | cohog | sad | precomputed | alexnet | netvlad"),
    ("top_k", "ids per ballot (default 20)"),
    ("reference", "dataset bag or image folder of the reference map"),
    ("reference_set", "name of the reference map in ballots (default: from the bag or folder)"),
    ("image_topic", f"query images (default {QUERY_TOPIC}; {QUERY_COMPRESSED_TOPIC} when compressed)"),
    ("compressed", "subscribe sensor_msgs/CompressedImage instead of Image (default false)"),
    ("image_qos", "sensor_data (best effort, default) or reliable: no frame lost on a reliable publisher"),
    ("ballot_topic", f"where ballots go (default {BALLOT_TOPIC})"),
    ("device", "cpu or cuda[:N] for the torch techniques (default cpu)"),
    ("cache_dir", "descriptor cache folder (default ~/.cache/vpr-ensemble/descriptors; 'none' = no cache)"),
    ("name", "technique name the ballots carry (default: the technique's)"),
    ("<technique's own>", "hog: size block stride cell bins; cohog: cell bins entropy_threshold; "
                          "sad: width height patch; precomputed: matrix_path label; "
                          "alexnet/netvlad: weights width (netvlad: clusters)"),
]
WARN_EVERY_S = 10.0
IMAGE_QOS = ("sensor_data", "reliable")


def create_node():
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage, Image
    from vpr_msgs.msg import Ballot

    from vpr_msgs_py.images import ImageError, decode_compressed, decode_image
    from vpr_msgs_py.stamps import stamp_to_ns
    from vpr_technique_nodes import registry
    from vpr_technique_nodes.cache import fit_cached
    from vpr_technique_nodes.reference import load_reference
    from vpr_technique_nodes.technique import Query, TechniqueError

    class TechniqueNode(Node):
        def __init__(self) -> None:
            super().__init__("technique")
            technique = self.declare_parameter("technique", "hog").value
            if technique not in registry.TECHNIQUES:
                self.get_logger().fatal(f"unknown technique {technique!r}; valid: {', '.join(registry.TECHNIQUES)}")
                raise SystemExit(2)
            self.top_k = int(self.declare_parameter("top_k", 20).value)
            reference = self.declare_parameter("reference", "").value
            reference_set = self.declare_parameter("reference_set", "").value
            compressed = bool(self.declare_parameter("compressed", False).value)
            image_qos = self.declare_parameter("image_qos", "sensor_data").value
            if image_qos not in IMAGE_QOS:
                self.get_logger().fatal(f"unknown image_qos {image_qos!r}; valid: {', '.join(IMAGE_QOS)}")
                raise SystemExit(2)
            image_topic = self.declare_parameter("image_topic", QUERY_COMPRESSED_TOPIC if compressed else QUERY_TOPIC).value
            ballot_topic = self.declare_parameter("ballot_topic", BALLOT_TOPIC).value
            device = self.declare_parameter("device", "cpu").value
            cache_dir = self.declare_parameter("cache_dir", "").value
            label = self.declare_parameter("name", "").value
            own = {key: self.declare_parameter(key, default).value
                   for key, default in registry.TECHNIQUES[technique][1].items() if key != "device"}
            if "device" in registry.TECHNIQUES[technique][1]:
                own["device"] = device
            try:
                self.technique = registry.create(technique, **own)
                if technique == "precomputed" and not reference:
                    self.reference_set = reference_set or "precomputed"
                else:
                    refs = load_reference(reference, reference_set)
                    self.reference_set = refs.name
                    started = time.perf_counter()
                    cached = fit_cached(self.technique, refs.images, None if cache_dir == "" else ("" if cache_dir == "none" else cache_dir))
                    self.get_logger().info(
                        f"{self.technique.name}: {len(refs.images)} references of '{self.reference_set}' "
                        f"{'read from the cache' if cached else 'described'} in {time.perf_counter() - started:.2f} s")
            except TechniqueError as error:
                self.get_logger().fatal(str(error))
                raise SystemExit(1)
            self.label = label or self.technique.name
            self._last_warning: dict[str, float] = {}
            reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
            self.publisher = self.create_publisher(Ballot, ballot_topic, reliable)
            image_profile = {"sensor_data": qos_profile_sensor_data,
                             "reliable": QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)}[image_qos]
            if compressed:
                self.create_subscription(CompressedImage, image_topic, self.on_compressed, image_profile)
            else:
                self.create_subscription(Image, image_topic, self.on_image, image_profile)
            self.get_logger().info(f"{self.label}: {image_topic} -> {ballot_topic} (top {self.top_k})")

        def warn(self, kind: str, text: str) -> None:
            now = time.monotonic()
            if now - self._last_warning.get(kind, -1e9) >= WARN_EVERY_S:
                self._last_warning[kind] = now
                self.get_logger().warning(f"{text}; skipping such frames (this warning repeats at most every {WARN_EVERY_S:.0f} s)")

        def on_image(self, msg) -> None:
            try:
                image = decode_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)
            except ImageError as error:
                self.warn(error.kind, str(error))
                return
            self.answer(msg.header, image)

        def on_compressed(self, msg) -> None:
            try:
                image = decode_compressed(msg.format, msg.data)
            except ImageError as error:
                self.warn(error.kind, str(error))
                return
            self.answer(msg.header, image)

        def answer(self, header, image) -> None:
            started = time.perf_counter()
            try:
                ranking = self.technique.rank(Query(image, stamp_to_ns(header.stamp)), self.top_k)
            except TechniqueError as error:
                self.warn("unmappable", str(error))
                return
            ballot = Ballot(header=header, technique=self.label, reference_set=self.reference_set,
                            ids=ranking.ids.tolist(), scores=ranking.scores.tolist(),
                            compute_time=float(time.perf_counter() - started),
                            reference_count=int(self.technique.reference_count))
            self.publisher.publish(ballot)

    del rclpy
    return TechniqueNode()


def main(argv: list[str] | None = None) -> int:
    return run_node(create_node, "vpr-technique", __doc__.splitlines()[0], PARAMETERS, argv)


if __name__ == "__main__":
    sys.exit(main())
