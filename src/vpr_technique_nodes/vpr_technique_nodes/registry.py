"""Technique names -> constructors, and the parameters each accepts (what the node declares).

Each constructor imports its technique's module when it is called, so that a node or the evaluator
loads only the techniques it runs and their libraries (torch, onnxruntime, protobuf)."""
from __future__ import annotations

import importlib
from typing import Any, Callable

from vpr_msgs_py.parameters import Floats, Ints
from vpr_technique_nodes.technique import Technique, TechniqueError


def _lazy(module: str, name: str) -> Callable[..., Technique]:
    """The constructor of the class `name` of `vpr_technique_nodes.<module>`, which imports that module when it is
    first called."""
    def construct(**params: Any) -> Technique:
        return getattr(importlib.import_module(f"vpr_technique_nodes.{module}"), name)(**params)

    construct.__qualname__ = construct.__name__ = f"{module}.{name}"
    return construct


# name -> (constructor, {parameter: default}) ; the defaults are the published configurations
TECHNIQUES: dict[str, tuple[Callable[..., Technique], dict[str, Any]]] = {
    "hog": (_lazy("hog", "Hog"), {"size": 512, "block": 16, "stride": 8, "cell": 16, "bins": 9, "color": True, "dims": -1,
                                   "rerank": 0}),  # dims -1: compact above technique.COMPACT_FROM references
    "cohog": (_lazy("cohog", "CoHog"), {"cell": 16, "bins": 8, "entropy_threshold": 0.4, "candidates": -1}),  # 0: all; -1: auto
    "sad": (_lazy("sad", "Sad"), {"width": 32, "height": 24, "patch": 8}),
    "precomputed": (_lazy("precomputed", "Precomputed"), {"matrix_path": "", "label": "precomputed", "cycle": False}),
    "alexnet": (_lazy("cnn", "AlexNet"), {"weights": "", "device": "cpu", "width": 1}),
    "netvlad": (_lazy("cnn", "NetVlad"), {"weights": "", "device": "cpu", "width": 1, "clusters": 64}),
    # VPR-Bench's Caffe techniques, from files `vpr-weights convert` writes
    "amosnet": (_lazy("amosnet", "AmosNet"), {"weights": "", "device": "cpu", "width": 1}),
    "hybridnet": (_lazy("amosnet", "HybridNet"), {"weights": "", "device": "cpu", "width": 1}),
    "calc": (_lazy("calc", "Calc"), {"weights": "", "device": "cpu", "width": 1}),
    "regionvlad": (_lazy("regionvlad", "RegionVlad"), {"weights": "", "vocabulary": "", "device": "cpu", "width": 1, "regions": 400, "words": 256}),
    # any TorchScript or ONNX global-descriptor network; "", [] and 0: not set (the sidecar's, else the default)
    "model": (_lazy("model", "Model"), {"model": "", "input_size": Ints(), "resize": "", "mean": Floats(), "std": Floats(), "colour": "",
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
