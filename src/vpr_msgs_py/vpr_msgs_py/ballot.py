"""`BallotData`: one technique's top-K vote for one frame, as numpy arrays, and its validation."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpr_msgs_py.errors import InvalidBallotError

UINT32_MAX = 2**32 - 1


def validate_ballot(technique: str, ids: np.ndarray, scores: np.ndarray, reference_count: int = 0) -> None:
    """Raise InvalidBallotError unless the ballot keeps the Ballot.msg contract.

    The contract: a non-empty technique name; ids and scores of equal length; ids unique, in
    [0, 2**32) and below `reference_count` when that is known (non-zero); scores finite.
    """
    if not technique:
        raise InvalidBallotError("ballot has an empty technique name; set Ballot.technique")
    ids = np.asarray(ids)
    scores = np.asarray(scores)
    if ids.ndim != 1 or scores.ndim != 1:
        raise InvalidBallotError(f"ballot of '{technique}': ids and scores must be 1-D sequences")
    if len(ids) != len(scores):
        raise InvalidBallotError(
            f"ballot of '{technique}' has {len(ids)} ids but {len(scores)} scores; they must have the same length"
        )
    if len(ids):
        if ids.dtype.kind not in "iu":
            raise InvalidBallotError(f"ballot of '{technique}': ids must be integers, got {ids.dtype}")
        if ids.min() < 0 or ids.max() > UINT32_MAX:
            raise InvalidBallotError(f"ballot of '{technique}' has ids outside [0, 2**32): {ids.min()}..{ids.max()}")
        if reference_count and ids.max() >= reference_count:
            raise InvalidBallotError(
                f"ballot of '{technique}' names reference id {int(ids.max())}, "
                f"but its reference set has only {reference_count} references"
            )
        unique, counts = np.unique(ids, return_counts=True)
        if len(unique) != len(ids):
            raise InvalidBallotError(
                f"ballot of '{technique}' lists reference id(s) {unique[counts > 1].tolist()} more than once"
            )
        if not np.all(np.isfinite(scores)):
            raise InvalidBallotError(f"ballot of '{technique}' has NaN or infinite scores")


@dataclass(frozen=True, eq=False)
class BallotData:
    """A validated ballot (compared by identity: its fields are arrays). `stamp_ns` is the query image's header stamp in nanoseconds."""

    stamp_ns: int
    technique: str
    reference_set: str
    ids: np.ndarray
    scores: np.ndarray
    compute_time: float = 0.0
    reference_count: int = 0
    frame_id: str = ""

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids)
        if ids.size == 0:
            ids = ids.astype(np.int64)
        scores = np.asarray(self.scores, dtype=np.float64)
        validate_ballot(self.technique, ids, scores, self.reference_count)
        object.__setattr__(self, "ids", ids.astype(np.uint32))
        object.__setattr__(self, "scores", scores.astype(np.float32))

    @property
    def k(self) -> int:
        """Number of ranked ids."""
        return len(self.ids)
