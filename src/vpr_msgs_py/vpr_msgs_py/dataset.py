"""Conventions of the dataset bags that `vpr-import` writes, shared by every reader and writer.

Topics and their types:
- /vpr/query/image (sensor_msgs/Image) or /vpr/query/image/compressed (sensor_msgs/CompressedImage):
  the query frames; header.stamp identifies the frame, header.frame_id is the camera's.
- /vpr/query/pose (geometry_msgs/PoseStamped): the true pose of a query frame, when known; its
  header stamp equals the query image's, its frame_id is the map's frame.
- /vpr/reference/image (vpr_msgs/ReferenceImage): the reference map, one message per reference id;
  header.frame_id is the frame of the references' poses (pose_valid says whether one is known).
- /vpr/map/origin (sensor_msgs/NavSatFix): in a map whose poses come from GNSS fixes, the geodetic
  origin of its local east-north-up frame (so later runs are converted around the same point).
- /vpr/ground_truth (vpr_msgs/GroundTruth): per query, the reference ids that count as correct;
  its header stamp equals the query image's.
- /vpr/ballots (vpr_msgs/Ballot): in a ballots bag, one ballot per technique per query.

Layouts (each plays with `ros2 bag play` without idle gaps):
- dataset bag (`vpr-import dataset`, a VPR-Bench folder): the map, then the queries and ground truth.
  Query i is stamped query_stamp_ns(i) = QUERY_START_NS + i * QUERY_PERIOD_NS (10 Hz), so a technique
  that replays precomputed results maps a frame to its query index by its stamp alone; reference i
  of R is stamped reference_stamp_ns(i, R): 1 ms apart, the last one 1 ms before the first query.
- map bag (`vpr-import route`, `vpr-import folder`): references only. A route map keeps each image's
  original header stamp and logs the references 1 ms apart from the first one's stamp; a folder map
  has no stamps of its own and uses reference_stamp_ns.
- query bag (`vpr-import route ... --map MAP`): queries with their original stamps (log time = header
  stamp), their poses and the ground truth against MAP; the map stays in its own bag. A folder's query
  bag (`vpr-import folder ... --map MAP`) has no stamps of its own and uses query_stamp_ns.
- ballots bag (`vpr-import ballots`): ballots and ground truth on the query-stamp grid.
"""
from __future__ import annotations

import re
from decimal import Decimal
from typing import Iterable

QUERY_TOPIC = "/vpr/query/image"
QUERY_COMPRESSED_TOPIC = "/vpr/query/image/compressed"
QUERY_POSE_TOPIC = "/vpr/query/pose"
REFERENCE_TOPIC = "/vpr/reference/image"
MAP_ORIGIN_TOPIC = "/vpr/map/origin"
GROUND_TRUTH_TOPIC = "/vpr/ground_truth"
BALLOT_TOPIC = "/vpr/ballots"
MATCH_TOPIC = "/vpr/place_match"

QUERY_START_NS = 1_600_000_000 * 1_000_000_000
QUERY_PERIOD_NS = 100_000_000
REFERENCE_PERIOD_NS = 1_000_000


def query_stamp_ns(index: int) -> int:
    """The header stamp of query `index` in an imported dataset."""
    return QUERY_START_NS + int(index) * QUERY_PERIOD_NS


def query_index(stamp_ns: int) -> int | None:
    """The query index an imported stamp encodes, or None when the stamp is not on the grid."""
    offset = int(stamp_ns) - QUERY_START_NS
    if offset < 0 or offset % QUERY_PERIOD_NS:
        return None
    return offset // QUERY_PERIOD_NS


def reference_stamp_ns(index: int, count: int) -> int:
    """The stamp of reference `index` of `count` in a bag whose references have no stamps of their own:
    1 ms apart, the last one 1 ms before QUERY_START_NS (the map plays just before the queries)."""
    return QUERY_START_NS - (int(count) - int(index)) * REFERENCE_PERIOD_NS


_NUMBER = re.compile(r"(?<![\d.])\d+\.\d+(?![\d.])|\d+")  # a decimal INT.FRAC (not part of 1.2.3), or an integer


def image_order(names: Iterable[str]) -> tuple[list[str], bool]:
    """File names in natural order, and whether that order was possible.

    Natural order sorts by the last number in a name's stem, ties by the name: an integer (VPR-Bench's
    `int(stem)` for `0.jpg ... 999.jpg`; `image_12.png` -> 12) or a decimal INT.FRAC, compared as a
    decimal (`12.25.jpg` before `12.5.jpg`). Names like SEC.NANOSEC whose fractions differ in length
    are ambiguous: when their order as decimals differs from their order as (SEC, NANOSEC) integer
    pairs (12.5 s vs 12 s + 5 ns), ValueError names two such names, never a guess. When some name holds
    no number the names keep text order and the second value is False (callers say so: the order may
    not be the recording's).
    """
    names = list(names)
    numbers = [_NUMBER.findall(name.rsplit(".", 1)[0]) for name in names]
    if not all(numbers):
        return sorted(names), False
    last = [found[-1] for found in numbers]
    if not any("." in n for n in last):  # integers only: the two orders are one (a 100,000-image map sorts once)
        return [name for _, name in sorted((int(n), name) for n, name in zip(last, names))], True
    by_decimal = [name for _, name in sorted((Decimal(n), name) for n, name in zip(last, names))]
    by_stamp = [name for _, name in sorted((tuple(int(p) for p in n.split(".")) + (0,), name)
                                           for n, name in zip(last, names))]
    if by_decimal != by_stamp:
        first, second = next((a, b) for a, b in zip(by_decimal, by_stamp) if a != b)
        raise ValueError(f"{first} and {second} are ordered one way as decimals and the other way as SEC.NANOSEC "
                         "stamps (their fractions differ in length); zero-pad every fraction to the same number of "
                         "digits (e.g. 12.000000005) so that the order is certain")
    return by_decimal, True
