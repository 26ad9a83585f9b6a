"""A bag as the evaluator's tools use it, read once: `read_bag` opens the bag one time and reads, in one
pass, every message of the topics of `vpr_msgs_py.dataset` that vpr-evaluate and vpr-ballots take
(ballots, ground truth, query images and poses, reference images and the map's origin) into a
`BagInput`; the later steps (grouping bags into datasets, tabulating ballots, running techniques on
the images, localisation) take it as an argument and read no bag. Images stay undecoded until a step
asks for them (`query_frames`, `reference_map`).
`short_reads` (vpr-evaluate --allow-partial): where a bag read short is recorded instead of refused
(see `vpr_msgs_py.bags.read_messages`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vpr_msgs_py.bags import ShortRead, ShortReads, read_messages
from vpr_msgs_py.dataset import (BALLOT_TOPIC, GROUND_TRUTH_TOPIC, MAP_ORIGIN_TOPIC, QUERY_COMPRESSED_TOPIC,
                                 QUERY_POSE_TOPIC, QUERY_TOPIC, REFERENCE_TOPIC)
from vpr_msgs_py.dataset_bags import (MapPoses, Pose, QueryFrame, ReferenceMap, map_poses_of, pose_of, query_frames_of,
                                      reference_map_of)
from vpr_msgs_py.stamps import stamp_to_ns

Reads = ShortReads | list[ShortRead] | None
IMAGE_TOPICS = (QUERY_TOPIC, QUERY_COMPRESSED_TOPIC)
READ_TOPICS = [BALLOT_TOPIC, GROUND_TRUTH_TOPIC, *IMAGE_TOPICS, QUERY_POSE_TOPIC, REFERENCE_TOPIC, MAP_ORIGIN_TOPIC]


@dataclass(frozen=True, eq=False)
class BagInput:
    """What one bag holds for the evaluator, each topic's messages in the bag's order."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)  # every topic of the bag -> its message type
    ballots: list[Any] = field(default_factory=list)  # vpr_msgs/Ballot messages
    truth: dict[int, set[int]] = field(default_factory=dict)  # header stamp -> correct reference ids (the last message)
    query_indices: dict[int, int] = field(default_factory=dict)  # header stamp -> its ground truth's query index
    query_poses: dict[int, Pose] = field(default_factory=dict)  # header stamp -> the query's true pose
    images: list[tuple[str, int, Any]] = field(default_factory=list)  # query image messages, undecoded
    references: list[tuple[str, int, Any]] = field(default_factory=list)  # reference images, undecoded
    origin: list[tuple[str, int, Any]] = field(default_factory=list)  # the map's origin (NavSatFix) messages

    @property
    def has_ballots(self) -> bool:
        return BALLOT_TOPIC in self.topics

    @property
    def has_images(self) -> bool:
        return any(t in self.topics for t in IMAGE_TOPICS)

    @property
    def has_map(self) -> bool:
        return REFERENCE_TOPIC in self.topics

    def first_reference_set(self) -> str:
        """The reference set its first reference image names ("" without one)."""
        return str(self.references[0][2].reference_set) if self.references else ""

    def query_frames(self) -> list[QueryFrame]:
        """The query images, decoded, in header-stamp order (`dataset_bags.query_frames_of`)."""
        return query_frames_of(self.path, self.images)

    def reference_map(self) -> ReferenceMap:
        """The reference images, decoded, by reference id (`dataset_bags.reference_map_of`)."""
        return reference_map_of(self.path, self.references)

    def map_poses(self) -> MapPoses:
        """The references' poses and the map's origin (`dataset_bags.map_poses_of`); no image is decoded."""
        return map_poses_of(self.path, self.references + self.origin)


def read_bag(path: str | Path, short_reads: Reads = None) -> BagInput:
    """The bag at `path`, opened once and read in one pass (see the module)."""
    bag = BagInput(Path(path))
    for record in read_messages(bag.path, READ_TOPICS, short_reads, topic_types=bag.topics):
        topic, _, msg = record
        if topic == BALLOT_TOPIC:
            bag.ballots.append(msg)
        elif topic == GROUND_TRUTH_TOPIC:
            stamp = stamp_to_ns(msg.header.stamp)
            bag.truth[stamp] = set(int(i) for i in msg.correct_ids)
            bag.query_indices[stamp] = int(msg.query_index)
        elif topic == QUERY_POSE_TOPIC:
            bag.query_poses[stamp_to_ns(msg.header.stamp)] = pose_of(msg.pose)
        elif topic == REFERENCE_TOPIC:
            bag.references.append(record)
        elif topic == MAP_ORIGIN_TOPIC:
            bag.origin.append(record)
        else:
            bag.images.append(record)
    return bag
