"""AMOSNet, HybridNet, CALC and RegionVLAD from Caffe files, without Caffe.

Every test builds its own tiny networks: random weights under the real layer names and types, small
channel counts (width 16), written as .caffemodel bytes by a protobuf wire encoder in this file (not
the module's message classes, so a wrong field number fails here) and prototxt text. The forward
passes are checked against numpy implementations of Caffe's layers and of VPR-Bench's pooling. Random
weights measure nothing about accuracy (the README says how to compare real files with VPR-Bench).
"""
from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import pickle
import struct
import sys
import types
from pathlib import Path
from string import Template

import numpy as np
import pytest

from conftest import PRECOMPUTED, require_shared
from vpr_technique_nodes import registry
from vpr_technique_nodes.cnn import TORCH_MISSING
from vpr_technique_nodes.technique import Query, TechniqueError, top_k

requires_torch = pytest.mark.skipif(importlib.util.find_spec("torch") is None,
                                    reason=f"torch is absent: {TORCH_MISSING}")
WIDTH = 16
CAFFE_TECHNIQUES = ["amosnet", "hybridnet", "calc", "regionvlad"]


# ---- protobuf wire encoding of Caffe messages (field numbers from BVLC caffe.proto) ------------------

def varint(n: int) -> bytes:
    n &= (1 << 64) - 1
    out = bytearray()
    while True:
        out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out)


def field(number: int, payload: bytes | int | str) -> bytes:
    if isinstance(payload, int):
        return varint(number << 3) + varint(payload)
    data = payload.encode() if isinstance(payload, str) else payload
    return varint(number << 3 | 2) + varint(len(data)) + data


def blob(array: np.ndarray, legacy: bool = False, unpacked: bool = False) -> bytes:
    """BlobProto: shape (7: BlobShape, dim 1 packed) and data (5, packed float); legacy: num/channels/
    height/width (1-4) instead; unpacked: one fixed32 field per value."""
    values = np.ascontiguousarray(array, "<f4").ravel()
    if legacy:
        dims = (1,) * (4 - array.ndim) + array.shape
        head = b"".join(field(n, d) for n, d in zip((1, 2, 3, 4), dims))
    else:
        head = field(7, field(1, b"".join(varint(d) for d in array.shape)))
    if unpacked:
        return head + b"".join(varint(5 << 3 | 5) + struct.pack("<f", v) for v in values)
    return head + field(5, values.tobytes())


def caffemodel(weights: dict[str, list[np.ndarray]], v1: bool = False, unpacked: str = "") -> bytes:
    """NetParameter: layer (100: name 1, type 2, blobs 7), or V1 layers (2: name 4, type 5 = CONVOLUTION 4,
    blobs 6) with legacy 4-D blobs. Also an InnerProduct layer the networks do not use."""
    out = b""
    extra = {"fc_unused": [np.ones((3, 4), np.float32), np.zeros(3, np.float32)]}
    for name, blobs in {**weights, **extra}.items():
        blob_bytes = [blob(b, legacy=v1, unpacked=(name == unpacked)) for b in blobs]
        if v1:
            kind = 4 if name != "fc_unused" else 14  # CONVOLUTION, INNER_PRODUCT
            out += field(2, field(4, name) + field(5, kind) + b"".join(field(6, b) for b in blob_bytes))
        else:
            kind = "Convolution" if name != "fc_unused" else "InnerProduct"
            out += field(100, field(1, name) + field(2, kind) + b"".join(field(7, b) for b in blob_bytes))
    return out


# ---- the networks' prototxt text and random weights ---------------------------------------------------

LAYER = 'layer { name: "$name" type: "$type" bottom: "$bottom" top: "$top" $params }\n'
CONV = ('param { lr_mult: 1 decay_mult: 1 } '
        'convolution_param { num_output: $out $geometry weight_filler { type: "gaussian" std: 0.01 } }')
POOL = "pooling_param { pool: MAX kernel_size: 3 stride: 2 }"
LRN = "lrn_param { local_size: 5 alpha: 0.0001 beta: 0.75 }"


def layer(name, kind, bottom, top, params=""):
    return Template(LAYER).substitute(name=name, type=kind, bottom=bottom, top=top, params=params)


def conv(name, bottom, out, geometry):
    return layer(name, "Convolution", bottom, name, Template(CONV).substitute(out=out, geometry=geometry))


def caffenet_prototxt(channels: dict[str, int], upto: str, norm_first: bool = False) -> str:
    """CaffeNet as VPR-Bench's HybridNet deploy.prototxt (pool before norm), to `upto`, then conv6 /
    fc layers the techniques leave out. norm_first: bvlc_alexnet's order instead (a different network)."""
    c = channels
    pool1, norm1 = layer("pool1", "Pooling", "conv1", "pool1", POOL), layer("norm1", "LRN", "pool1", "norm1", LRN)
    if norm_first:
        pool1, norm1 = layer("norm1", "LRN", "conv1", "norm1", LRN), layer("pool1", "Pooling", "norm1", "pool1", POOL)
    text = ('name: "net"\ninput: "data"\ninput_dim: 10\ninput_dim: 3\ninput_dim: 227\ninput_dim: 227\n'
            + conv("conv1", "data", c["conv1"], "kernel_size: 11 stride: 4") + layer("relu1", "ReLU", "conv1", "conv1")
            + pool1 + norm1
            + conv("conv2", "pool1" if norm_first else "norm1", c["conv2"], "pad: 2 kernel_size: 5 group: 2")
            + layer("relu2", "ReLU", "conv2", "conv2") + layer("pool2", "Pooling", "conv2", "pool2", POOL)
            + layer("norm2", "LRN", "pool2", "norm2", LRN)
            + conv("conv3", "norm2", c["conv3"], "pad: 1 kernel_size: 3") + layer("relu3", "ReLU", "conv3", "conv3"))
    if upto == "conv5":
        text += (conv("conv4", "conv3", c["conv4"], "pad: 1 kernel_size: 3 group: 2")
                 + layer("relu4", "ReLU", "conv4", "conv4")
                 + conv("conv5", "conv4", c["conv5"], "pad: 1 kernel_size: 3 group: 2")
                 + layer("relu5", "ReLU", "conv5", "conv5")
                 + conv("conv6", "conv5", 4, "pad: 1 kernel_size: 3 group: 2"))
    return text + layer("fc_unused", "InnerProduct", "conv3", "fc_unused", "inner_product_param { num_output: 3 }")


CALC_INPUT = 'layer { name: "X1" type: "Input" top: "X1" input_param { shape: { dim: 1 dim: 1 dim: 120 dim: 160 } } }'


def calc_prototxt(channels: dict[str, int]) -> str:
    """VPR-Bench's CALC/proto/deploy.prototxt: an Input layer, ReLUs not in place, a Flatten descriptor."""
    c = channels
    return ('name: "CALC"\n' + CALC_INPUT + "\n"
            + conv("conv1", "X1", c["conv1"], "pad: 4 kernel_size: 5 group: 1 stride: 2")
            + layer("relu1", "ReLU", "conv1", "relu1")
            + layer("pool1", "Pooling", "relu1", "pool1", POOL) + layer("norm1", "LRN", "pool1", "norm1", LRN)
            + conv("conv2", "norm1", c["conv2"], "pad: 2 kernel_size: 4 group: 1 stride: 1")
            + layer("relu2", "ReLU", "conv2", "relu2")
            + layer("pool2", "Pooling", "relu2", "pool2", POOL) + layer("norm2", "LRN", "pool2", "norm2", LRN)
            + conv("conv3", "norm2", c["conv3"], "pad: 0 kernel_size: 3 group: 1 stride: 1")
            + layer("relu3", "ReLU", "conv3", "relu3")
            + layer("descriptor", "Flatten", "relu3", "descriptor"))


# (in channels per group, kernel, group) of each convolution; channels are the published / WIDTH
CAFFENET = {"conv1": (3, 11, 1), "conv2": (None, 5, 2), "conv3": (None, 3, 1), "conv4": (None, 3, 2),
            "conv5": (None, 3, 2)}
CAFFENET_OUT = {"conv1": 96, "conv2": 256, "conv3": 384, "conv4": 384, "conv5": 256}
CALC = {"conv1": (1, 5, 1), "conv2": (None, 4, 1), "conv3": (None, 3, 1)}
CALC_OUT = {"conv1": 64, "conv2": 128, "conv3": 4}


def random_weights(layers: dict, outs: dict, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """He-scaled random weights (a positive mean, so that the ReLUs of a tiny net do not all close) and
    positive biases, channels divided by WIDTH; each layer's input channels
    are the previous layer's outputs."""
    weights, previous = {}, None
    for name, (in_channels, kernel, group) in layers.items():
        out = max(outs[name] // WIDTH, 1)
        per_group = (in_channels or previous) // group
        scale = math.sqrt(2.0 / (per_group * kernel * kernel))
        weights[name] = [rng.normal(0.2 * scale, scale, (out, per_group, kernel, kernel)).astype(np.float32),
                         rng.uniform(0, 1, out).astype(np.float32)]  # positive biases keep the tiny nets alive
        previous = out
    return weights


def network_files(technique: str, folder: Path, rng: np.random.Generator, **options):
    """(weights, prototxt path, caffemodel path, mean path or None) of a tiny network of `technique`."""
    if technique == "calc":
        weights = random_weights(CALC, CALC_OUT, rng)
        text = calc_prototxt({k: v[0].shape[0] for k, v in weights.items()})
    else:
        last = "conv3" if technique == "regionvlad" else "conv5"
        names = list(CAFFENET)[: list(CAFFENET).index(last) + 1]
        weights = random_weights({n: CAFFENET[n] for n in names}, CAFFENET_OUT, rng)
        text = caffenet_prototxt({k: v[0].shape[0] for k, v in weights.items()}, last, options.get("norm_first", False))
    prototxt, model = folder / f"{technique}.prototxt", folder / f"{technique}.caffemodel"
    prototxt.write_text(text)
    model.write_bytes(caffemodel(weights, v1=options.get("v1", False), unpacked=options.get("unpacked", "")))
    mean = None
    if technique in ("amosnet", "hybridnet"):
        mean = folder / f"{technique}_mean.npy"
        np.save(mean, rng.uniform(90, 140, (3, 256, 256)).astype(np.float32))  # amosnet_mean.npy is 3 x 256 x 256
    elif technique == "regionvlad":
        mean = folder / "places365CNN_mean.binaryproto"
        mean.write_bytes(blob(rng.uniform(90, 140, (1, 3, 16, 16)).astype(np.float32)))
    return weights, prototxt, model, mean


def convert(technique: str, folder: Path, rng: np.random.Generator, **options):
    from vpr_technique_nodes.weights_cli import main

    weights, prototxt, model, mean = network_files(technique, folder, rng, **options)
    out = folder / f"{technique}.pt"
    argv = ["convert", str(model), "--prototxt", str(prototxt), "--out", str(out), "--width", str(WIDTH),
            "--technique", technique] + (["--mean", str(mean)] if mean else [])
    assert main(argv) == 0
    return weights, out, mean


def vocabulary_file(folder: Path, rng: np.random.Generator, words: int = 256, channels: int = 384 // WIDTH) -> Path:
    path = folder / "vocabulary.npy"
    np.save(path, rng.normal(0, 20, (words, channels)))
    return path


def create(technique: str, weights: Path, folder: Path, rng: np.random.Generator, **extra):
    if technique == "regionvlad" and "vocabulary" not in extra:
        extra["vocabulary"] = str(vocabulary_file(folder, rng))
    return registry.create(technique, weights=str(weights), width=WIDTH, **extra)


def images(rng: np.random.Generator, n: int = 3) -> list[np.ndarray]:
    """Corridor-sized frames (160 x 120), smooth enough for a network to respond to structure."""
    import cv2

    return [cv2.resize(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), (160, 120), interpolation=cv2.INTER_LINEAR)
            for _ in range(n)]


# ---- numpy implementations of Caffe's layers and of VPR-Bench's pooling ---------------------------------

def np_conv(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int, pad: int, group: int) -> np.ndarray:
    """Caffe convolution of one (C, H, W) input: each group of input channels to its group of outputs."""
    from numpy.lib.stride_tricks import sliding_window_view

    x = np.pad(x.astype(np.float64), ((0, 0), (pad, pad), (pad, pad)))
    out_per_group, in_per_group = w.shape[0] // group, w.shape[1]
    windows = sliding_window_view(x, w.shape[2:], axis=(1, 2))[:, ::stride, ::stride]
    parts = [np.einsum("chwij,ocij->ohw", windows[g * in_per_group : (g + 1) * in_per_group],
                       w[g * out_per_group : (g + 1) * out_per_group].astype(np.float64)) for g in range(group)]
    return np.concatenate(parts) + b[:, None, None]


def np_max_pool(x: np.ndarray, kernel: int = 3, stride: int = 2) -> np.ndarray:
    """Caffe max pooling: ceil((H - kernel) / stride) + 1 outputs, windows clipped at the border."""
    channels, height, width = x.shape
    rows, cols = -(-(height - kernel) // stride) + 1, -(-(width - kernel) // stride) + 1
    out = np.empty((channels, rows, cols))
    for i in range(rows):
        for j in range(cols):
            window_rows = slice(i * stride, min(i * stride + kernel, height))
            window_cols = slice(j * stride, min(j * stride + kernel, width))
            out[:, i, j] = x[:, window_rows, window_cols].max(axis=(1, 2))
    return out


def np_lrn(x: np.ndarray, size: int = 5, alpha: float = 1e-4, beta: float = 0.75, k: float = 1.0) -> np.ndarray:
    """Caffe LRN across channels: x / (k + alpha / size * sum of x^2 over channels c - 2 .. c + 2)^beta."""
    half = (size - 1) // 2
    squares = x ** 2
    scale = np.stack([k + alpha / size * squares[max(0, c - half) : c + half + 1].sum(0) for c in range(len(x))])
    return x * scale ** -beta


def relu(x):
    return np.maximum(x, 0.0)


def np_caffenet(x: np.ndarray, w: dict, upto: str) -> np.ndarray:
    x = np_lrn(np_max_pool(relu(np_conv(x, *w["conv1"], stride=4, pad=0, group=1))))
    x = np_lrn(np_max_pool(relu(np_conv(x, *w["conv2"], stride=1, pad=2, group=2))))
    x = relu(np_conv(x, *w["conv3"], stride=1, pad=1, group=1))
    if upto == "conv3":
        return x
    x = relu(np_conv(x, *w["conv4"], stride=1, pad=1, group=2))
    return relu(np_conv(x, *w["conv5"], stride=1, pad=1, group=2))


def np_calc(x: np.ndarray, w: dict) -> np.ndarray:
    x = np_lrn(np_max_pool(relu(np_conv(x, *w["conv1"], stride=2, pad=4, group=1))))
    x = np_lrn(np_max_pool(relu(np_conv(x, *w["conv2"], stride=1, pad=2, group=1))))
    return relu(np_conv(x, *w["conv3"], stride=1, pad=0, group=1)).ravel()


def np_forward(technique: str, x: np.ndarray, w: dict) -> np.ndarray:
    if technique == "calc":
        return np_calc(x, w)
    return np_caffenet(x, w, "conv3" if technique == "regionvlad" else "conv5")


def vpr_bench_pyramid(conv5: np.ndarray) -> np.ndarray:
    """VPR-Bench AMOSNet.py's features_local (channels, 30), its slices written out as it writes them."""
    slices = ["[:,:]", "[0:6,0:6]", "[0:6,7:12]", "[7:12,0:6]", "[7:12,7:12]",
              "[0:4,0:4]", "[0:4,5:8]", "[0:4,9:12]", "[5:8,0:4]", "[5:8,5:8]", "[5:8,9:12]",
              "[9:12,0:4]", "[9:12,5:8]", "[9:12,9:12]",
              "[0:3,0:3]", "[0:3,4:6]", "[0:3,7:9]", "[0:3,10:12]",
              "[4:6,0:3]", "[4:6,4:6]", "[4:6,7:9]", "[4:6,10:12]",
              "[7:9,0:3]", "[7:9,4:6]", "[7:9,7:9]", "[7:9,10:12]",
              "[10:12,0:3]", "[10:12,4:6]", "[10:12,7:9]", "[10:12,10:12]"]
    def part(text: str) -> slice:
        start, _, stop = text.partition(":")
        return slice(int(start) if start else None, int(stop) if stop else None)

    out = np.zeros((len(conv5), 30))
    for i, fmap in enumerate(conv5):
        for j, text in enumerate(slices):
            rows, cols = text.strip("[]").split(",")
            out[i, j] = fmap[part(rows), part(cols)].max()
    return out


def vpr_bench_rois(features: np.ndarray, count: int) -> np.ndarray:
    """VPR-Bench's getROIs with skimage's label (float -> int cast, 8-connected equal values, 0 =
    background, labels in raster order) and regionprops (bbox, mean_intensity), by flood fill."""
    energies, boxes = [], []
    for fmap in features:
        levels = fmap.astype(np.intp)
        seen = np.zeros(levels.shape, bool)
        for y in range(levels.shape[0]):
            for x in range(levels.shape[1]):
                if levels[y, x] == 0 or seen[y, x]:
                    continue
                stack, pixels, seen[y, x] = [(y, x)], [], True
                while stack:
                    a, b = stack.pop()
                    pixels.append((a, b))
                    for da in (-1, 0, 1):
                        for db in (-1, 0, 1):
                            p, q = a + da, b + db
                            inside = 0 <= p < levels.shape[0] and 0 <= q < levels.shape[1]
                            if inside and not seen[p, q] and levels[p, q] == levels[y, x]:
                                seen[p, q] = True
                                stack.append((p, q))
                ys, xs = zip(*pixels)
                energies.append(float(np.mean([float(fmap[p]) for p in pixels])))
                boxes.append((min(ys), min(xs), max(ys) + 1, max(xs) + 1))
    top = sorted(energies, reverse=True)[:count]
    chosen = [boxes[energies.index(e)] for e in top]
    local = features.transpose(1, 2, 0).astype(np.float64)
    rois = np.zeros((count, len(features)))
    for i, (r0, c0, r1, c1) in enumerate(chosen):
        rois[i] = local[r0:r1, c0:c1].sum(axis=(0, 1))
    return rois


def vpr_bench_vlad(rois: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """VPR-Bench's getVLAD with KMeans.predict as the nearest centre, flattened."""
    labels = np.array([np.argmin([np.sum((r - c) ** 2) for c in centres]) for r in rois])
    v = np.zeros(centres.shape)
    for i in range(len(centres)):
        if np.sum(labels == i) > 0:
            v[i] = np.sum(rois[labels == i] - centres[i], axis=0)
    v = v.ravel()
    v = np.sign(v) * np.sqrt(np.abs(v))
    return v / np.sqrt(np.dot(v, v))


# ---- conversion ---------------------------------------------------------------------------------------

@requires_torch
@pytest.mark.parametrize("technique", CAFFE_TECHNIQUES)
def test_convert_copies_every_blob_intact(technique, tmp_path):
    import torch

    rng = np.random.default_rng(1)
    weights, out, mean = convert(technique, tmp_path, rng)
    state = torch.load(out, weights_only=True)
    expected = {f"{name}.{kind}": blobs[i] for name, blobs in weights.items()
                for i, kind in enumerate(("weight", "bias"))}
    assert set(state) == set(expected) | ({"input_mean"} if mean else set())  # the unused fc layer is left out
    for key, value in expected.items():
        assert tuple(state[key].shape) == value.shape and state[key].dtype == torch.float32
        assert np.array_equal(state[key].numpy(), value), key
    if technique in ("amosnet", "hybridnet"):
        assert np.array_equal(state["input_mean"].numpy(), np.load(mean))
    if technique == "regionvlad":
        assert state["input_mean"].shape == (3, 16, 16)  # the binaryproto's first item


def test_packed_weights_are_read_in_one_copy_and_unpacked_ones_too():
    """A packed blob's floats arrive as one byte string (no Python float per value); an unpacked
    one (each value its own field) falls back to the typed message with the same result."""
    from vpr_technique_nodes import caffe_model

    values = np.random.default_rng(18).normal(size=(4, 3, 2)).astype(np.float32)
    raw = caffe_model.message("caffe_raw.BlobProto").FromString(blob(values))
    assert raw.data == values.tobytes() and list(raw.shape.dim) == [4, 3, 2]
    for encoded in (blob(values), blob(values, unpacked=True), blob(values, legacy=True)):
        array = caffe_model.blob_array(caffe_model.message("caffe_raw.BlobProto").FromString(encoded), "test")
        assert np.array_equal(array.reshape(values.shape), values)
    with pytest.raises(TechniqueError, match="holds 23 values but its shape"):
        caffe_model.blob_array(caffe_model.message("caffe_raw.BlobProto").FromString(field(7, field(1, varint(4) + varint(6))) +
                                                               field(5, values.tobytes()[:-4])), "test")


@requires_torch
def test_convert_reads_models_written_before_2015(tmp_path):
    """V1 `layers` with 4-D legacy blob shapes ((1, 1, 1, n) biases), one blob's floats unpacked, and a
    V1-style prototxt: the same tensors as the current format."""
    import torch

    from vpr_technique_nodes.weights_cli import main

    weights, out, _ = convert("calc", tmp_path, np.random.default_rng(2), v1=True, unpacked="conv2")
    state = torch.load(out, weights_only=True)
    for name, (w, b) in weights.items():
        assert np.array_equal(state[f"{name}.weight"].numpy(), w) and np.array_equal(state[f"{name}.bias"].numpy(), b)
    v1_text = (tmp_path / "calc.prototxt").read_text()
    for new, old in (("Convolution", "CONVOLUTION"), ("ReLU", "RELU"), ("Pooling", "POOLING"), ("LRN", "LRN"),
                     ("Flatten", "FLATTEN")):
        v1_text = v1_text.replace(f'type: "{new}"', f"type: {old}")
    v1_text = v1_text.replace(CALC_INPUT, 'input: "X1" input_dim: 1 input_dim: 1 input_dim: 120 input_dim: 160')
    v1_text = v1_text.replace("layer {", "layers {")
    (tmp_path / "v1.prototxt").write_text(v1_text)
    assert main(["convert", str(tmp_path / "calc.caffemodel"), "--prototxt", str(tmp_path / "v1.prototxt"),
                 "--out", str(tmp_path / "v1.pt"), "--width", str(WIDTH)]) == 0  # the technique found from the layers
    again = torch.load(tmp_path / "v1.pt", weights_only=True)
    assert set(again) == set(state) and all(torch.equal(again[k], state[k]) for k in state)


@requires_torch
def test_check_names_the_file_and_prints_its_digests(tmp_path, capsys):
    import torch

    from vpr_technique_nodes.weights_cli import main

    _, out, _ = convert("hybridnet", tmp_path, np.random.default_rng(3))
    capsys.readouterr()
    assert main(["check", str(out), "--technique", "hybridnet", "--width", str(WIDTH)]) == 0
    printed = capsys.readouterr().out
    assert f"SHA-256 {hashlib.sha256(out.read_bytes()).hexdigest()}  {out}" in printed
    renamed = tmp_path / "other.pt"
    torch.save(torch.load(out, weights_only=True), renamed)
    assert main(["check", str(renamed), "--technique", "amosnet", "--width", str(WIDTH)]) == 0
    tensors = [line for line in printed.splitlines() if "(tensors of" in line]
    assert tensors and tensors[0].split()[1] in capsys.readouterr().out  # same tensors, same digest


# ---- forward passes against numpy -------------------------------------------------------------------------

@requires_torch
@pytest.mark.parametrize("technique", CAFFE_TECHNIQUES)
def test_network_forward_equals_numpy(technique, tmp_path):
    rng = np.random.default_rng(4)
    weights, out, _ = convert(technique, tmp_path, rng)
    net = create(technique, out, tmp_path, rng)
    inputs = np.stack([net.network_input(img) for img in images(rng)])
    ours = net.forward(inputs)
    for x, y in zip(inputs, ours):
        expected = np_forward(technique, x, weights)
        assert y.shape == expected.shape
        assert np.allclose(y, expected, rtol=1e-4, atol=1e-4 * np.abs(expected).max()), technique
        assert (expected > 0).mean() > 0.2  # the network is not silent: the comparison means something


@requires_torch
@pytest.mark.parametrize("technique", ["amosnet", "hybridnet"])
def test_amosnet_descriptor_is_vpr_benchs_pyramid_and_score(technique, tmp_path):
    rng = np.random.default_rng(5)
    weights, out, _ = convert(technique, tmp_path, rng)
    net = create(technique, out, tmp_path, rng)
    frames = images(rng, 4)
    ours = net.describe(frames)
    expected = np.stack([vpr_bench_pyramid(np_forward(technique, net.network_input(f), weights)).ravel()
                         for f in frames])
    assert ours.shape == (4, 30 * 256 // WIDTH)
    assert np.allclose(ours, expected, rtol=1e-4, atol=1e-4 * np.abs(expected).max())
    net.fit(frames[:3])
    scores = net.similarity(ours[3:])
    vpr_bench = [1 - np.sum(np.abs(ours[3] - ref)) / (256 * 256) for ref in net.references]  # perform_VPR
    assert np.allclose(scores[0], vpr_bench, atol=1e-5)
    live = net.nearest(ours[3], 2)  # the live path (OpenCV) ranks as the matrix does
    matrix = top_k(scores[0], 2)
    assert live.ids.tolist() == matrix.ids.tolist() and np.allclose(live.scores, matrix.scores)


@requires_torch
def test_calc_descriptor_is_the_normalised_encoder_output(tmp_path):
    rng = np.random.default_rng(6)
    weights, out, _ = convert("calc", tmp_path, rng)
    net = create("calc", out, tmp_path, rng)
    frames = images(rng)
    expected = np.stack([np_calc(net.network_input(f), weights) for f in frames])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.allclose(net.describe(frames), expected, atol=1e-5)


@requires_torch
def test_regionvlad_descriptor_is_vlad_of_the_strongest_regions(tmp_path):
    """The regions come from the network's own conv3 (its float32 values decide the integer levels; the
    forward pass itself is checked against numpy above)."""
    rng = np.random.default_rng(7)
    _, out, _ = convert("regionvlad", tmp_path, rng)
    net = create("regionvlad", out, tmp_path, rng, regions=50)
    frames = images(rng, 2)
    conv3 = net.forward(np.stack([net.network_input(f) for f in frames]))
    assert (conv3 >= 1).sum(axis=(1, 2, 3)).min() > 100  # many regions: the test exercises them
    expected = np.stack([vpr_bench_vlad(vpr_bench_rois(features, 50), net.centres) for features in conv3])
    ours = net.describe(frames)
    assert ours.shape == (2, 256 * 384 // WIDTH)
    assert np.allclose(ours, expected, atol=1e-6)
    net.fit(frames)
    assert net.rank(Query(frames[1]), 2).ids.tolist() == [1, 0]


def test_regions_follow_skimage_and_vpr_bench_on_built_maps():
    """Integer parts decide regions (3.2 and 3.7 join, 0.6 is background), 8-connectivity joins a
    diagonal, equal energies take the first region's box, and fewer regions than asked leave zero rows."""
    from vpr_technique_nodes.regionvlad import region_descriptors, regions

    maps = np.zeros((3, 6, 7), np.float32)
    maps[0, 0:2, 0:2] = [[3.2, 3.7], [3.5, 3.9]]  # one region: integer part 3
    maps[0, 2, 2] = 3.1  # diagonal neighbour of (1, 1): joins it
    maps[0, 4, 4] = 0.6  # integer part 0: background
    maps[1, 5, 6] = 5.0
    maps[2, 0, 6] = 5.0  # the same energy as channel 1's pixel: VPR-Bench gives it that pixel's box
    maps[2, 3, 0:3] = [2.0, 7.0, 2.5]  # levels 2, 7, 2: three regions
    energies, boxes = regions(maps)
    assert energies.tolist() == pytest.approx([(3.2 + 3.7 + 3.5 + 3.9 + 3.1) / 5, 5.0, 5.0, 2.0, 7.0, 2.5])
    assert boxes[0].tolist() == [0, 0, 3, 3]
    rois = region_descriptors(maps, 8)
    assert np.allclose(rois, vpr_bench_rois(maps, 8))
    assert np.allclose(rois[2], rois[1]) and rois[1].tolist() == pytest.approx(maps[:, 5, 6].tolist())  # the tie
    assert not rois[6:].any()  # six regions, eight rows


def test_region_labels_equal_flood_fill_on_random_level_maps():
    from vpr_technique_nodes.regionvlad import region_descriptors

    rng = np.random.default_rng(8)
    maps = rng.integers(0, 3, (12, 13, 13)).astype(np.float32) + rng.uniform(0, 0.9, (12, 13, 13)).astype(np.float32)
    assert np.allclose(region_descriptors(maps, 400), vpr_bench_rois(maps, 400))
    assert np.allclose(region_descriptors(maps, 20), vpr_bench_rois(maps, 20))


def test_vlad_equals_vpr_benchs_definition():
    from vpr_technique_nodes.regionvlad import vlad

    rng = np.random.default_rng(9)
    centres = rng.normal(0, 5, (16, 6))
    rois = np.vstack([rng.normal(0, 5, (30, 6)), np.zeros((10, 6))])  # zero rows are encoded too
    assert np.allclose(vlad(rois, centres), vpr_bench_vlad(rois, centres))


# ---- the Caffe input pipelines ------------------------------------------------------------------------

def skimage_014_resize(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """caffe.io.resize_image with skimage 0.14's resize(order=1, mode='constant'), pixel by pixel."""
    low, high = image.min(), image.max()
    unit = (image - low) / (high - low)

    def pixel(y, x):
        return unit[y, x] if 0 <= y < unit.shape[0] and 0 <= x < unit.shape[1] else 0.0

    out = np.zeros((height, width, image.shape[2]))
    for i in range(height):
        r = (i + 0.5) * unit.shape[0] / height - 0.5
        for j in range(width):
            c = (j + 0.5) * unit.shape[1] / width - 0.5
            r0, c0 = math.floor(r), math.floor(c)
            dr, dc = r - r0, c - c0
            top = (1 - dc) * pixel(r0, c0) + dc * pixel(r0, c0 + 1)
            bottom = (1 - dc) * pixel(r0 + 1, c0) + dc * pixel(r0 + 1, c0 + 1)
            out[i, j] = (1 - dr) * top + dr * bottom
    return np.clip(out, 0, 1) * (high - low) + low


@pytest.mark.parametrize("size", [(11, 13), (4, 5), (7, 9)])
def test_caffe_resize_is_skimage_014_bilinear_with_a_zero_border(size):
    from vpr_technique_nodes.caffe_input import caffe_resize

    image = np.random.default_rng(10).uniform(20, 200, (7, 9, 3))
    assert np.allclose(caffe_resize(image, *size), skimage_014_resize(image, *size), atol=1e-4)
    corner = np.full((4, 4, 3), 100.0)
    corner[:2, :2] = 110.0
    enlarged = caffe_resize(corner, 8, 8)
    assert enlarged[0, 0, 0] == pytest.approx(100 + 10 * 0.75 * 0.75)  # the border leans towards the minimum
    assert enlarged[2, 2, 0] == pytest.approx(110.0)


def test_transformer_inputs_keep_vpr_benchs_channel_orders():
    """AMOSNet's network sees BGR less the resized mean image; RegionVLAD's sees RGB (module docstring)."""
    from vpr_technique_nodes.caffe_input import caffe_resize, mean_for_input, transformer_input

    rng = np.random.default_rng(11)
    image = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    mean_image = rng.uniform(90, 140, (3, 10, 10)).astype(np.float32)
    mean = mean_for_input(mean_image, 9, 11)
    assert np.allclose(mean, skimage_014_resize(mean_image.transpose(1, 2, 0), 9, 11).transpose(2, 0, 1), atol=1e-3)
    resized = skimage_014_resize(image.astype(np.float64) / 255, 9, 11).transpose(2, 0, 1) * 255
    assert np.allclose(transformer_input(image, mean, 9, 11, "bgr"), resized - mean, atol=1e-3)
    assert np.allclose(transformer_input(image, mean, 9, 11, "rgb"), resized[::-1] - mean, atol=1e-3)
    assert caffe_resize(image.astype(np.float32), 9, 11).shape == (9, 11, 3)


def test_calc_input_treats_grey_and_colour_frames_alike():
    from vpr_technique_nodes.caffe_input import as_bgr, calc_input

    gray = np.random.default_rng(12).integers(0, 256, (120, 160), dtype=np.uint8)
    x = calc_input(gray)
    assert x.shape == (1, 120, 160) and x.dtype == np.float32 and 0 <= x.min() and x.max() <= 1
    assert np.array_equal(x, calc_input(as_bgr(gray)))
    assert x.max() == 1.0 and x.min() == 0.0  # histogram equalisation spreads the levels


# ---- vocabulary --------------------------------------------------------------------------------------

class FakeKMeans:
    """Pickled under scikit-learn's name, as VPR-Bench's vocabulary holds sklearn.cluster.k_means_.KMeans."""


def sklearn_vocabulary(path: Path, centres: np.ndarray, monkeypatch) -> None:
    module = types.ModuleType("sklearn.cluster.k_means_")
    FakeKMeans.__module__, FakeKMeans.__qualname__ = module.__name__, "KMeans"
    module.KMeans = FakeKMeans
    for name in ("sklearn", "sklearn.cluster", "sklearn.cluster.k_means_"):
        monkeypatch.setitem(sys.modules, name, module if name.endswith("k_means_") else types.ModuleType(name))
    kmeans = FakeKMeans()
    kmeans.__dict__.update(cluster_centers_=centres, labels_=np.arange(5), n_clusters=len(centres),
                           inertia_=np.float64(2.5))
    with open(path, "wb") as f:
        pickle.dump({400: {256: {"conv3": kmeans}}, 200: {}}, f, protocol=2)  # VPR-Bench's Protocol2 file


def test_vocabulary_pickle_is_read_without_scikit_learn(tmp_path, monkeypatch):
    from vpr_technique_nodes.regionvlad import load_vocabulary

    centres = np.random.default_rng(13).normal(size=(256, 24))
    path = tmp_path / "Vocabulary_400_Protocol2.pkl"
    sklearn_vocabulary(path, centres, monkeypatch)
    for name in ("sklearn", "sklearn.cluster", "sklearn.cluster.k_means_"):
        monkeypatch.delitem(sys.modules, name)
    assert np.array_equal(load_vocabulary(path, 400, 256), centres)
    numpy_1 = tmp_path / "numpy_1.pkl"  # as numpy 1.x names its modules (VPR-Bench's file)
    numpy_1.write_bytes(path.read_bytes().replace(b"numpy._core.multiarray", b"numpy.core.multiarray"))
    assert b"numpy.core.multiarray" in numpy_1.read_bytes()
    assert np.array_equal(load_vocabulary(numpy_1, 400, 256), centres)
    with pytest.raises(TechniqueError, match=r"no KMeans at \[400\]\[128\]"):
        load_vocabulary(path, 400, 128)


class Exploit:
    def __reduce__(self):
        import os

        return (os.system, ("touch pwned",))


def test_vocabulary_pickle_builds_no_other_objects(tmp_path, monkeypatch):
    from vpr_technique_nodes.regionvlad import load_vocabulary

    monkeypatch.chdir(tmp_path)
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({400: {256: {"conv3": Exploit()}}}, protocol=2))
    with pytest.raises(TechniqueError, match=r"holds a pickled object of type (posix|os|nt)\.system"):
        load_vocabulary(path, 400, 256)
    assert not (tmp_path / "pwned").exists()


# ---- refusals and errors --------------------------------------------------------------------------------

@requires_torch
@pytest.mark.parametrize("technique", CAFFE_TECHNIQUES)
def test_technique_refuses_to_start_without_its_converted_file(technique):
    from vpr_technique_nodes.caffe_technique import WHERE_WEIGHTS_COME_FROM

    files, _, _ = WHERE_WEIGHTS_COME_FROM[technique]
    with pytest.raises(TechniqueError, match="needs weights.*state_dict") as error:
        registry.create(technique)
    message = str(error.value)
    assert files.split(",")[0] in message and "VPR-Bench" in message and "vpr-weights convert" in message
    with pytest.raises(TechniqueError, match="does not exist.*VPR-Bench"):
        registry.create(technique, weights="missing.pt")


@pytest.mark.parametrize("technique", CAFFE_TECHNIQUES)
def test_without_torch_the_technique_says_how_to_install_it(technique, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(TechniqueError) as error:
        registry.create(technique, weights="weights.pt")
    assert str(error.value) == f"{technique}: {TORCH_MISSING}"


@requires_torch
def test_regionvlad_needs_its_vocabulary(tmp_path):
    rng = np.random.default_rng(14)
    _, out, _ = convert("regionvlad", tmp_path, rng)
    with pytest.raises(TechniqueError, match="needs a vocabulary.*Vocabulary_400_Protocol2.pkl"):
        registry.create("regionvlad", weights=str(out), width=WIDTH)
    with pytest.raises(TechniqueError, match="24 channels"):
        create("regionvlad", out, tmp_path, rng, vocabulary=str(vocabulary_file(tmp_path, rng, channels=10)))


@requires_torch
def test_caffe_technique_needs_cuda_when_asked_for_it(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    _, out, _ = convert("calc", tmp_path, np.random.default_rng(15))
    with pytest.raises(TechniqueError, match="no CUDA device"):
        create("calc", out, tmp_path, np.random.default_rng(15), device="cuda")


def bad_inputs(tmp_path: Path) -> dict[str, tuple[list[str], str]]:
    """name -> (vpr-weights arguments, the start of the one line it must print)."""
    rng = np.random.default_rng(16)
    weights, prototxt, model, mean = network_files("amosnet", tmp_path, rng)
    alexnet_order = tmp_path / "alexnet.prototxt"
    channels = {k: v[0].shape[0] for k, v in weights.items()}
    alexnet_order.write_text(caffenet_prototxt(channels, "conv5", norm_first=True))
    no_conv3 = tmp_path / "no_conv3.caffemodel"
    no_conv3.write_bytes(caffemodel({k: v for k, v in weights.items() if k != "conv3"}))
    truncated = tmp_path / "truncated.caffemodel"
    truncated.write_bytes(model.read_bytes()[:-1000])
    converted = tmp_path / "good.pt"

    def convert_args(caffemodel: Path, *extra: str, prototxt_file: Path = prototxt, width: int = WIDTH,
                     technique: str | None = "amosnet", mean_file: Path | None = mean) -> list[str]:
        return (["convert", str(caffemodel), "--prototxt", str(prototxt_file), "--out", str(converted),
                 "--width", str(width)] + (["--technique", technique] if technique else [])
                + (["--mean", str(mean_file)] if mean_file else []) + list(extra))

    return {
        "missing caffemodel": (convert_args(Path("nothing.caffemodel")),
                               "caffemodel nothing.caffemodel does not exist"),
        "prototxt as caffemodel": (convert_args(prototxt), f"{prototxt} is not a Caffe .caffemodel"),
        "truncated caffemodel": (convert_args(truncated), f"{truncated} is not a Caffe .caffemodel"),
        "other layer order": (convert_args(model, prototxt_file=alexnet_order),
                              f"{alexnet_order}: layer 3 is LRN 'norm1'"),
        "layer missing": (convert_args(no_conv3), f"{no_conv3} has no weights for layer 'conv3'"),
        "other width": (convert_args(model, width=8), f"{prototxt}: layer 1 is Convolution 'conv1'"),
        "no mean": (convert_args(model, mean_file=None), "amosnet subtracts a mean image: give it with --mean"),
        "mean not an array": (convert_args(model, mean_file=prototxt), f"{prototxt} is neither a .npy array"),
        "unknown technique": (convert_args(model, technique="sift"), "argument --technique: invalid choice"),
        "which technique": (convert_args(model, technique=None),
                            f"{prototxt} holds the network of amosnet, hybridnet, regionvlad"),
        "no command": ([], "the following arguments are required: command"),
        "check a missing file": (["check", "missing.pt", "--technique", "calc"],
                                 "calc: weights file missing.pt does not exist"),
        "check a caffemodel": (["check", str(model), "--technique", "amosnet"],
                               f"amosnet: {model} is not a torch state_dict"),
    }


CLI_CASES = ["missing caffemodel", "prototxt as caffemodel", "truncated caffemodel", "other layer order",
             "layer missing", "other width", "no mean", "mean not an array", "unknown technique", "which technique",
             "no command", "check a missing file", "check a caffemodel"]


@requires_torch
@pytest.mark.parametrize("case", CLI_CASES)
def test_vpr_weights_fails_with_one_line_and_status_2(case, tmp_path, capsys):
    from vpr_technique_nodes.weights_cli import main

    argv, start = bad_inputs(tmp_path)[case]
    capsys.readouterr()
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1, captured.err
    assert lines[0].startswith(f"vpr-weights: {start}"), lines[0]


@requires_torch
def test_check_refuses_a_file_for_another_network(tmp_path, capsys):
    from vpr_technique_nodes.weights_cli import main

    _, out, _ = convert("regionvlad", tmp_path, np.random.default_rng(17))
    capsys.readouterr()
    assert main(["check", str(out), "--technique", "amosnet", "--width", str(WIDTH)]) == 2
    assert "missing ['conv4.bias', 'conv4.weight', 'conv5.bias', 'conv5.weight']" in capsys.readouterr().err
    assert main(["check", str(out), "--technique", "regionvlad", "--width", "8"]) == 2
    assert "conv1.weight has shape (6, 3, 11, 11), the regionvlad network needs (12, 3, 11, 11)" in \
        capsys.readouterr().err
    vocabulary = vocabulary_file(tmp_path, np.random.default_rng(17))
    assert main(["check", str(out), "--technique", "regionvlad", "--width", str(WIDTH),
                 "--vocabulary", str(vocabulary)]) == 0
    assert "256 words x 24 channels" in capsys.readouterr().out


# ---- with the real files: agreement with VPR-Bench on Corridor ---------------------------------------------

VPR_BENCH_NAMES = {"amosnet": "AMOSNet", "hybridnet": "HybridNet", "calc": "CALC", "regionvlad": "RegionVLAD"}


@pytest.mark.slow
@requires_torch
@pytest.mark.parametrize("technique", CAFFE_TECHNIQUES)
def test_converted_files_agree_with_vpr_bench_on_corridor(technique):
    """Runs where VPR_CAFFE_WEIGHTS names a folder of files `vpr-weights convert` wrote from VPR-Bench's
    downloads (amosnet.pt, hybridnet.pt, calc.pt, regionvlad.pt, and Vocabulary_400_Protocol2.pkl):
    the bound of the hog agreement test (same computation, so the same matrix up to rounding), not yet
    measured with the real files."""
    from test_techniques import corridor_images, top1_accuracy

    from vpr_technique_nodes.precomputed import load_vpr_bench_matrix

    folder = os.environ.get("VPR_CAFFE_WEIGHTS")
    if not folder or not (Path(folder) / f"{technique}.pt").is_file():
        pytest.skip(f"set VPR_CAFFE_WEIGHTS to a folder holding {technique}.pt (README: checking the Caffe techniques)")
    extra = {"vocabulary": str(Path(folder) / "Vocabulary_400_Protocol2.pkl")} if technique == "regionvlad" else {}
    live = registry.create(technique, weights=str(Path(folder) / f"{technique}.pt"), **extra)
    live.fit(corridor_images("ref"))
    ours = live.similarity_matrix(corridor_images("query"))
    matrix = PRECOMPUTED / VPR_BENCH_NAMES[technique] / "precomputed_data_corrected.npy"
    theirs = load_vpr_bench_matrix(require_shared(matrix))
    r = float(np.corrcoef(ours.ravel(), theirs.ravel())[0, 1])
    print(f"{technique}: Pearson r {r:.4f}, top-1 {top1_accuracy(ours):.3f} (VPR-Bench {top1_accuracy(theirs):.3f})")
    assert r >= 0.99
    assert abs(top1_accuracy(ours) - top1_accuracy(theirs)) <= 0.02
