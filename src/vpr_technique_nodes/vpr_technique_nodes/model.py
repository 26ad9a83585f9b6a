"""`model`: a global-descriptor network from a file, as a technique: TorchScript (.pt, .ts, .torchscript; torch,
the CNN extra) or ONNX (.onnx; onnxruntime, the onnx extra), on the CPU or a CUDA device (`device`).

The network takes one float32 batch (n, channels, H, W) and returns one tensor, the descriptors (n, d); each row
is L2-normalised after the network when `normalise` is on, and matched by the dot product (`technique`). An image
(uint8, BGR or grey) becomes its row of the batch in three steps:
1. colour: rgb (channels R, G, B), bgr (B, G, R) or grey (one channel, 0.299 R + 0.587 G + 0.114 B); a grey image
   gives its one channel three times for rgb and bgr; values scaled to [0, 1] (/ 255);
2. resize to `input_size` (H, W), bilinear (cv2.INTER_LINEAR): stretch (to H x W, the aspect ratio not kept) or
   crop (scaled by max(H / h, W / w), the smallest scale that covers H x W, so that for a square H x W the
   shorter side becomes H; then the centre H x W cut out, the odd pixel left over on the bottom and right);
3. (x - mean) / std per channel, in the network's channel order (for bgr: B, G, R). Default: ImageNet's
   (mean 0.485, 0.456, 0.406 and std 0.229, 0.224, 0.225 for R, G, B); grey takes one value of each, given.

Settings: input_size, resize, mean, std, colour, normalise and batch each come from the parameter when it is
set, else from the sidecar (the model's file with the suffix .yaml, beside it: mymodel.onnx -> mymodel.yaml, a
YAML mapping of any of these keys; another key is an error), else the built-in default. A parameter is set when
it is not its "not set" value: [] for input_size, mean and std, "" for resize and colour, 0 for batch; normalise
is on unless the parameter or the sidecar turns it off (a boolean has no "not set"). Built-in defaults: resize
stretch, colour rgb, mean and std ImageNet's, batch 16 (images per forward pass; an ONNX input of a fixed batch
size takes that many, the last batch padded). input_size has none: without the parameter and the sidecar it is
the fixed (H, W) of an ONNX file's input, else an error asks for it.

At start the network runs once on a fixed random image: it must return one finite (1, d) tensor, else one line
names the file and what to do (as for any later batch). `summary` states d and the file's SHA-256; the SHA-256
and the preprocessing key the descriptor cache (`parameters`), so a changed file rebuilds the map.
"""
from __future__ import annotations

import hashlib
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np
import yaml

from vpr_technique_nodes.cnn import IMAGENET_MEAN, IMAGENET_STD, import_torch
from vpr_technique_nodes.technique import Technique, TechniqueError, l2_normalise

FORMATS = {".pt": "TorchScript", ".ts": "TorchScript", ".torchscript": "TorchScript", ".onnx": "ONNX"}
RESIZE = ("stretch", "crop")
COLOURS = ("rgb", "bgr", "grey")
SIDECAR_KEYS = ("input_size", "resize", "mean", "std", "colour", "normalise", "batch")
DEFAULT_RESIZE, DEFAULT_COLOUR, DEFAULT_BATCH = "stretch", "rgb", 16
ACCEPTED = ".pt, .ts, .torchscript (TorchScript) or .onnx (ONNX)"
ONNX_MISSING = ("ONNX files need onnxruntime, which is not installed: `.venv/bin/pip install onnxruntime==1.32.0` "
                "(or the extra, `pip install -e .[onnx]`)")
SAVE = {"TorchScript": "save the model with torch.jit.save(torch.jit.script(model), FILE)",
        "ONNX": "export the model with torch.onnx.export(model, (example,), FILE, dynamo=False)"}


@dataclass(frozen=True)
class Settings:
    """The preprocessing and output settings of a network, resolved (see the module docstring)."""

    input_size: tuple[int, int]
    resize: str = DEFAULT_RESIZE
    mean: tuple[float, ...] = tuple(IMAGENET_MEAN.tolist())  # R, G, B (`resolve` reverses them for bgr)
    std: tuple[float, ...] = tuple(IMAGENET_STD.tolist())
    colour: str = DEFAULT_COLOUR
    normalise: bool = True
    batch: int = DEFAULT_BATCH

    @property
    def channels(self) -> int:
        return 1 if self.colour == "grey" else 3


def network_input(image: np.ndarray, settings: Settings) -> np.ndarray:
    """The (channels, H, W) float32 input of one uint8 image (h x w x 3 BGR, or h x w grey): steps 1-3 of the
    module docstring."""

    x = image.astype(np.float32) / 255.0
    x = x[:, :, 0] if x.ndim == 3 and x.shape[2] == 1 else x
    if settings.colour == "grey":
        x = x if x.ndim == 2 else cv2.cvtColor(x, cv2.COLOR_BGR2GRAY)
    elif x.ndim == 2:
        x = np.repeat(x[:, :, None], 3, axis=2)
    (height, width), (h, w) = settings.input_size, x.shape[:2]
    if settings.resize == "crop":
        scale = max(height / h, width / w)
        size = (max(width, round(w * scale)), max(height, round(h * scale)))
        x = cv2.resize(x, size, interpolation=cv2.INTER_LINEAR) if size != (w, h) else x
        top, left = (x.shape[0] - height) // 2, (x.shape[1] - width) // 2
        x = x[top : top + height, left : left + width]
    elif (h, w) != (height, width):
        x = cv2.resize(x, (width, height), interpolation=cv2.INTER_LINEAR)
    x = x.reshape(height, width, -1)
    x = x[:, :, ::-1] if settings.colour == "rgb" else x
    mean, std = np.asarray(settings.mean, np.float32), np.asarray(settings.std, np.float32)
    return np.ascontiguousarray(((x - mean) / std).transpose(2, 0, 1), dtype=np.float32)


def read_sidecar(path: Path) -> dict[str, Any]:
    """The settings in the model's sidecar (FILE.yaml beside it; {} without one)."""
    sidecar = path.with_suffix(".yaml")
    if not sidecar.is_file():
        return {}
    try:
        data = yaml.safe_load(sidecar.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise TechniqueError(f"model: sidecar {sidecar} does not read as YAML ({_reason(error)}); write a mapping of "
                             f"{', '.join(SIDECAR_KEYS)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise TechniqueError(f"model: sidecar {sidecar} holds a {type(data).__name__}, not a mapping; write a mapping "
                             f"of {', '.join(SIDECAR_KEYS)}")
    unknown = sorted(str(key) for key in data if key not in SIDECAR_KEYS)
    if unknown:
        raise TechniqueError(f"model: sidecar {sidecar} has unknown key(s) {', '.join(unknown)}; its keys: "
                             f"{', '.join(SIDECAR_KEYS)}")
    return data


def resolve(given: dict[str, Any], sidecar: dict[str, Any], path: Path,
            fixed_size: tuple[int, int] | None = None) -> Settings:
    """The settings from the parameters `given` (their "not set" values skipped), the sidecar's and the built-in
    defaults, each checked; TechniqueError names where a bad value came from and what it accepts."""
    where = path.with_suffix(".yaml")

    def pick(key: str) -> tuple[Any, str]:
        value = given.get(key)
        if value not in (None, "", 0) and not (isinstance(value, (list, tuple)) and len(value) == 0):
            return value, f"parameter {key}"
        return (sidecar[key], f"{where}: {key}") if key in sidecar else (None, "")

    def bad(source: str, value: Any, accepts: str) -> TechniqueError:
        return TechniqueError(f"model: {source} must be {accepts}, got {value!r}")

    def numbers(key: str, default: np.ndarray, channels: int, colour: str) -> tuple[float, ...]:
        value, source = pick(key)
        if value is None:
            if channels == 1:
                raise TechniqueError(f"model: colour grey takes one {key} value, and there is no default: give "
                                     f"mean and std (e.g. -p mean:=[0.5] -p std:=[0.5]) or put them in {where}")
            return tuple(default[::-1].tolist() if colour == "bgr" else default.tolist())
        items = value if isinstance(value, (list, tuple)) else [value]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items) \
                or len(items) not in (1, channels) or key == "std" and any(v <= 0 for v in items):
            raise bad(source, value, f"{'1 or 3' if channels == 3 else 1} number(s){' > 0' if key == 'std' else ''}, "
                                     f"one per channel of colour {colour}")
        return tuple(float(v) for v in items)

    size, source = pick("input_size")
    if size is None and fixed_size is None:
        raise TechniqueError(f"model: {path} needs input_size (H, W), the image size the network takes: give it "
                             f"(-p input_size:=[224,224], or --param model.input_size=224,224) or put "
                             f"`input_size: [224, 224]` in its sidecar {where}")
    size = list(fixed_size) if size is None else size
    if not isinstance(size, (list, tuple)) or len(size) != 2 \
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size):
        raise bad(source, size, "two positive integers, the height and width (H, W)")
    choice = {}
    for key, choices, default in (("resize", RESIZE, DEFAULT_RESIZE), ("colour", COLOURS, DEFAULT_COLOUR)):
        value, source = pick(key)
        if value is not None and value not in choices:
            raise bad(source, value, f"one of {', '.join(choices)}")
        choice[key] = default if value is None else value
    channels = 1 if choice["colour"] == "grey" else 3
    batch, source = pick("batch")
    if batch is not None and (not isinstance(batch, int) or isinstance(batch, bool) or batch < 1):
        raise bad(source, batch, "a positive integer")
    normalise = sidecar.get("normalise", True)
    if not isinstance(normalise, bool):
        raise bad(f"{where}: normalise", normalise, "true or false")
    return Settings((int(size[0]), int(size[1])), choice["resize"],
                    numbers("mean", IMAGENET_MEAN, channels, choice["colour"]),
                    numbers("std", IMAGENET_STD, channels, choice["colour"]),
                    choice["colour"], bool(given.get("normalise", True)) and normalise,
                    DEFAULT_BATCH if batch is None else batch)


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _reason(error: BaseException) -> str:
    """An error in one line: the cause a TorchScript traceback ends with (its last "...Error: ..." line), else
    the text's lines joined, cut after the first sentence when it is long."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    causes = [line for line in lines if re.match(r"\w+(Error|Exception): ", line)]
    text = causes[-1] if causes else " ".join(lines) or type(error).__name__
    return text.split(". ")[0] + "." if len(text) > 160 and ". " in text else text


class TorchScriptNetwork:
    """A TorchScript file run by torch: a (n, c, H, W) float32 array in, its outputs as arrays out."""

    fixed_batch: int | None = None
    fixed_size: tuple[int, int] | None = None

    def __init__(self, path: Path, device: str) -> None:
        self.torch = torch = import_torch("model")
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise TechniqueError(f"model: device {device!r} asked for, but torch sees no CUDA device; use device:=cpu")
        self.device = device
        try:
            with warnings.catch_warnings():  # torch's notice that TorchScript is deprecated: the user chose the format
                warnings.simplefilter("ignore", DeprecationWarning)
                self.module = torch.jit.load(str(path), map_location=device).eval()
        except Exception as error:  # noqa: BLE001 - any unreadable file gets the same advice
            raise TechniqueError(f"model: {path} is not a TorchScript file ({_reason(error)}); "
                                 f"{SAVE['TorchScript'].replace('FILE', repr(str(path)))}") from None
        self.runs_on = device

    def __call__(self, inputs: np.ndarray) -> list[np.ndarray]:
        torch = self.torch
        with torch.inference_mode():
            out = self.module(torch.from_numpy(inputs).to(self.device))
        outputs = (list(out.values()) if isinstance(out, dict) else list(out) if isinstance(out, (tuple, list))
                   else [out])
        return [o.float().cpu().numpy() if isinstance(o, torch.Tensor) else np.asarray(o) for o in outputs]


class OnnxNetwork:
    """An ONNX file run by onnxruntime (CUDAExecutionProvider for device cuda[:N], else the CPU's)."""

    def __init__(self, path: Path, device: str) -> None:
        try:
            import onnxruntime as ort
        except ModuleNotFoundError as error:
            if error.name != "onnxruntime":
                raise
            raise TechniqueError(f"model: {path}: {ONNX_MISSING}") from None
        providers: list[Any] = ["CPUExecutionProvider"]
        if device.startswith("cuda"):
            if "CUDAExecutionProvider" not in ort.get_available_providers():
                raise TechniqueError(f"model: device {device!r} asked for, but onnxruntime has no "
                                     f"CUDAExecutionProvider (the onnxruntime-gpu build has it); use device:=cpu")
            index = int(device.partition(":")[2] or 0)
            providers.insert(0, ("CUDAExecutionProvider", {"device_id": index}))
        elif device != "cpu":
            raise TechniqueError(f"model: device must be cpu or cuda[:N], got {device!r}")
        options = ort.SessionOptions()
        options.log_severity_level = 3  # errors only: its warnings are not the user's business
        try:
            self.session = ort.InferenceSession(str(path), options, providers=providers)
        except Exception as error:  # noqa: BLE001 - any unreadable file gets the same advice
            raise TechniqueError(f"model: {path} is not an ONNX file onnxruntime can run ({_reason(error)}); "
                                 f"{SAVE['ONNX'].replace('FILE', repr(str(path)))}") from None
        if device.startswith("cuda") and "CUDAExecutionProvider" not in self.session.get_providers():
            raise TechniqueError(f"model: device {device!r} asked for, but onnxruntime could not start its "
                                 f"CUDAExecutionProvider (CUDA or cuDNN libraries missing?); use device:=cpu")
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise TechniqueError(f"model: {path} takes {len(inputs)} inputs ({', '.join(i.name for i in inputs)}); "
                                 f"the technique feeds one, the image batch (n, channels, H, W): export a model of one "
                                 f"input")
        self.input, shape = inputs[0].name, list(inputs[0].shape)
        fixed = [d if isinstance(d, int) and d > 0 else None for d in shape]
        self.declared = "x".join(str(d) for d in shape)
        self.fixed_batch = fixed[0] if len(fixed) == 4 else None
        self.fixed_size = (fixed[2], fixed[3]) if len(fixed) == 4 and None not in fixed[2:] else None
        self.runs_on = self.session.get_providers()[0]

    def __call__(self, inputs: np.ndarray) -> list[np.ndarray]:
        return [np.asarray(o) for o in self.session.run(None, {self.input: inputs})]


@dataclass
class Model(Technique):
    """The `model` technique: a TorchScript or ONNX global-descriptor network (the module docstring)."""

    model: str = ""
    input_size: Sequence[int] = ()
    resize: str = ""
    mean: Sequence[float] = ()
    std: Sequence[float] = ()
    colour: str = ""
    normalise: bool = True
    batch: int = 0
    device: str = "cpu"
    settings: Settings = field(init=False, repr=False)
    network: Any = field(default=None, init=False, repr=False)
    sha256: str = field(default="", init=False)
    length: int = field(default=0, init=False)  # the descriptor length d
    kind: str = field(default="", init=False)  # TorchScript or ONNX
    path: Path = field(default=Path(), init=False, repr=False)

    def __post_init__(self) -> None:
        self.name = "model"
        if not self.model:
            raise TechniqueError(f"model needs a file: set the model parameter to a network file, {ACCEPTED}, "
                                 f"with its preprocessing in the parameters or a sidecar FILE.yaml")
        path = Path(self.model)
        kind = FORMATS.get(path.suffix.lower())
        if kind is None:
            raise TechniqueError(f"model: {path} is not a file the technique reads ({path.suffix or 'no suffix'}); "
                                 f"accepted: {ACCEPTED}")
        if not path.is_file():
            raise TechniqueError(f"model: model file {path} does not exist; set model to a {ACCEPTED} file")
        sidecar = read_sidecar(path)  # before loading: a bad sidecar is refused at once
        self.network = (TorchScriptNetwork if kind == "TorchScript" else OnnxNetwork)(path, self.device)
        given = {"input_size": list(self.input_size), "resize": self.resize, "mean": list(self.mean),
                 "std": list(self.std), "colour": self.colour, "normalise": self.normalise, "batch": self.batch}
        self.settings = resolve(given, sidecar, path, self.network.fixed_size)
        self.kind, self.path = kind, path
        self.sha256 = sha256(path)
        height, width = self.settings.input_size
        probe = np.random.default_rng(0).integers(0, 256, (height, width, 3), dtype=np.uint8)
        self.length = self.forward(network_input(probe, self.settings)[None]).shape[1]

    @property
    def summary(self) -> str:
        """The model's line in the node's configure log: file, format, where it runs, descriptor length, SHA-256."""
        s = self.settings
        return (f"{self.path} ({self.kind}, {self.network.runs_on}): {self.length}-D descriptors of "
                f"{s.channels} x {s.input_size[0]} x {s.input_size[1]} {s.colour} inputs ({s.resize}), "
                f"sha256 {self.sha256}")

    def parameters(self) -> dict[str, Any]:
        s = self.settings
        return {"sha256": self.sha256, "input_size": list(s.input_size), "resize": s.resize, "mean": list(s.mean),
                "std": list(s.std), "colour": s.colour, "normalise": s.normalise}

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        """The network's (n, d) float32 output for a batch of inputs, checked: one 2-D finite output, one row each."""
        try:
            outputs = self.network(inputs)
        except TechniqueError:
            raise
        except Exception as error:  # noqa: BLE001 - the network's own refusal, reworded for the user
            declared = f", its input is declared {self.network.declared}" if hasattr(self.network, "declared") else ""
            raise TechniqueError(f"model: {self.path} refuses an input of shape {tuple(inputs.shape)}{declared} "
                                 f"({_reason(error)}); set input_size (H, W) and colour to what the network takes"
                                 ) from None
        if len(outputs) != 1:
            raise TechniqueError(f"model: {self.path} returns {len(outputs)} outputs; the technique takes one, the "
                                 f"(n, d) descriptors: save a model that returns only them")
        out = outputs[0]
        if out.ndim != 2 or len(out) != len(inputs):
            advice = ("a feature map: add a pooling head (e.g. global average pooling, then flatten) before saving"
                      if out.ndim == 4 else f"not (n, d) descriptors, one row per image of the batch of {len(inputs)}")
            raise TechniqueError(f"model: {self.path} returns an output of shape {tuple(out.shape)}, {advice}")
        bad = int((~np.isfinite(out).all(axis=1)).sum())
        if bad:
            raise TechniqueError(f"model: {self.path} gave NaN or inf in {bad} of {len(out)} descriptors; check the "
                                 f"model and its preprocessing (input_size, mean, std, colour)")
        return out.astype(np.float32, copy=False)

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        step = self.network.fixed_batch or self.settings.batch
        out = []
        for start in range(0, len(images), step):
            inputs = np.stack([network_input(image, self.settings) for image in images[start : start + step]])
            if self.network.fixed_batch and len(inputs) < step:  # an input of a fixed batch size: padded (its last)
                inputs = np.concatenate([inputs, np.repeat(inputs[-1:], step - len(inputs), axis=0)])
                out.append(self.forward(inputs)[: len(images) - start])
            else:
                out.append(self.forward(inputs))
        if not out:
            return np.zeros((0, self.length), np.float32)
        descriptors = np.concatenate(out)
        return l2_normalise(descriptors) if self.settings.normalise else descriptors
