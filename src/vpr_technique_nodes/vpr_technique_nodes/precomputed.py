"""Precomputed: replay a VPR-Bench similarity matrix, so published techniques join the live ensemble.

A VPR-Bench `precomputed_data_corrected.npy` holds a (queries x references) similarity matrix of
one technique on one dataset (format: ../shared/data/vpr-bench/README.md). A frame is mapped to its
query row by its header stamp (the importer's convention, `vpr_msgs_py.dataset.query_index`), never
by arrival order; a frame whose stamp maps to no row is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vpr_msgs_py.dataset import query_index
from vpr_technique_nodes.technique import Query, Ranking, Technique, TechniqueError, top_k


def load_vpr_bench_matrix(path: str | Path) -> np.ndarray:
    """The (queries, references) similarity matrix of a VPR-Bench precomputed file."""
    path = Path(path)
    if not path.is_file():
        raise TechniqueError(f"precomputed: no file {path}; name a VPR-Bench precomputed_data_corrected.npy")
    try:
        data = np.load(path, allow_pickle=True, encoding="latin1")
        matrix = np.asarray(data[3], dtype=np.float32)
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same advice
        raise TechniqueError(f"precomputed: cannot read {path} as a VPR-Bench precomputed file: {error}") from error
    if matrix.ndim != 2 or not np.isfinite(matrix).all():
        raise TechniqueError(f"precomputed: {path} item 3 is not a finite (queries x references) matrix")
    return matrix


@dataclass
class Precomputed(Technique):
    matrix_path: str = ""
    label: str = "precomputed"  # the technique name its ballots carry, e.g. "NetVLAD"
    matrix: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.name = self.label
        if self.matrix is None:
            self.matrix = load_vpr_bench_matrix(self.matrix_path)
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
