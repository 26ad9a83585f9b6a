"""RegionVLAD (Khaliq et al., "A holistic visual place recognition approach using lightweight CNNs
for significant viewpoint and appearance changes", T-RO 2019), as VPR-Bench runs it (Zaffar et al.,
IJCV 2021; VPR-Bench VPR_Techniques/RegionVLAD/RegionVLAD.py, N = 400 regions, V = 256 words, layer
conv3):

- input: the OpenCV image through Caffe's Transformer to 3 x 227 x 227, 0..255, less the per-channel
  means of places365CNN_mean.binaryproto; VPR-Bench hands the Transformer the BGR image, whose channel
  swap makes it RGB: kept (`caffe_input`);
- features: AlexNet-Places365's conv3 after its in-place ReLU, 384 x 13 x 13;
- regions (getROIs): in each channel, the 8-connected regions of equal integer part (skimage's
  `label` casts the float map to integers; 0 is background), each with its bounding box and its
  energy, the mean activation over its pixels (`regionprops`' mean_intensity); the N regions of
  highest energy, in channel order then label order (raster order of a region's first pixel) among
  equal energies; a region whose energy equals an earlier region's takes the earlier one's box
  (VPR-Bench finds boxes by `list.index(energy)`);
- region descriptors: the sum of the 384-channel local descriptors over each box; with fewer than N
  regions the remaining rows are zero and are encoded too, as in VPR-Bench;
- VLAD: each region descriptor's nearest word (Euclidean), the residuals summed per word, signed
  square root, one L2 normalisation: 256 x 384 = 98,304 values;
- similarity: the dot product (VPR-Bench's einsum over the (256, 384) arrays).

The vocabulary is VPR-Bench's Vocabulary_400_Protocol2.pkl (VPR_Techniques/RegionVLAD/Vocabulary/): a
pickled dict vocabulary[N][V]["conv3"] of scikit-learn KMeans objects. `load_vocabulary` reads it
without scikit-learn, through an unpickler that builds nothing but numpy arrays, containers and a
plain stand-in for the estimator (`VocabularyUnpickler`: `vpr_msgs_py.numeric_pickle`'s allow-list, widened;
any other class is refused), and keeps `cluster_centers_`; a .npy
array (words x channels) of the centres is accepted as well.
"""
from __future__ import annotations

import builtins
import collections
import copyreg
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vpr_msgs_py.numeric_pickle import NumericUnpickler, RefusedPickle
from vpr_technique_nodes.caffe_input import mean_for_input, transformer_input
from vpr_technique_nodes.caffe_nets import state_shapes
from vpr_technique_nodes.caffe_technique import VPR_BENCH, CaffeTechnique
from vpr_technique_nodes.technique import TechniqueError

LAYER = "conv3"
VOCABULARY_ADVICE = (f"set the `vocabulary` parameter to VPR-Bench's Vocabulary_400_Protocol2.pkl "
                     f"(VPR_Techniques/RegionVLAD/Vocabulary/ in {VPR_BENCH}) or a .npy of its centres "
                     f"(words x channels)")


# ---- regions -------------------------------------------------------------------------------------

def equal_value_components(levels: np.ndarray) -> np.ndarray:
    """(C, H, W) labels of (C, H, W) integer maps: in each channel, a pixel of nonzero level gets the
    smallest row-major index (y * W + x) of its 8-connected component of equal level; level 0 gets H * W."""
    channels, height, width = levels.shape
    background = height * width
    index = np.broadcast_to(np.arange(background).reshape(height, width), levels.shape)
    labels = np.where(levels != 0, index, background)
    shifts = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]
    padded_levels = np.pad(levels, ((0, 0), (1, 1), (1, 1)))
    same = [(padded_levels[:, 1 + dy : 1 + dy + height, 1 + dx : 1 + dx + width] == levels) & (levels != 0)
            for dy, dx in shifts]
    while True:
        padded = np.pad(labels, ((0, 0), (1, 1), (1, 1)), constant_values=background)
        new = labels
        for (dy, dx), linked in zip(shifts, same):
            new = np.where(linked, np.minimum(new, padded[:, 1 + dy : 1 + dy + height, 1 + dx : 1 + dx + width]), new)
        flat = new.reshape(channels, -1)  # pointer jumping: a label names a pixel of the same component
        new = np.take_along_axis(np.concatenate([flat, np.full((channels, 1), background)], axis=1), flat, axis=1)
        new = new.reshape(levels.shape)
        if np.array_equal(new, labels):
            return labels
        labels = new


def regions(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Energies (k,) and boxes (k, 4: row0, col0, row1, col1, ends exclusive) of the regions of a
    (C, H, W) feature map, in channel order, then label order (module docstring)."""
    channels, height, width = features.shape
    labels = equal_value_components(features.astype(np.intp))  # skimage.measure.label's cast
    c, y, x = np.nonzero(labels < height * width)
    if len(c) == 0:
        return np.zeros(0), np.zeros((0, 4), np.int64)
    _, region = np.unique(c * (height * width) + labels[c, y, x], return_inverse=True)
    order = np.argsort(region, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(region[order]) != 0])
    y, x = y[order], x[order]
    sums = np.add.reduceat(features[c[order], y, x].astype(np.float64), starts)
    energies = sums / np.diff(np.r_[starts, len(order)])
    boxes = np.stack([np.minimum.reduceat(y, starts), np.minimum.reduceat(x, starts),
                      np.maximum.reduceat(y, starts) + 1, np.maximum.reduceat(x, starts) + 1], axis=1)
    return energies, boxes


def strongest_boxes(energies: np.ndarray, boxes: np.ndarray, count: int) -> np.ndarray:
    """The boxes of the `count` highest energies (a stable descending sort); a tied energy maps to the
    box of its first region, as VPR-Bench's `clustersEnergies_Ej.index(energy)` does."""
    chosen = energies[np.argsort(-energies, kind="stable")[:count]]
    values, first = np.unique(energies, return_index=True)
    return boxes[first[np.searchsorted(values, chosen)]]


def region_descriptors(features: np.ndarray, count: int) -> np.ndarray:
    """(count, C) region descriptors of a (C, H, W) feature map: the sums of the local descriptors
    over the strongest regions' boxes, zero rows past the regions found."""
    energies, boxes = regions(features)
    boxes = strongest_boxes(energies, boxes, count)
    integral = np.zeros((features.shape[1] + 1, features.shape[2] + 1, features.shape[0]))
    integral[1:, 1:] = features.transpose(1, 2, 0).astype(np.float64).cumsum(0).cumsum(1)
    y0, x0, y1, x1 = boxes.T
    out = np.zeros((count, features.shape[0]))
    out[: len(boxes)] = integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]
    return out


def vlad(descriptors: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """VPR-Bench's getVLAD, flattened: residuals to the nearest centre summed per centre, signed
    square root, L2-normalised (a zero vector stays zero)."""
    distances = (descriptors ** 2).sum(1)[:, None] - 2 * descriptors @ centres.T + (centres ** 2).sum(1)[None]
    nearest = np.argmin(distances, axis=1)
    onehot = np.zeros((len(descriptors), len(centres)))
    onehot[np.arange(len(descriptors)), nearest] = 1.0
    residuals = onehot.T @ descriptors - onehot.sum(0)[:, None] * centres
    flat = residuals.ravel()
    flat = np.sign(flat) * np.sqrt(np.abs(flat))
    norm = np.linalg.norm(flat)
    return flat / norm if norm > 0 else flat


# ---- the vocabulary ----------------------------------------------------------------------------------

class EstimatorState:
    """Stands in for a pickled scikit-learn estimator: keeps its attributes, runs none of its code."""

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, dict):
            self.__dict__.update(state)


class VocabularyUnpickler(NumericUnpickler):
    """`NumericUnpickler`'s numpy arrays, and what a vocabulary holds besides (module docstring): scikit-learn
    estimators as `EstimatorState`s, Python 2's containers and numbers; any other global is refused."""

    READS = "only numpy arrays, containers, numbers and scikit-learn estimators are read from a vocabulary"
    BUILTINS = {"object", "list", "dict", "set", "frozenset", "tuple", "int", "float", "bool", "str", "bytes"}

    def allowed(self, module: str, name: str) -> Any | None:
        if module.split(".")[0] == "sklearn":
            return EstimatorState
        if module == "collections" and name in ("defaultdict", "OrderedDict"):
            return getattr(collections, name)
        if module in ("copy_reg", "copyreg") and name == "_reconstructor":
            return copyreg._reconstructor
        if module in ("__builtin__", "builtins") and name in self.BUILTINS:
            return getattr(builtins, name)
        return super().allowed(module, name)


def load_vocabulary(path: str | Path, regions: int, words: int, layer: str = LAYER) -> np.ndarray:
    """(words, channels) centres: vocabulary[regions][words][layer].cluster_centers_ of a VPR-Bench
    pickle, or a .npy array."""
    if not path:
        raise TechniqueError(f"regionvlad needs a vocabulary: {VOCABULARY_ADVICE}")
    path = Path(path)
    if not path.is_file():
        raise TechniqueError(f"regionvlad: vocabulary file {path} does not exist ({VOCABULARY_ADVICE})")
    if path.read_bytes()[:6] == b"\x93NUMPY":
        try:
            centres = np.load(path, allow_pickle=False)
        except ValueError as error:
            raise TechniqueError(f"regionvlad: {path} is not a numeric .npy array: {error}") from error
    else:
        try:
            with open(path, "rb") as f:
                vocabulary = VocabularyUnpickler(f, path, encoding="latin1").load()
        except RefusedPickle as error:
            raise TechniqueError(f"regionvlad: {error} ({VOCABULARY_ADVICE})") from error
        except Exception as error:  # noqa: BLE001 - any unreadable pickle gets the same advice
            raise TechniqueError(f"regionvlad: cannot read {path} as a VPR-Bench vocabulary: {error}") from error
        try:
            estimator = vocabulary[regions][words][layer]
            centres = np.asarray(estimator.cluster_centers_)
        except (KeyError, TypeError, IndexError, AttributeError) as error:
            keys = sorted(vocabulary) if isinstance(vocabulary, dict) else type(vocabulary).__name__
            raise TechniqueError(f"regionvlad: {path} has no KMeans at [{regions}][{words}][{layer!r}] "
                                 f"(its first keys: {keys}); set `regions` and `words` to one it has") from error
    if centres.ndim != 2 or centres.shape[0] != words or not np.issubdtype(centres.dtype, np.number):
        raise TechniqueError(f"regionvlad: {path} holds centres of shape {centres.shape}; {words} words "
                             f"(`words`) x channels were expected")
    return centres.astype(np.float64)


# ---- the technique ------------------------------------------------------------------------------------

@dataclass
class RegionVlad(CaffeTechnique):
    vocabulary: str = ""
    regions: int = 400
    words: int = 256
    centres: np.ndarray | None = field(default=None, init=False, repr=False)
    input_mean: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.name = "regionvlad"
        super().__post_init__()
        centres = load_vocabulary(self.vocabulary, self.regions, self.words)
        channels = state_shapes(self.net)[f"{LAYER}.weight"][0]
        if centres.shape[1] != channels:
            raise TechniqueError(f"regionvlad: {self.vocabulary} has {centres.shape[1]}-dimensional words, "
                                 f"but {LAYER} has {channels} channels (width={self.width})")
        self.centres = centres
        per_channel = self.mean.reshape(len(self.mean), -1).mean(axis=1)  # VPR-Bench: mean.mean(1).mean(1)
        self.input_mean = mean_for_input(per_channel, *self.net.input_shape[1:])

    def parameters(self) -> dict[str, Any]:
        vocabulary = Path(self.vocabulary)
        return {**super().parameters(), "vocabulary": str(vocabulary.resolve()),
                "vocabulary_mtime": vocabulary.stat().st_mtime_ns, "regions": self.regions, "words": self.words}

    def network_input(self, image: np.ndarray) -> np.ndarray:
        return transformer_input(image, self.input_mean, *self.net.input_shape[1:], network_sees="rgb")

    def descriptors(self, output: np.ndarray) -> np.ndarray:
        return np.stack([vlad(region_descriptors(features, self.regions), self.centres) for features in output])
