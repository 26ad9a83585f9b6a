"""Precomputed: replay a VPR-Bench similarity matrix, so published techniques join the live ensemble.

`matrix_path` is a VPR-Bench `precomputed_data_corrected.npy` (a (queries x references) similarity
matrix of one technique on one dataset; format: ../shared/data/vpr-bench/README.md), or a ballots
bag written by `vpr-import ballots` (then the technique `label`'s recorded top-K, as in the bundled
bags/corridor_ballots; its ranks beyond K score -inf). A frame is mapped to its
query row by its header stamp (the importer's convention, `vpr_msgs_py.dataset.query_index`), never
by arrival order; a frame whose stamp maps to no row is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vpr_msgs_py.bags import BagError, is_bag, read_messages
from vpr_msgs_py.dataset import BALLOT_TOPIC, query_index
from vpr_msgs_py.numeric_pickle import RefusedPickle, load_npy
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_technique_nodes.technique import Query, Ranking, Technique, TechniqueError, top_k


def load_ballots_matrix(path: Path, label: str) -> np.ndarray:
    """(queries, references) matrix of a ballots bag: each query row holds the technique's recorded
    scores at its ranked ids and -inf elsewhere."""
    rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    references = 0
    try:
        for _, _, msg in read_messages(path, [BALLOT_TOPIC]):
            if msg.technique == label:
                index = query_index(stamp_to_ns(msg.header.stamp))
                if index is not None:
                    rows[index] = (np.asarray(msg.ids, np.int64), np.asarray(msg.scores, np.float32))
                    references = max(references, int(msg.reference_count))
    except BagError as error:
        raise TechniqueError(f"precomputed: {error}") from error
    if not rows:
        raise TechniqueError(f"precomputed: {path} has no ballots of technique {label!r}; set `label` to one it has")
    matrix = np.full((max(rows) + 1, references or max(int(i.max()) for i, _ in rows.values()) + 1), -np.inf, np.float32)
    for index, (ids, scores) in rows.items():
        matrix[index, ids] = scores
    return matrix


def load_vpr_bench_matrix(path: str | Path) -> np.ndarray:
    """The (queries, references) similarity matrix of a VPR-Bench precomputed file (read by
    `vpr_msgs_py.numeric_pickle.load_npy`: arrays of numbers only, no code of the file is run)."""
    path = Path(path)
    if not path.is_file():
        raise TechniqueError(f"precomputed: no file {path}; name a VPR-Bench precomputed_data_corrected.npy")
    try:
        data = load_npy(path)
        matrix = np.asarray(data[3], dtype=np.float32)
    except RefusedPickle as error:
        raise TechniqueError(f"precomputed: {error}; name a VPR-Bench precomputed_data_corrected.npy") from error
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same advice
        raise TechniqueError(f"precomputed: cannot read {path} as a VPR-Bench precomputed file: {error}") from error
    if matrix.ndim != 2 or np.isnan(matrix).any():
        raise TechniqueError(f"precomputed: {path} item 3 is not a finite (queries x references) matrix")
    return matrix


@dataclass
class Precomputed(Technique):
    matrix_path: str = ""
    label: str = "precomputed"  # the technique name its ballots carry, e.g. "NetVLAD"
    cycle: bool = False  # map query index i to row i mod rows (for a looping player, as in the benchmark)
    matrix: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.name = self.label
        if self.matrix is None:
            path = Path(self.matrix_path)
            self.matrix = load_ballots_matrix(path, self.label) if is_bag(path) else load_vpr_bench_matrix(path)
        self.references = np.zeros((self.matrix.shape[1], 0), np.float32)  # the map is the matrix's columns

    def parameters(self) -> dict[str, Any]:
        return {"matrix": self.matrix_path}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        raise TechniqueError("precomputed replays a matrix; it describes no images")

    def fit(self, images: Sequence[np.ndarray], descriptors: np.ndarray | None = None) -> None:
        if len(images) and len(images) != self.matrix.shape[1]:
            raise TechniqueError(
                f"precomputed: the reference set has {len(images)} images but the matrix {self.matrix_path} "
                f"has {self.matrix.shape[1]} reference columns"
            )

    def row(self, stamp_ns: int) -> int:
        index = query_index(stamp_ns)
        if index is not None and self.cycle:
            index %= len(self.matrix)
        if index is None or index >= len(self.matrix):
            raise TechniqueError(
                f"precomputed: stamp {stamp_ns} ns maps to no query row of {self.matrix_path} "
                f"({len(self.matrix)} queries); replay a bag written by vpr-import"
            )
        return index

    def rank(self, query: Query, k: int) -> Ranking:
        return top_k(self.matrix[self.row(query.stamp_ns)], k)

    def similarity_matrix(self, images: Sequence[np.ndarray], batch: int = 64) -> np.ndarray:
        return self.matrix[: len(images)]
