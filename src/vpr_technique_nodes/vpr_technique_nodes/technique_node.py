"""Node `technique`: run one VPR technique on incoming images and publish its top-K ballot.

    ros2 run vpr_technique_nodes technique --ros-args -p technique:=hog -p reference:=bags/corridor

A managed (lifecycle) node: configure loads the reference map and its descriptors (from the cache
when it can), activate subscribes to the images; with `autostart` (the default) it does both at start.
Subscribes sensor_msgs/Image on `vpr/query/image` (or CompressedImage on `vpr/query/image/compressed`
with compressed:=true); publishes vpr_msgs/Ballot on `vpr/ballots` with the image's header unchanged,
and /diagnostics (1 Hz). A worker thread answers the frames in order; a frame that waited longer than
`max_delay` with a newer one behind it (the technique is slower than the camera) is skipped with an
abstention ballot (no ids), so the voter need not wait for it. No image can stop the node: any depth is converted to 8 bits, and a frame that
fails is counted, logged (once per kind every 10 s) and answered with an abstention. A featureless frame
(`featureless`: contrast below `min_contrast`, or a ranking tied at the top) is an abstention too,
counted `featureless`.
"""
from __future__ import annotations

import sys
import threading
import time
from collections import Counter
from typing import Any

from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CompressedImage, Image
from vpr_msgs.msg import Ballot

from vpr_msgs_py.diagnostics import BALLOT_READERS, TECHNIQUE, Status, status_name
from vpr_msgs_py.images import ImageError, decode_compressed, decode_image
from vpr_msgs_py.parameters import ParameterError
from vpr_msgs_py.ros.diagnostics import diagnostic_array
from vpr_msgs_py.ros.managed_node import ManagedNode
from vpr_msgs_py.ros.node_main import NodeStartError, run_node
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_technique_nodes import registry
from vpr_technique_nodes.cache import fit_cached
from vpr_technique_nodes.frame_queue import FrameQueue
from vpr_technique_nodes.reference import open_reference
from vpr_technique_nodes.technique import DESCRIBE_CHUNK, Query, TechniqueError
from vpr_technique_nodes.technique_interface import (COMPRESSED_IMAGE_TOPIC, IMAGE_TOPIC, RELIABLE_IMAGE_DEPTH,
                                                     help_epilog, technique_parameters)

DIAGNOSTICS_S = 1.0
BALLOT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
IMAGE_QOS = {"sensor_data": qos_profile_sensor_data,
             "reliable": QoSProfile(depth=RELIABLE_IMAGE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)}
FRAME_COUNTS = ("received", "answered", "featureless", "skipped", "failed")
PROGRESS_FROM = 2000  # references from which configure logs its progress


def parameter_table(overrides: dict[str, Any]) -> tuple:
    """The common parameters and those of the technique named by -p technique:=... (default hog)."""
    chosen = overrides.get("technique", "hog")
    if chosen not in registry.TECHNIQUES:
        raise ParameterError(f"parameter technique must be one of {', '.join(registry.TECHNIQUES)}, got {chosen!r}")
    return technique_parameters(chosen)


class TechniqueNode(ManagedNode):
    def __init__(self, **kwargs: Any) -> None:
        self.technique = None
        self.subscription = self.publisher = self.diagnostics_publisher = self.diagnostics_timer = None
        self.queue: FrameQueue = FrameQueue()
        self.worker: threading.Thread | None = None
        self.counts: Counter = Counter()  # frames by outcome (FRAME_COUNTS), changed by `count_frame` only
        self.failures: Counter = Counter()  # failed frames by kind, changed by `count_frame` only
        self._counting = threading.Lock()  # the subscription callback and the worker thread both count
        self._reported: Counter = Counter()
        self.compute: list[float] = []  # recent compute times (s), bounded
        super().__init__("technique", parameter_table, **kwargs)

    # --- lifecycle -------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        v = self.values
        own = {name: v[name] for name in self.table if name in registry.TECHNIQUES[v["technique"]][1]
               and name != "device"}
        if "device" in registry.TECHNIQUES[v["technique"]][1]:
            own["device"] = v["device"]
        try:
            technique = registry.create(v["technique"], **{k: list(x) if isinstance(x, tuple) else x
                                                           for k, x in own.items()})
            if v["technique"] == "precomputed" and not v["reference"]:
                self.reference_set = v["reference_set"] or "precomputed"
            else:
                refs = open_reference(v["reference"], v["reference_set"])
                self.reference_set = refs.name
                started = time.perf_counter()
                cache = {"": None, "none": ""}.get(v["cache_dir"], v["cache_dir"])
                cached = fit_cached(technique, refs.images, cache, warn=self.get_logger().warning,
                                    identity=refs.identity, progress=self.described)
                self.get_logger().info(
                    f"{technique.name}: {len(refs.images)} references of '{self.reference_set}' "
                    f"{'read from the cache' if cached else 'described'} in {time.perf_counter() - started:.2f} s"
                    + (f"; {technique.summary}" if getattr(technique, "summary", "") else ""))  # model: length, SHA-256
        except (TechniqueError, NodeStartError, ValueError, OSError) as error:
            return self.fail_start(error)
        self.technique = technique
        self.label = v["name"] or technique.name
        self.publisher = self.create_lifecycle_publisher(Ballot, v["ballot_topic"], BALLOT_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_S, self.publish_diagnostics, clock=self.steady)
        self.queue.reopen()
        self.worker = threading.Thread(target=self.work, name=f"{self.label}-worker", daemon=True)
        self.worker.start()
        self.configured = True
        return TransitionCallbackReturn.SUCCESS

    def described(self, done: int, total: int) -> None:
        """A log line at each tenth of a large map described (configure's progress)."""
        if total >= PROGRESS_FROM and done * 10 // total > (done - DESCRIBE_CHUNK) * 10 // total:
            self.get_logger().info(f"described {done} of {total} references ({100 * done // total} %)")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        v = self.values
        topic = v["image_topic"] or (COMPRESSED_IMAGE_TOPIC if v["compressed"] else IMAGE_TOPIC)
        kind = CompressedImage if v["compressed"] else Image
        self.subscription = self.create_subscription(kind, topic, self.on_image, IMAGE_QOS[v["image_qos"]])
        self.get_logger().info(f"{self.label}: {self.subscription.topic_name} -> {self.publisher.topic_name} "
                               f"(top {v['top_k']})")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release("subscription")
        return super().on_deactivate(state)

    def close(self) -> None:
        """Stop the worker and release the map and the publishers (also at process exit)."""
        self.queue.close()
        if self.worker is not None:
            self.worker.join(5.0)
            self.worker = None
        self.release("subscription", "diagnostics_timer", "publisher", "diagnostics_publisher")
        self.technique, self.configured = None, False

    # --- frames ----------------------------------------------------------------------------------
    def count_frame(self, outcome: str, failure: str = "") -> None:
        """One more frame of `outcome` (FRAME_COUNTS) and, for a failed frame, of its kind `failure`."""
        with self._counting:
            self.counts[outcome] += 1
            if failure:
                self.failures[failure] += 1

    def on_image(self, msg: Any) -> None:
        self.count_frame("received")
        self.queue.max_delay = self.values["max_delay"]
        self.skip(self.queue.put(msg, time.monotonic()))

    def skip(self, stale: list) -> None:
        """An abstention for each frame the technique is too far behind to answer in time."""
        for msg in stale:
            self.count_frame("skipped")
            self.abstain(msg.header)

    def work(self) -> None:
        while True:
            msg, stale = self.queue.take(time.monotonic, timeout=1.0)
            self.skip(stale)
            if msg is None:
                if self.queue.closed:
                    return
                continue
            self.answer(msg)

    def answer(self, msg: Any) -> None:
        started = time.perf_counter()
        try:
            if isinstance(msg, CompressedImage):
                image = decode_compressed(msg.format, msg.data)
            else:
                image = decode_image(msg.encoding, msg.height, msg.width, msg.step, msg.data, msg.is_bigendian)
            self.technique.min_contrast = self.values["min_contrast"]
            ranking = self.technique.vote(Query(image, stamp_to_ns(msg.header.stamp)), self.values["top_k"])
        except ImageError as error:
            return self.fail(msg.header, error.kind, str(error))
        except TechniqueError as error:
            return self.fail(msg.header, "technique", str(error))
        except Exception as error:  # noqa: BLE001 - no frame may stop the node
            return self.fail(msg.header, type(error).__name__, f"{type(error).__name__}: {error}")
        seconds = time.perf_counter() - started
        self.compute = (self.compute + [seconds])[-1000:]
        if ranking.abstention:
            self.count_frame("featureless")
            self.warn("featureless", f"{self.label}: a featureless frame ({ranking.abstention}): "
                      "abstaining on such frames")
        else:
            self.count_frame("answered")
        self.publish(Ballot(header=msg.header, technique=self.label, reference_set=self.reference_set,
                            ids=ranking.ids.tolist(), scores=ranking.scores.tolist(), compute_time=float(seconds),
                            reference_count=int(self.technique.reference_count)))

    def fail(self, header: Any, kind: str, text: str) -> None:
        self.count_frame("failed", kind)
        self.warn(kind, f"{text}; skipping such frames")
        self.abstain(header)

    def abstain(self, header: Any) -> None:
        technique = self.technique
        if technique is not None:
            self.publish(Ballot(header=header, technique=self.label, reference_set=self.reference_set,
                                reference_count=int(technique.reference_count)))

    def publish(self, ballot: Ballot) -> None:
        publisher = self.publisher
        if publisher is not None:
            publisher.publish(ballot)

    def publish_diagnostics(self) -> None:
        with self._counting:
            counts, failures = Counter(self.counts), sorted(self.failures.items())
        problems = [f"{counts[k] - self._reported[k]} frames {k}" for k in ("featureless", "skipped", "failed")
                    if counts[k] > self._reported[k]]
        self._reported = counts
        recent = sorted(self.compute)
        values = [(k, str(counts[k])) for k in FRAME_COUNTS]
        values += [(f"failed_{kind}", str(n)) for kind, n in failures]
        values += [("compute_p50_ms", f"{recent[len(recent) // 2] * 1e3:.3f}" if recent else "n/a"),
                   ("compute_max_ms", f"{recent[-1] * 1e3:.3f}" if recent else "n/a"),
                   ("reference_set", self.reference_set),
                   # readers matched to the ballot writer: 0 while no voter listens (a ballot then reaches nobody)
                   (BALLOT_READERS, str(self.publisher.get_subscription_count() if self.publisher else 0))]
        node = self.get_fully_qualified_name()  # the node, not the technique: the voter reports per technique
        status = Status(status_name(node, TECHNIQUE, self.label), "WARN" if problems else "OK",
                        "; ".join(problems) if problems else "ok", node, tuple(values))
        self.diagnostics_publisher.publish(diagnostic_array([status], self.get_clock().now().to_msg()))


def main(argv: list[str] | None = None) -> int:
    return run_node(TechniqueNode, "vpr-technique", __doc__.splitlines()[0], help_epilog(), argv)


if __name__ == "__main__":
    sys.exit(main())
