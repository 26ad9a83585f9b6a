"""Technique names -> constructors, and the parameters each accepts (what the node declares)."""
from __future__ import annotations

from typing import Any, Callable

from vpr_msgs_py.parameters import Floats, Ints
from vpr_technique_nodes.technique import Technique, TechniqueError


def _hog(**p):
    from vpr_technique_nodes.hog import Hog
    return Hog(**p)


def _cohog(**p):
    from vpr_technique_nodes.cohog import CoHog
    return CoHog(**p)


def _sad(**p):
    from vpr_technique_nodes.sad import Sad
    return Sad(**p)


def _precomputed(**p):
    from vpr_technique_nodes.precomputed import Precomputed
    return Precomputed(**p)


def _alexnet(**p):
    from vpr_technique_nodes.cnn import AlexNet
    return AlexNet(**p)


def _netvlad(**p):
    from vpr_technique_nodes.cnn import NetVlad
    return NetVlad(**p)


def _amosnet(**p):
    from vpr_technique_nodes.amosnet import AmosNet
    return AmosNet(**p)


def _hybridnet(**p):
    from vpr_technique_nodes.amosnet import HybridNet
    return HybridNet(**p)


def _calc(**p):
    from vpr_technique_nodes.calc import Calc
    return Calc(**p)


def _regionvlad(**p):
    from vpr_technique_nodes.regionvlad import RegionVlad
    return RegionVlad(**p)


def _model(**p):
    from vpr_technique_nodes.model import Model
    return Model(**p)


# name -> (constructor, {parameter: default}) ; the defaults are the published configurations
TECHNIQUES: dict[str, tuple[Callable[..., Technique], dict[str, Any]]] = {
    "hog": (_hog, {"size": 512, "block": 16, "stride": 8, "cell": 16, "bins": 9, "color": True, "dims": -1,
                   "rerank": 0}),  # dims -1: compact above technique.COMPACT_FROM references
    "cohog": (_cohog, {"cell": 16, "bins": 8, "entropy_threshold": 0.4, "candidates": -1}),  # 0: all; -1: auto
    "sad": (_sad, {"width": 32, "height": 24, "patch": 8}),
    "precomputed": (_precomputed, {"matrix_path": "", "label": "precomputed", "cycle": False}),
    "alexnet": (_alexnet, {"weights": "", "device": "cpu", "width": 1}),
    "netvlad": (_netvlad, {"weights": "", "device": "cpu", "width": 1, "clusters": 64}),
    # VPR-Bench's Caffe techniques, from files `vpr-weights convert` writes
    "amosnet": (_amosnet, {"weights": "", "device": "cpu", "width": 1}),
    "hybridnet": (_hybridnet, {"weights": "", "device": "cpu", "width": 1}),
    "calc": (_calc, {"weights": "", "device": "cpu", "width": 1}),
    "regionvlad": (_regionvlad, {"weights": "", "vocabulary": "", "device": "cpu", "width": 1, "regions": 400, "words": 256}),
    # any TorchScript or ONNX global-descriptor network; "", [] and 0: not set (the sidecar's, else the default)
    "model": (_model, {"model": "", "input_size": Ints(), "resize": "", "mean": Floats(), "std": Floats(), "colour": "",
                       "normalise": True, "batch": 0, "device": "cpu", "dims": 0, "rerank": 0}),  # dims 0: a network's
    # descriptor as it is (learnt compact already); dims:=N projects a long one, as for hog
}


def create(name: str, **parameters: Any) -> Technique:
    """A technique by name with the given parameters (unknown ones are an error naming the valid ones)."""
    if name not in TECHNIQUES:
        raise TechniqueError(f"unknown technique {name!r}; valid techniques: {', '.join(TECHNIQUES)}")
    constructor, defaults = TECHNIQUES[name]
    unknown = set(parameters) - set(defaults)
    if unknown:
        raise TechniqueError(f"technique {name!r} has no parameter(s) {sorted(unknown)}; its parameters: {', '.join(defaults)}")
    return constructor(**{**defaults, **parameters})
