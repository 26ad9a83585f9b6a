"""Conventions of the dataset bags that `vpr-import` writes, shared by every reader.

Topics and their types:
- /vpr/query/image (sensor_msgs/Image, rgb8) or /vpr/query/image/compressed (sensor_msgs/CompressedImage, jpeg):
  the query frames; header.stamp = query_stamp_ns(query index), header.frame_id = "camera".
- /vpr/reference/image (vpr_msgs/ReferenceImage): the reference map, one message per reference id.
- /vpr/ground_truth (vpr_msgs/GroundTruth): per query, the reference ids that count as correct;
  its header stamp equals the query image's.
- /vpr/ballots (vpr_msgs/Ballot): in a ballots bag, one ballot per technique per query.
Query stamps are deterministic: query i is stamped QUERY_START_NS + i * QUERY_PERIOD_NS (10 Hz), so
a technique that replays precomputed results maps a frame to its query index by its stamp alone.
"""
from __future__ import annotations

QUERY_TOPIC = "/vpr/query/image"
QUERY_COMPRESSED_TOPIC = "/vpr/query/image/compressed"
REFERENCE_TOPIC = "/vpr/reference/image"
GROUND_TRUTH_TOPIC = "/vpr/ground_truth"
BALLOT_TOPIC = "/vpr/ballots"
MATCH_TOPIC = "/vpr/place_match"

QUERY_START_NS = 1_600_000_000 * 1_000_000_000
QUERY_PERIOD_NS = 100_000_000
REFERENCE_START_NS = 1_500_000_000 * 1_000_000_000


def query_stamp_ns(index: int) -> int:
    """The header stamp of query `index` in an imported dataset."""
    return QUERY_START_NS + int(index) * QUERY_PERIOD_NS


def query_index(stamp_ns: int) -> int | None:
    """The query index an imported stamp encodes, or None when the stamp is not on the grid."""
    offset = int(stamp_ns) - QUERY_START_NS
    if offset < 0 or offset % QUERY_PERIOD_NS:
        return None
    return offset // QUERY_PERIOD_NS
