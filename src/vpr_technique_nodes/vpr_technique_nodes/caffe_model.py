"""Caffe's file formats without Caffe: its protobuf messages, defined here with the protobuf package
(descriptor_pb2 and message_factory; no protoc, no generated code), and readers for the three files
VPR-Bench's Caffe techniques ship: `.caffemodel` (a binary NetParameter holding the trained blobs),
`deploy.prototxt` (a text NetParameter describing the layers) and `.binaryproto` (a BlobProto: a mean
image).

The messages are the subset of BVLC Caffe's src/caffe/proto/caffe.proto (same names, field numbers
and defaults) that deploy networks of convolutions, ReLU, pooling, LRN, inner products and flatten
layers use: NetParameter, LayerParameter, V1LayerParameter (the deprecated `layers` of models written
before 2015), BlobProto, BlobShape and the layer parameter messages. Fields not defined here are
skipped as unknown, so any Caffe file parses.

Reading weights: a blob's `data` is a packed repeated float (Caffe writes it so). To avoid one Python
float per value (a 230 MB model holds 60 million), a second message set, package `caffe_raw`,
declares `data` and `double_data` as bytes (the same wire encoding) and numpy reads them in one copy;
a blob written unpacked falls back to the typed message.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Iterator, NamedTuple

import numpy as np

from vpr_technique_nodes.technique import TechniqueError

# message -> [(field, number, label, type, options)]; type: a scalar, "enum:Name", or a message name
# (resolved in the same package). options: "packed" and/or "default=VALUE".
_FILLERS = [("type", 1, "optional", "string", "default=constant"), ("value", 2, "optional", "float", ""),
            ("std", 6, "optional", "float", "default=1")]
_CAFFE = {
    "BlobShape": [("dim", 1, "repeated", "int64", "packed")],
    "BlobProto": [("shape", 7, "optional", "BlobShape", ""), ("data", 5, "repeated", "float", "packed"),
                  ("diff", 6, "repeated", "float", "packed"), ("double_data", 8, "repeated", "double", "packed"),
                  ("double_diff", 9, "repeated", "double", "packed"), ("num", 1, "optional", "int32", "default=0"),
                  ("channels", 2, "optional", "int32", "default=0"), ("height", 3, "optional", "int32", "default=0"),
                  ("width", 4, "optional", "int32", "default=0")],
    "FillerParameter": _FILLERS,
    "NetStateRule": [("phase", 1, "optional", "enum:Phase", "")],
    "ConvolutionParameter": [
        ("num_output", 1, "optional", "uint32", ""), ("bias_term", 2, "optional", "bool", "default=true"),
        ("pad", 3, "repeated", "uint32", ""), ("kernel_size", 4, "repeated", "uint32", ""),
        ("stride", 6, "repeated", "uint32", ""), ("dilation", 18, "repeated", "uint32", ""),
        ("pad_h", 9, "optional", "uint32", "default=0"), ("pad_w", 10, "optional", "uint32", "default=0"),
        ("kernel_h", 11, "optional", "uint32", ""), ("kernel_w", 12, "optional", "uint32", ""),
        ("stride_h", 13, "optional", "uint32", ""), ("stride_w", 14, "optional", "uint32", ""),
        ("group", 5, "optional", "uint32", "default=1"), ("weight_filler", 7, "optional", "FillerParameter", ""),
        ("bias_filler", 8, "optional", "FillerParameter", "")],
    "PoolingParameter": [
        ("pool", 1, "optional", "enum:PoolMethod", "default=MAX"), ("pad", 4, "optional", "uint32", "default=0"),
        ("pad_h", 9, "optional", "uint32", "default=0"), ("pad_w", 10, "optional", "uint32", "default=0"),
        ("kernel_size", 2, "optional", "uint32", ""), ("kernel_h", 5, "optional", "uint32", ""),
        ("kernel_w", 6, "optional", "uint32", ""), ("stride", 3, "optional", "uint32", "default=1"),
        ("stride_h", 7, "optional", "uint32", ""), ("stride_w", 8, "optional", "uint32", ""),
        ("global_pooling", 12, "optional", "bool", "default=false"),
        ("round_mode", 13, "optional", "enum:RoundMode", "default=CEIL")],
    "LRNParameter": [
        ("local_size", 1, "optional", "uint32", "default=5"), ("alpha", 2, "optional", "float", "default=1"),
        ("beta", 3, "optional", "float", "default=0.75"),
        ("norm_region", 4, "optional", "enum:NormRegion", "default=ACROSS_CHANNELS"),
        ("k", 5, "optional", "float", "default=1")],
    "ReLUParameter": [("negative_slope", 1, "optional", "float", "default=0")],
    "FlattenParameter": [("axis", 1, "optional", "int32", "default=1"),
                         ("end_axis", 2, "optional", "int32", "default=-1")],
    "InnerProductParameter": [("num_output", 1, "optional", "uint32", ""),
                              ("bias_term", 2, "optional", "bool", "default=true"),
                              ("weight_filler", 3, "optional", "FillerParameter", ""),
                              ("bias_filler", 4, "optional", "FillerParameter", "")],
    "DropoutParameter": [("dropout_ratio", 1, "optional", "float", "default=0.5")],
    "InputParameter": [("shape", 1, "repeated", "BlobShape", "")],
    "LayerParameter": [
        ("name", 1, "optional", "string", ""), ("type", 2, "optional", "string", ""),
        ("bottom", 3, "repeated", "string", ""), ("top", 4, "repeated", "string", ""),
        ("phase", 10, "optional", "enum:Phase", ""), ("blobs", 7, "repeated", "BlobProto", ""),
        ("include", 8, "repeated", "NetStateRule", ""), ("exclude", 9, "repeated", "NetStateRule", ""),
        ("convolution_param", 106, "optional", "ConvolutionParameter", ""),
        ("dropout_param", 108, "optional", "DropoutParameter", ""),
        ("flatten_param", 135, "optional", "FlattenParameter", ""),
        ("inner_product_param", 117, "optional", "InnerProductParameter", ""),
        ("input_param", 143, "optional", "InputParameter", ""),
        ("lrn_param", 118, "optional", "LRNParameter", ""),
        ("pooling_param", 121, "optional", "PoolingParameter", ""),
        ("relu_param", 123, "optional", "ReLUParameter", "")],
    "V1LayerParameter": [
        ("bottom", 2, "repeated", "string", ""), ("top", 3, "repeated", "string", ""),
        ("name", 4, "optional", "string", ""), ("include", 32, "repeated", "NetStateRule", ""),
        ("exclude", 33, "repeated", "NetStateRule", ""), ("type", 5, "optional", "enum:LayerType", ""),
        ("blobs", 6, "repeated", "BlobProto", ""),
        ("convolution_param", 10, "optional", "ConvolutionParameter", ""),
        ("dropout_param", 12, "optional", "DropoutParameter", ""),
        ("inner_product_param", 17, "optional", "InnerProductParameter", ""),
        ("lrn_param", 18, "optional", "LRNParameter", ""),
        ("pooling_param", 19, "optional", "PoolingParameter", ""),
        ("relu_param", 30, "optional", "ReLUParameter", "")],
    "NetParameter": [
        ("name", 1, "optional", "string", ""), ("input", 3, "repeated", "string", ""),
        ("input_shape", 8, "repeated", "BlobShape", ""), ("input_dim", 4, "repeated", "int32", ""),
        ("layer", 100, "repeated", "LayerParameter", ""), ("layers", 2, "repeated", "V1LayerParameter", "")],
}
# The weights-only view of the same files: blob values as bytes (see the module docstring).
_RAW = {
    "BlobShape": _CAFFE["BlobShape"],
    "BlobProto": [("shape", 7, "optional", "BlobShape", ""), ("data", 5, "optional", "bytes", ""),
                  ("double_data", 8, "optional", "bytes", ""), ("num", 1, "optional", "int32", ""),
                  ("channels", 2, "optional", "int32", ""), ("height", 3, "optional", "int32", ""),
                  ("width", 4, "optional", "int32", "")],
    "LayerParameter": [("name", 1, "optional", "string", ""), ("type", 2, "optional", "string", ""),
                       ("blobs", 7, "repeated", "BlobProto", "")],
    "V1LayerParameter": [("name", 4, "optional", "string", ""), ("type", 5, "optional", "int32", ""),
                         ("blobs", 6, "repeated", "BlobProto", "")],
    "NetParameter": [("layer", 100, "repeated", "LayerParameter", ""),
                     ("layers", 2, "repeated", "V1LayerParameter", "")],
}
# V1LayerParameter.LayerType: the enum names old models use, and the type strings Caffe upgrades them to.
V1_LAYER_TYPES = {
    "NONE": (0, ""), "ABSVAL": (35, "AbsVal"), "ACCURACY": (1, "Accuracy"), "ARGMAX": (30, "ArgMax"),
    "BNLL": (2, "BNLL"), "CONCAT": (3, "Concat"), "CONTRASTIVE_LOSS": (37, "ContrastiveLoss"),
    "CONVOLUTION": (4, "Convolution"), "DATA": (5, "Data"), "DECONVOLUTION": (39, "Deconvolution"),
    "DROPOUT": (6, "Dropout"), "DUMMY_DATA": (32, "DummyData"), "EUCLIDEAN_LOSS": (7, "EuclideanLoss"),
    "ELTWISE": (25, "Eltwise"), "EXP": (38, "Exp"), "FLATTEN": (8, "Flatten"), "HDF5_DATA": (9, "HDF5Data"),
    "HDF5_OUTPUT": (10, "HDF5Output"), "HINGE_LOSS": (28, "HingeLoss"), "IM2COL": (11, "Im2col"),
    "IMAGE_DATA": (12, "ImageData"), "INFOGAIN_LOSS": (13, "InfogainLoss"), "INNER_PRODUCT": (14, "InnerProduct"),
    "LRN": (15, "LRN"), "MEMORY_DATA": (29, "MemoryData"), "MULTINOMIAL_LOGISTIC_LOSS": (16, "MultinomialLogisticLoss"),
    "MVN": (34, "MVN"), "POOLING": (17, "Pooling"), "POWER": (26, "Power"), "RELU": (18, "ReLU"),
    "SIGMOID": (19, "Sigmoid"), "SIGMOID_CROSS_ENTROPY_LOSS": (27, "SigmoidCrossEntropyLoss"),
    "SILENCE": (36, "Silence"), "SOFTMAX": (20, "Softmax"), "SOFTMAX_LOSS": (21, "SoftmaxWithLoss"),
    "SPLIT": (22, "Split"), "SLICE": (33, "Slice"), "TANH": (23, "TanH"), "WINDOW_DATA": (24, "WindowData"),
    "THRESHOLD": (31, "Threshold"),
}
_ENUMS = {
    "Phase": [("TRAIN", 0), ("TEST", 1)],
    "PoolMethod": [("MAX", 0), ("AVE", 1), ("STOCHASTIC", 2)],
    "NormRegion": [("ACROSS_CHANNELS", 0), ("WITHIN_CHANNEL", 1)],
    "RoundMode": [("CEIL", 0), ("FLOOR", 1)],
    "LayerType": [(name, number) for name, (number, _) in V1_LAYER_TYPES.items()],
}


def _file(package: str, messages: dict, enums: dict):
    from google.protobuf import descriptor_pb2

    F = descriptor_pb2.FieldDescriptorProto
    scalars = {"string": F.TYPE_STRING, "bytes": F.TYPE_BYTES, "float": F.TYPE_FLOAT, "double": F.TYPE_DOUBLE,
               "int32": F.TYPE_INT32, "int64": F.TYPE_INT64, "uint32": F.TYPE_UINT32, "bool": F.TYPE_BOOL}
    proto = descriptor_pb2.FileDescriptorProto(name=f"{package}.proto", package=package, syntax="proto2")
    for enum, values in enums.items():
        e = proto.enum_type.add(name=enum)
        for name, number in values:
            e.value.add(name=name, number=number)
    for message, fields in messages.items():
        m = proto.message_type.add(name=message)
        for name, number, label, kind, options in fields:
            f = m.field.add(name=name, number=number,
                            label=F.LABEL_REPEATED if label == "repeated" else F.LABEL_OPTIONAL)
            if kind in scalars:
                f.type = scalars[kind]
            elif kind.startswith("enum:"):
                f.type, f.type_name = F.TYPE_ENUM, f".{package}.{kind[5:]}"
            else:
                f.type, f.type_name = F.TYPE_MESSAGE, f".{package}.{kind}"
            for option in filter(None, options.split()):
                if option == "packed":
                    f.options.packed = True
                else:
                    f.default_value = option.removeprefix("default=")
    return proto


@functools.cache
def _classes() -> dict[str, type]:
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()  # private: nothing else sees (or clashes with) these names
    pool.Add(_file("caffe", _CAFFE, _ENUMS))
    pool.Add(_file("caffe_raw", _RAW, {}))
    return {f"{package}.{name}": message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{package}.{name}"))
            for package, messages in (("caffe", _CAFFE), ("caffe_raw", _RAW)) for name in messages}


def message(name: str) -> type:
    """The message class `name` ("caffe.NetParameter", "caffe_raw.BlobProto", ...); the classes are built on
    the first call, so that importing this module needs no protobuf (the cnn extra's)."""
    return _classes()[name]
_V1_TYPE_NAMES = {number: string for number, string in V1_LAYER_TYPES.values()}


def blob_array(blob, where: str) -> np.ndarray:
    """A BlobProto's values as float32, shaped by its `shape` or, in files before 2015, its 4-D
    (num, channels, height, width)."""
    if blob.HasField("shape"):
        shape = tuple(int(d) for d in blob.shape.dim)
    else:
        shape = (blob.num, blob.channels, blob.height, blob.width)
    count = int(np.prod(shape, dtype=np.int64))
    if blob.data:
        values = np.frombuffer(blob.data, "<f4")
    else:
        values = np.frombuffer(blob.double_data, "<f8")
    if values.size != count:  # written unpacked (or in several chunks): read it as the typed message
        typed = message("caffe.BlobProto").FromString(blob.SerializeToString())
        values = np.array(typed.data or typed.double_data, np.float64)
    if values.size != count:
        raise TechniqueError(f"{where} holds {values.size} values but its shape {shape} needs {count}")
    return values.astype(np.float32).reshape(shape)


def _read_bytes(path: str | Path, what: str) -> bytes:
    path = Path(path)
    if not path.is_file():
        raise TechniqueError(f"{what} {path} does not exist")
    return path.read_bytes()


def read_caffemodel(path: str | Path, layers: set[str] | None = None) -> dict[str, list[np.ndarray]]:
    """Each layer's blobs (float32 arrays, Caffe's layout) by layer name, from a .caffemodel file;
    with `layers`, only those layers' blobs become arrays (the others' names are listed, with no blobs)."""
    from google.protobuf.message import DecodeError

    net = message("caffe_raw.NetParameter")()
    try:
        net.ParseFromString(_read_bytes(path, "caffemodel"))
    except DecodeError as error:
        raise TechniqueError(f"{path} is not a Caffe .caffemodel (binary NetParameter): {error}") from error
    weights = {layer.name: [blob_array(b, f"{path}: layer {layer.name!r} blob {i}") for i, b in enumerate(layer.blobs)]
               if layers is None or layer.name in layers else []
               for layer in list(net.layer) or list(net.layers) if len(layer.blobs)}
    if not weights:
        raise TechniqueError(f"{path} holds no layer with weights: is it a .caffemodel (not a .prototxt or a "
                             f"solver state)?")
    return weights


def read_prototxt(path: str | Path):
    """The NetParameter of a text .prototxt (fields outside the subset defined here are skipped)."""
    from google.protobuf import text_format

    try:
        text = _read_bytes(path, "prototxt").decode("utf-8")
        return text_format.Parse(text, message("caffe.NetParameter")(), allow_unknown_field=True)
    except (text_format.ParseError, UnicodeDecodeError) as error:
        raise TechniqueError(f"{path} is not a Caffe .prototxt (text NetParameter): {error}") from error


def read_mean(path: str | Path) -> np.ndarray:
    """A mean image (channels, height, width) or per-channel means (channels,): a .npy array or a
    Caffe .binaryproto BlobProto (its first item)."""
    from google.protobuf.message import DecodeError

    path = Path(path)
    data = _read_bytes(path, "mean file")
    if data[:6] == b"\x93NUMPY":
        try:
            mean = np.load(path, allow_pickle=False).astype(np.float32)
        except ValueError as error:
            raise TechniqueError(f"{path} is not a numeric .npy mean: {error}") from error
    else:
        try:
            blob = message("caffe_raw.BlobProto").FromString(data)
        except DecodeError as error:
            raise TechniqueError(f"{path} is neither a .npy array nor a Caffe .binaryproto: {error}") from error
        mean = blob_array(blob, f"{path}")
        mean = mean[0] if mean.ndim == 4 else mean
    if mean.ndim not in (1, 3) or mean.shape[0] not in (1, 3) or mean.size == 0:
        raise TechniqueError(f"{path} holds an array of shape {mean.shape}; a mean is (channels, height, width) "
                             f"or (channels,)")
    return mean


class ProtoLayer(NamedTuple):
    """One layer of a prototxt, whichever format (LayerParameter or V1LayerParameter) it was written in."""

    name: str
    type: str
    bottom: tuple[str, ...]
    top: tuple[str, ...]
    message: object  # the LayerParameter / V1LayerParameter, for its *_param fields


def layers_of(net) -> Iterator[ProtoLayer]:
    """The layers of a NetParameter that Caffe builds in its TEST phase, in order."""
    for layer in list(net.layer) or list(net.layers):
        if any(rule.HasField("phase") and rule.phase == 0 for rule in layer.include):
            continue  # a TRAIN-only layer
        if any(rule.HasField("phase") and rule.phase == 1 for rule in layer.exclude):
            continue
        kind = layer.type if isinstance(layer.type, str) else _V1_TYPE_NAMES.get(layer.type, str(layer.type))
        yield ProtoLayer(layer.name, kind, tuple(layer.bottom), tuple(layer.top), layer)


def input_shape(net) -> tuple[str, tuple[int, ...]] | None:
    """The network input's blob name and shape (batch first), from `input`/`input_dim`/`input_shape`
    or an Input layer; None when the prototxt states none."""
    if len(net.input):
        if len(net.input_shape):
            return net.input[0], tuple(int(d) for d in net.input_shape[0].dim)
        if len(net.input_dim) >= 4:
            return net.input[0], tuple(int(d) for d in net.input_dim[:4])
    for layer in net.layer:
        if layer.type == "Input" and len(layer.input_param.shape) and len(layer.top):
            return layer.top[0], tuple(int(d) for d in layer.input_param.shape[0].dim)
    return None
