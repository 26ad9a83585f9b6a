"""The networks of VPR-Bench's four Caffe techniques, defined as the Caffe layers they run, and the
conversion of their Caffe files into torch state_dicts for those definitions.

A network is the chain of deploy.prototxt layers from the input up to the blob VPR-Bench reads:
- amosnet, hybridnet: CaffeNet's conv1..relu5 (Chen et al., ICRA 2017), the blob `conv5` after its
  in-place ReLU, from a 3 x 227 x 227 input (VPR-Bench VPR_Techniques/HybridNet/deploy.prototxt;
  AMOSNet's deploy.prototxt is not in the public copies searched: its layers are assumed the same,
  and `check_prototxt` refuses a file that differs, naming the layer);
- calc: CALC's conv1..relu3 and the Flatten `descriptor` (Merrill and Huang, RSS 2018), from a
  1 x 120 x 160 grey input (VPR-Bench VPR_Techniques/CALC/proto/deploy.prototxt);
- regionvlad: AlexNet-Places365's conv1..relu3, the blob `conv3` (Khaliq et al., T-RO 2019; CSAILVision
  places365 deploy_alexnet_places365.prototxt, which VPR-Bench's RegionVLAD.py loads).

Caffe semantics kept: max pooling rounds its output size up (torch `ceil_mode`), LRN across channels
is x / (k + alpha / n * sum of squares over n channels)^beta, grouped convolutions split channels in
order. Caffe's weight blob layout (out, in / group, kh, kw) and bias (out,) are torch's, so blobs
copy unchanged; a pre-2015 4-D blob ((1, 1, 1, out) for a bias) is reshaped as Caffe's own loader
does. State_dict keys are the Caffe layer names: `conv1.weight`, `conv1.bias`, ...; the mean image
the technique subtracts travels in the same file as `input_mean`.

`width` divides every convolution's output channels (1 = the published networks; tests use small
random networks).
"""
from __future__ import annotations

from collections import OrderedDict
import hashlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from vpr_technique_nodes.caffe_model import input_shape, layers_of
from vpr_technique_nodes.technique import TechniqueError

MEAN_KEY = "input_mean"


def _f32(x: float) -> float:
    return float(np.float32(x))  # prototxt floats are float32: 0.0001 reads back as 9.99999975e-05


@dataclass(frozen=True)
class Layer:
    """One deploy.prototxt layer: name, Caffe type, input and output blob, and the hyper-parameters
    that decide what it computes (pairs are (height, width))."""

    name: str
    type: str
    bottom: str
    top: str
    params: tuple[tuple[str, Any], ...] = ()

    @property
    def p(self) -> dict[str, Any]:
        return dict(self.params)

    def __str__(self) -> str:
        shown = ", ".join(f"{k}={v}" for k, v in self.params)
        return f"{self.type} {self.name!r} ({self.bottom} -> {self.top}{', ' + shown if shown else ''})"


def conv(name: str, bottom: str, out: int, kernel: int, stride: int = 1, pad: int = 0, group: int = 1) -> Layer:
    return Layer(name, "Convolution", bottom, name, (
        ("num_output", out), ("kernel", (kernel, kernel)), ("stride", (stride, stride)), ("pad", (pad, pad)),
        ("dilation", (1, 1)), ("group", group), ("bias", True)))


def relu(name: str, bottom: str, top: str | None = None) -> Layer:
    return Layer(name, "ReLU", bottom, top or bottom, (("negative_slope", 0.0),))


def pool(name: str, bottom: str, kernel: int, stride: int) -> Layer:
    return Layer(name, "Pooling", bottom, name, (
        ("pool", "MAX"), ("kernel", (kernel, kernel)), ("stride", (stride, stride)), ("pad", (0, 0)),
        ("round", "CEIL")))


def lrn(name: str, bottom: str, size: int = 5, alpha: float = 1e-4, beta: float = 0.75, k: float = 1.0) -> Layer:
    return Layer(name, "LRN", bottom, name, (("local_size", size), ("alpha", _f32(alpha)), ("beta", _f32(beta)),
                                              ("k", _f32(k)), ("region", "ACROSS_CHANNELS")))


def flatten(name: str, bottom: str) -> Layer:
    return Layer(name, "Flatten", bottom, name, (("axis", 1), ("end_axis", -1)))


@dataclass(frozen=True)
class CaffeNet:
    """A technique's network: its input (channels, height, width), the layers up to `output` (the blob
    VPR-Bench reads) and the mean the input has subtracted: "image" (a mean image), or None."""

    technique: str
    input: str
    input_shape: tuple[int, int, int]
    layers: tuple[Layer, ...]
    output: str
    mean: str | None


def _caffenet_to(last: str) -> tuple[Layer, ...]:
    layers = (conv("conv1", "data", 96, 11, stride=4), relu("relu1", "conv1"), pool("pool1", "conv1", 3, 2),
              lrn("norm1", "pool1"), conv("conv2", "norm1", 256, 5, pad=2, group=2), relu("relu2", "conv2"),
              pool("pool2", "conv2", 3, 2), lrn("norm2", "pool2"), conv("conv3", "norm2", 384, 3, pad=1),
              relu("relu3", "conv3"), conv("conv4", "conv3", 384, 3, pad=1, group=2), relu("relu4", "conv4"),
              conv("conv5", "conv4", 256, 3, pad=1, group=2), relu("relu5", "conv5"))
    return layers[: [layer.name for layer in layers].index(last) + 1]


CALC_LAYERS = (conv("conv1", "X1", 64, 5, stride=2, pad=4), relu("relu1", "conv1", "relu1"),
               pool("pool1", "relu1", 3, 2), lrn("norm1", "pool1"), conv("conv2", "norm1", 128, 4, pad=2),
               relu("relu2", "conv2", "relu2"), pool("pool2", "relu2", 3, 2), lrn("norm2", "pool2"),
               conv("conv3", "norm2", 4, 3), relu("relu3", "conv3", "relu3"), flatten("descriptor", "relu3"))

NETS: dict[str, CaffeNet] = {
    "amosnet": CaffeNet("amosnet", "data", (3, 227, 227), _caffenet_to("relu5"), "conv5", "image"),
    "hybridnet": CaffeNet("hybridnet", "data", (3, 227, 227), _caffenet_to("relu5"), "conv5", "image"),
    "calc": CaffeNet("calc", "X1", (1, 120, 160), CALC_LAYERS, "descriptor", None),
    "regionvlad": CaffeNet("regionvlad", "data", (3, 227, 227), _caffenet_to("relu3"), "conv3", "image"),
}


def network(technique: str, width: int = 1) -> CaffeNet:
    """The technique's network with every convolution's outputs divided by `width` (at least 1)."""
    if technique not in NETS:
        raise TechniqueError(f"no Caffe network for technique {technique!r}; these have one: {', '.join(NETS)}")
    if not isinstance(width, int) or width < 1:
        raise TechniqueError(f"width must be a positive integer (1 = the published network), not {width!r}")
    net = NETS[technique]
    if width == 1:
        return net
    layers = []
    for layer in net.layers:
        if layer.type == "Convolution":
            out = max(layer.p["num_output"] // width, 1)
            if out % layer.p["group"]:
                raise TechniqueError(f"width {width} leaves {layer.name} {out} channels, not a multiple of its "
                                     f"group {layer.p['group']}")
            layer = replace(layer, params=tuple((k, out if k == "num_output" else v) for k, v in layer.params))
        layers.append(layer)
    return replace(net, layers=tuple(layers))


def state_shapes(net: CaffeNet) -> dict[str, tuple[int, ...]]:
    """The state_dict each network needs: name -> shape (the convolutions' weight and bias)."""
    shapes, channels = {}, {net.input: net.input_shape[0]}
    for layer in net.layers:
        c = channels[layer.bottom]
        if layer.type == "Convolution":
            p = layer.p
            if c % p["group"]:
                raise TechniqueError(f"{layer.name}: {c} input channels are not a multiple of its group {p['group']}")
            shapes[f"{layer.name}.weight"] = (p["num_output"], c // p["group"], *p["kernel"])
            if p["bias"]:
                shapes[f"{layer.name}.bias"] = (p["num_output"],)
            c = p["num_output"]
        channels[layer.top] = c
    return shapes


# ---- deploy.prototxt -> layers, and the check against a network --------------------------------------

def _pair(message, single: str, h: str, w: str, default: int) -> tuple[int, int]:
    """(height, width) of a Caffe size: `h` and `w` when set, else `single` (repeated in a convolution:
    one value for both, or one each), else `default`."""
    if message.HasField(h) or message.HasField(w):
        return int(getattr(message, h)), int(getattr(message, w))
    value = getattr(message, single)
    values = [int(v) for v in value] if not isinstance(value, int) else ([value] if message.HasField(single) else [])
    return (values[0], values[-1]) if values else (default, default)


def proto_layer(layer) -> Layer:
    """A prototxt layer as a `Layer` (the parameters this project's networks depend on)."""
    m = layer.message
    top, bottom = (layer.top[0] if layer.top else ""), (layer.bottom[0] if layer.bottom else "")
    if layer.type == "Convolution":
        c = m.convolution_param
        return Layer(layer.name, layer.type, bottom, top, (
            ("num_output", int(c.num_output)), ("kernel", _pair(c, "kernel_size", "kernel_h", "kernel_w", 0)),
            ("stride", _pair(c, "stride", "stride_h", "stride_w", 1)), ("pad", _pair(c, "pad", "pad_h", "pad_w", 0)),
            ("dilation", (int(c.dilation[0]), int(c.dilation[-1])) if len(c.dilation) else (1, 1)),
            ("group", int(c.group)), ("bias", bool(c.bias_term))))
    if layer.type == "ReLU":
        return Layer(layer.name, layer.type, bottom, top, (("negative_slope", _f32(m.relu_param.negative_slope)),))
    if layer.type == "Pooling":
        p = m.pooling_param
        method = {0: "MAX", 1: "AVE", 2: "STOCHASTIC"}[p.pool]
        params = (("pool", method), ("kernel", _pair(p, "kernel_size", "kernel_h", "kernel_w", 0)),
                  ("stride", _pair(p, "stride", "stride_h", "stride_w", 1)),
                  ("pad", _pair(p, "pad", "pad_h", "pad_w", 0)), ("round", "FLOOR" if p.round_mode == 1 else "CEIL"))
        return Layer(layer.name, layer.type, bottom, top, params + ((("global", True),) if p.global_pooling else ()))
    if layer.type == "LRN":
        n = m.lrn_param
        return Layer(layer.name, layer.type, bottom, top, (
            ("local_size", int(n.local_size)), ("alpha", _f32(n.alpha)), ("beta", _f32(n.beta)), ("k", _f32(n.k)),
            ("region", "WITHIN_CHANNEL" if n.norm_region == 1 else "ACROSS_CHANNELS")))
    if layer.type == "Flatten":
        f = m.flatten_param if "flatten_param" in m.DESCRIPTOR.fields_by_name else None  # V1 layers have none
        axes = (int(f.axis), int(f.end_axis)) if f else (1, -1)
        return Layer(layer.name, layer.type, bottom, top, (("axis", axes[0]), ("end_axis", axes[1])))
    return Layer(layer.name, layer.type, bottom, top)


def check_prototxt(proto, net: CaffeNet, where: str) -> list[str]:
    """Refuse a deploy.prototxt whose layers up to the network's output differ from the project's
    definition (the first difference, named); return the names of the layers after them (unused)."""
    found = input_shape(proto)
    if found is not None:
        name, shape = found
        if name != net.input or tuple(shape[1:]) != net.input_shape:
            raise TechniqueError(f"{where}: its input is {name!r} {tuple(shape[1:])}, but the project's "
                                 f"{net.technique} network takes {net.input!r} {net.input_shape}")
    layers = [proto_layer(layer) for layer in layers_of(proto) if layer.type not in ("Input", "Data")]
    for i, want in enumerate(net.layers):
        if i >= len(layers):
            raise TechniqueError(f"{where} ends after {len(layers)} layers; the project's {net.technique} network "
                                 f"needs {len(net.layers)}, up to {net.layers[-1]}")
        if layers[i] != want:
            raise TechniqueError(f"{where}: layer {i + 1} is {layers[i]}, but the project's {net.technique} network "
                                 f"has {want} there")
    return [layer.name for layer in layers[len(net.layers):]]


def match_techniques(proto, width: int = 1) -> list[str]:
    """The techniques whose network a prototxt holds."""
    fits = []
    for technique in NETS:
        try:
            check_prototxt(proto, network(technique, width), "")
        except TechniqueError:
            continue
        fits.append(technique)
    return fits


# ---- .caffemodel blobs -> state_dict ---------------------------------------------------------------

def fit_blob(blob: np.ndarray, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A blob in the expected shape: as stored, or a pre-2015 4-D blob whose (num, channels, height,
    width) are the shape padded with leading 1s (Caffe's legacy rule)."""
    if blob.shape == shape:
        return blob
    if blob.ndim == 4 and len(shape) < 4 and blob.shape == (1,) * (4 - len(shape)) + shape:
        return blob.reshape(shape)
    raise TechniqueError(f"{where} has shape {blob.shape}, but the network needs {shape} "
                         f"(another network, or another --width?)")


def caffe_state(weights: dict[str, list[np.ndarray]], net: CaffeNet, where: str) -> dict[str, np.ndarray]:
    """The network's state_dict (numpy arrays) from a caffemodel's blobs by layer name."""
    state = {}
    for key, shape in state_shapes(net).items():
        layer, kind = key.rsplit(".", 1)
        blobs = weights.get(layer)
        if blobs is None:
            raise TechniqueError(f"{where} has no weights for layer {layer!r} "
                                 f"(its layers with weights: {', '.join(weights)})")
        index = 0 if kind == "weight" else 1
        if index >= len(blobs):
            raise TechniqueError(f"{where}: layer {layer!r} has {len(blobs)} blob(s); its {kind} is missing")
        state[key] = np.ascontiguousarray(fit_blob(blobs[index], shape, f"{where}: layer {layer!r} {kind}"))
    return state


def check_state(state: dict[str, Any], net: CaffeNet, where: str) -> None:
    """Refuse a state_dict whose names or shapes differ from the network's (and its mean's)."""
    expected = state_shapes(net)
    names = set(state) - {MEAN_KEY}
    missing, extra = sorted(set(expected) - names), sorted(names - set(expected))
    if missing or extra:
        raise TechniqueError(f"{where} does not fit the {net.technique} network (width?): "
                             f"missing {missing or 'nothing'}, unexpected {extra or 'nothing'}")
    for key, shape in expected.items():
        if tuple(state[key].shape) != shape:
            raise TechniqueError(f"{where}: {key} has shape {tuple(state[key].shape)}, the {net.technique} "
                                 f"network needs {shape} (width?)")
    if net.mean is not None:
        if MEAN_KEY not in state:
            raise TechniqueError(f"{where} has no {MEAN_KEY}: {net.technique} subtracts a mean image; "
                                 f"convert again with `vpr-weights convert ... --mean FILE`")
        mean = state[MEAN_KEY]
        if mean.ndim not in (1, 3) or mean.shape[0] != net.input_shape[0]:
            raise TechniqueError(f"{where}: {MEAN_KEY} has shape {tuple(mean.shape)}; {net.technique} needs "
                                 f"({net.input_shape[0]}, height, width) or ({net.input_shape[0]},)")
    elif MEAN_KEY in state:
        raise TechniqueError(f"{where} carries an {MEAN_KEY}, but {net.technique} subtracts none")


def tensors_digest(state: dict[str, Any]) -> str:
    """SHA-256 over the tensors (sorted names, dtype, shape, little-endian values): the same for the
    same weights whatever the file's name or the torch version that wrote it."""
    digest = hashlib.sha256()
    for key in sorted(state):
        value = state[key]
        array = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
        array = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
        digest.update(f"{key}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def file_digest(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


# ---- torch ------------------------------------------------------------------------------------------

def build_network(net: CaffeNet):
    """The torch module of a network: an nn.Sequential whose children are named as the Caffe layers;
    its output is the blob `net.output`."""
    import torch.nn as nn

    modules, channels = OrderedDict(), {net.input: net.input_shape[0]}
    for layer in net.layers:
        c, p = channels[layer.bottom], layer.p
        if layer.type == "Convolution":
            module = nn.Conv2d(c, p["num_output"], p["kernel"], p["stride"], p["pad"], groups=p["group"],
                               bias=p["bias"])
            c = p["num_output"]
        elif layer.type == "ReLU":
            module = nn.ReLU()
        elif layer.type == "Pooling":
            module = nn.MaxPool2d(p["kernel"], p["stride"], p["pad"], ceil_mode=True)
        elif layer.type == "LRN":
            module = nn.LocalResponseNorm(p["local_size"], alpha=p["alpha"], beta=p["beta"], k=p["k"])
        elif layer.type == "Flatten":
            module = nn.Flatten(1)
        else:
            raise TechniqueError(f"no torch module for Caffe layer type {layer.type!r}")
        modules[layer.name] = module
        channels[layer.top] = c
    return nn.Sequential(modules)
