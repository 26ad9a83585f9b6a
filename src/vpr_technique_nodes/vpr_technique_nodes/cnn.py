"""CNN techniques with torch, on the CPU or a CUDA device (`device`): AlexNet conv3 and NetVLAD.

torch is an optional extra (requirements-cnn.lock, `pip install -e .[cnn]`): without it both
techniques refuse to start with TORCH_MISSING, the line `tools/bootstrap` prints when it leaves them off.
Weights are never downloaded: each loads a state_dict file the user names (`weights`), and refuses
to start without one, saying which file it needs. `width` divides every layer's channel count
(1 = the published networks; tests use small random networks).

- alexnet: the conv3 activations of AlexNet (ReLU after the third convolution) as a global
  descriptor, L2-normalised, cosine similarity (Sünderhauf et al., "On the performance of ConvNet
  features for place recognition", IROS 2015). Keys as torchvision's AlexNet: features.{0,3,6}.*.
- netvlad: VGG16 conv5_3 features aggregated by a NetVLAD layer of `clusters` clusters, intra- and
  L2-normalised (Arandjelović et al., "NetVLAD", CVPR 2016). Keys as the pytorch-NetVLAD
  checkpoints' state_dict: encoder.{0,2,5,...}.* for the VGG16 convolutions, pool.conv.weight,
  pool.conv.bias, pool.centroids.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from vpr_technique_nodes.technique import Technique, TechniqueError, l2_normalise

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
VGG16_CONV = [64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512]

# One line, printed by tools/bootstrap when it leaves torch out and raised by the techniques without it.
TORCH_MISSING = (
    "CNN techniques (alexnet, netvlad, amosnet, hybridnet, calc, regionvlad; model's TorchScript files) are off: "
    "torch is not installed; "
    "for the CPU build run "
    "`PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu make bootstrap CNN=1`, "
    "on a GPU machine `.venv/bin/pip install torch==2.13.0` (PyPI's CUDA build)"
)

WHERE_WEIGHTS_COME_FROM = {
    "alexnet": "torchvision's ImageNet AlexNet: on a machine with internet, "
    "torch.save(torchvision.models.alexnet(weights='IMAGENET1K_V1').state_dict(), 'alexnet.pt')",
    "netvlad": "a pytorch-NetVLAD checkpoint (VGG16 + NetVLAD, 64 clusters, trained on Pittsburgh 30k): "
    "torch.save(torch.load('checkpoint.pth.tar')['state_dict'], 'netvlad.pt')",
}


def import_torch(technique: str):
    """The torch module, or a TechniqueError that names `technique` and says how to install torch."""
    try:
        import torch
    except ModuleNotFoundError as error:
        if error.name != "torch":
            raise
        raise TechniqueError(f"{technique}: {TORCH_MISSING}") from error
    return torch


def alexnet_conv3(width: int = 1):
    import torch.nn as nn

    c = lambda n: max(n // width, 1)  # noqa: E731
    layers = [nn.Conv2d(3, c(64), 11, 4, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
              nn.Conv2d(c(64), c(192), 5, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
              nn.Conv2d(c(192), c(384), 3, padding=1), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


def vgg16_conv5(width: int = 1):
    import torch.nn as nn

    layers, channels = [], 3
    for item in VGG16_CONV:
        if item == "M":
            layers.append(nn.MaxPool2d(2, 2))
        else:
            out = max(item // width, 1)
            layers += [nn.Conv2d(channels, out, 3, padding=1), nn.ReLU(inplace=True)]
            channels = out
    return nn.Sequential(*layers[:-1]), channels  # conv5_3 without its ReLU, as NetVLAD uses it


def netvlad_layer(dim: int, clusters: int):
    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    class NetVlad(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.conv = nn.Conv2d(dim, clusters, 1, bias=True)
            self.centroids = nn.Parameter(torch.rand(clusters, dim))

        def forward(self, x):
            n, d = x.shape[:2]
            x = F.normalize(x, p=2, dim=1)
            assign = F.softmax(self.conv(x).view(n, clusters, -1), dim=1)  # (n, K, HW)
            flat = x.view(n, d, -1)  # (n, D, HW)
            vlad = torch.einsum("nkp,ndp->nkd", assign, flat) - assign.sum(-1).unsqueeze(-1) * self.centroids
            vlad = F.normalize(vlad, p=2, dim=2).view(n, -1)
            return F.normalize(vlad, p=2, dim=1)

    return NetVlad()


@dataclass
class CnnTechnique(Technique):
    """Shared by the torch techniques: device choice, weight loading, preprocessing, batching."""

    weights: str = ""
    device: str = "cpu"
    width: int = 1
    input_size: tuple[int, int] = (224, 224)  # (height, width) the image is resized to
    batch: int = 16
    model: Any = field(default=None, init=False, repr=False)

    def build(self):
        raise NotImplementedError

    def __post_init__(self) -> None:
        torch = import_torch(self.name)
        if not self.weights:
            raise TechniqueError(
                f"{self.name} needs weights: set the `weights` parameter to a state_dict file (.pt). "
                f"They come from {WHERE_WEIGHTS_COME_FROM[self.name]}"
            )
        path = Path(self.weights)
        if not path.is_file():
            raise TechniqueError(f"{self.name}: weights file {path} does not exist ({WHERE_WEIGHTS_COME_FROM[self.name]})")
        if self.device.startswith("cuda") and not torch.cuda.is_available():
            raise TechniqueError(f"{self.name}: device {self.device!r} asked for, but torch sees no CUDA device; use device:=cpu")
        self.model = self.build()
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            self.model.load_state_dict(self.select(state), strict=True)
        except (RuntimeError, KeyError, ValueError) as error:
            raise TechniqueError(f"{self.name}: {path} does not fit the network (width={self.width}): {error}") from error
        self.model.to(self.device).eval()

    def select(self, state: dict) -> dict:
        return state

    def parameters(self) -> dict[str, Any]:
        return {"weights": str(Path(self.weights).resolve()), "width": self.width, "input_size": list(self.input_size),
                "mtime": Path(self.weights).stat().st_mtime_ns}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        import torch

        out = []
        for start in range(0, len(images), self.batch):
            chunk = []
            for img in images[start : start + self.batch]:
                rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
                rgb = cv2.resize(rgb, (self.input_size[1], self.input_size[0])).astype(np.float32) / 255.0
                chunk.append(((rgb - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1))
            with torch.inference_mode():
                x = torch.from_numpy(np.stack(chunk)).to(self.device)
                out.append(self.model(x).flatten(1).float().cpu().numpy())
        return l2_normalise(np.concatenate(out)) if out else np.zeros((0, 0), np.float32)


@dataclass
class AlexNet(CnnTechnique):
    input_size: tuple[int, int] = (227, 227)

    def __post_init__(self) -> None:
        self.name = "alexnet"
        super().__post_init__()

    def build(self):
        return alexnet_conv3(self.width)

    def select(self, state: dict) -> dict:
        """Keep torchvision's features.0/3/6 (the first three convolutions) of a full AlexNet state_dict."""
        wanted = {f"features.{i}.{p}" for i in (0, 3, 6) for p in ("weight", "bias")}
        missing = wanted - set(state)
        if missing:
            raise KeyError(f"missing {sorted(missing)}")
        return {k.removeprefix("features."): v for k, v in state.items() if k in wanted}


@dataclass
class NetVlad(CnnTechnique):
    clusters: int = 64
    input_size: tuple[int, int] = (240, 320)

    def __post_init__(self) -> None:
        self.name = "netvlad"
        super().__post_init__()

    def build(self):
        import torch.nn as nn

        encoder, dim = vgg16_conv5(self.width)
        model = nn.Module()
        model.encoder, model.pool = encoder, netvlad_layer(dim, self.clusters)
        model.forward = lambda x: model.pool(model.encoder(x))
        return model

    def parameters(self) -> dict[str, Any]:
        return {**super().parameters(), "clusters": self.clusters}
