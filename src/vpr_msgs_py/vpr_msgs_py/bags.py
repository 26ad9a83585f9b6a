"""rosbag2 (MCAP) bags of vpr_msgs and sensor_msgs, read and written with rosbags (no ROS needed).

A bag is a folder holding metadata.yaml and the .mcap file, as `ros2 bag record` writes it, so
`ros2 bag play BAG` takes the bags this module writes.

A read is checked against the bag's own metadata: a topic of the project's conventions
(`vpr_msgs_py.dataset`, types in `TOPIC_TYPES`) that carries another type is refused before any
message is read, and a read that ends before every message metadata.yaml counts on the topics read
(an .mcap file truncated or partly overwritten: rosbags may stop there without an error) is a
`PartialBagError`, raised once every readable message has been yielded.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from vpr_msgs_py.dataset import (BALLOT_TOPIC, GROUND_TRUTH_TOPIC, MAP_ORIGIN_TOPIC, MATCH_TOPIC,
                                 QUERY_COMPRESSED_TOPIC, QUERY_POSE_TOPIC, QUERY_TOPIC, REFERENCE_TOPIC)
from vpr_msgs_py.typestore import vpr_typestore

TOPIC_TYPES = {
    QUERY_TOPIC: "sensor_msgs/msg/Image", QUERY_COMPRESSED_TOPIC: "sensor_msgs/msg/CompressedImage",
    QUERY_POSE_TOPIC: "geometry_msgs/msg/PoseStamped", REFERENCE_TOPIC: "vpr_msgs/msg/ReferenceImage",
    MAP_ORIGIN_TOPIC: "sensor_msgs/msg/NavSatFix", GROUND_TRUTH_TOPIC: "vpr_msgs/msg/GroundTruth",
    BALLOT_TOPIC: "vpr_msgs/msg/Ballot", MATCH_TOPIC: "vpr_msgs/msg/PlaceMatch",
}


class BagError(RuntimeError):
    """A bag that cannot be read or written; the message names the file and the problem."""


@dataclass(frozen=True)
class ShortRead:
    """A read of `bag` that ended early: per topic read, the messages read and those metadata.yaml counts;
    `error`: the reader's error that ended it ("" when the reader just stopped)."""

    bag: Path
    read: dict[str, int]
    expected: dict[str, int]
    error: str = ""

    @property
    def read_total(self) -> int:
        return sum(self.read.values())

    @property
    def expected_total(self) -> int:
        return sum(self.expected.values())

    def __str__(self) -> str:
        topics = ", ".join(f"{t} {self.read[t]} of {self.expected[t]}" for t in sorted(self.expected))
        cause = f" ({self.error})" if self.error else ""
        return (f"bag {self.bag} is damaged (truncated or corrupt?): {self.read_total} of {self.expected_total} "
                f"messages read ({topics}){cause}")


class PartialBagError(BagError):
    """A read that ended before every message the bag's metadata counts; `short` says how far it got."""

    def __init__(self, short: ShortRead) -> None:
        super().__init__(f"{short}; restore or re-record the bag")
        self.short = short


@dataclass
class ShortReads:
    """The short reads of an evaluation that goes on with what it read, merged per bag and topic."""

    reads: list[ShortRead] = field(default_factory=list)

    def append(self, short: ShortRead) -> None:
        self.reads.append(short)

    def per_bag(self) -> list[ShortRead]:
        """One ShortRead per bag: each topic's fewest messages read over the reads of it."""
        merged: dict[Path, ShortRead] = {}
        for s in self.reads:
            m = merged.get(s.bag)
            if m is None:
                merged[s.bag] = ShortRead(s.bag, dict(s.read), dict(s.expected), s.error)
                continue
            for topic, n in s.read.items():
                m.read[topic] = min(n, m.read.get(topic, n))
                m.expected[topic] = s.expected[topic]
        return list(merged.values())


def is_bag(path: str | Path) -> bool:
    return (Path(path) / "metadata.yaml").is_file()


def check_types(path: Path, connections: list) -> None:
    """BagError when a connection on a topic of `TOPIC_TYPES` carries another type."""
    for c in connections:
        expected = TOPIC_TYPES.get(c.topic)
        if expected is not None and c.msgtype != expected:
            raise BagError(f"bag {path}: {c.topic} carries {c.msgtype}, but {expected} is expected there; "
                           f"re-record or re-import the bag with {expected} on {c.topic}")


def read_messages(path: str | Path, topics: list[str] | None = None,
                  short_reads: ShortReads | list[ShortRead] | None = None,
                  topic_types: dict[str, str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, receive time ns, deserialised message) of every message on `topics` (all when None).

    Topics the bag does not have yield nothing: asked only for such topics, it yields no message.
    A named topic of `TOPIC_TYPES` carrying another type raises BagError before any message. A read
    that ends short of the metadata's counts (see the module) raises PartialBagError after the last
    readable message, or, with `short_reads`, appends its ShortRead there and ends. `topic_types`,
    when given, receives what `topics_of` returns (every topic of the bag -> its type) as the bag is
    opened, before the first message: one opening of the bag gives both.
    """
    path = Path(path)
    if not is_bag(path):
        raise BagError(f"{path} is not a rosbag2 bag (a folder with metadata.yaml and an .mcap file)")
    store = vpr_typestore()
    read: Counter[str] = Counter()
    expected: Counter[str] = Counter()
    error = ""
    try:
        with Reader(path) as reader:
            if topic_types is not None:
                topic_types.update({c.topic: c.msgtype for c in reader.connections})
            connections = [c for c in reader.connections if topics is None or c.topic in topics]
            if topics is not None:
                check_types(path, connections)
            if not connections:  # rosbags reads an empty selection as "every connection"
                return
            for c in connections:
                expected[c.topic] += c.msgcount
            try:
                for connection, timestamp, raw in reader.messages(connections=connections):
                    msg = store.deserialize_cdr(raw, connection.msgtype)
                    read[connection.topic] += 1
                    yield connection.topic, timestamp, msg
            except Exception as failure:  # rosbags raises several types for truncated or corrupt files
                error = f"{type(failure).__name__}: {failure}"
    except BagError:
        raise
    except Exception as failure:
        raise BagError(f"cannot read bag {path}: {type(failure).__name__}: {failure} (truncated or corrupt?)") \
            from failure
    if error or any(read[t] < n for t, n in expected.items()):
        short = ShortRead(path, {t: read[t] for t in expected}, dict(expected), error)
        if short_reads is None:
            raise PartialBagError(short)
        short_reads.append(short)


def topics_of(path: str | Path) -> dict[str, str]:
    """topic -> message type of a bag."""
    try:
        with Reader(Path(path)) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception as error:
        raise BagError(f"cannot read bag {path}: {type(error).__name__}: {error}") from error


class BagWriter:
    """Write messages to a new MCAP bag: `with BagWriter(path) as bag: bag.write(topic, type, msg, t_ns)`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; remove it or choose another output folder")
        self.store = vpr_typestore()
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, Any] = {}

    def __enter__(self) -> "BagWriter":
        self._writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self._writer.close()

    def write(self, topic: str, msgtype: str, msg: Any, timestamp_ns: int) -> None:
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        self._writer.write(self._connections[topic], int(timestamp_ns), self.store.serialize_cdr(msg, msgtype))

    @property
    def types(self) -> Any:
        return self.store.types
