"""Per technique: encode time per 160x120 image; match time per query (its top-20 ballot: the
similarities and their top K) against 111, 1,000 and 10,000 references; descriptor bytes per
reference; beside them the time numpy takes to read the stored descriptor matrix once (two ways: a
sum of every value, and `refs.max()`, numpy's fastest one-pass read here), and a per-reference
Python loop like VPR-Bench's. One process, this machine; BLAS and OpenCV use their default threads.

Reference maps beyond Corridor's 111 are the real descriptors tiled with noise (matching cost does
not depend on the values). The CNN techniques run with random full-size weights: timings only.
That includes VPR-Bench's Caffe techniques at their published sizes (amosnet and hybridnet: CaffeNet
conv5 on 227 x 227, 7,680 values, L1 score; calc: 120 x 160 grey, 1,064 values; regionvlad:
AlexNet conv3 on 227 x 227, 400 regions, 256 words, 98,304 values, whose 10,000-reference map would
hold 3.9 GB and is skipped); their python loop is VPR-Bench's perform_VPR (L1 for amosnet and
hybridnet), and their encode time is also given in CPU time. --device cuda runs the CNNs on a GPU;
--torch-threads N sets torch's CPU threads (on a machine whose cores are busy, torch's default threads
can wait far longer than they compute).

`model` (any TorchScript or ONNX network from a file) runs a ResNet-18-shaped network built here (the
torchvision layout: a 7 x 7 stem, four stages of two basic blocks, 64 to 512 channels, global average
pooling: 512 values; random weights) at 224 x 224, twice: scripted (model-ts, torch) and exported to ONNX
(model-onnx, onnxruntime; skipped without onnxruntime and onnx). Its encode time is also given per image
in batches of 16, as a map is described.

    python benchmarks/bench_techniques.py [--techniques hog,sad,cohog,alexnet,netvlad,amosnet,hybridnet,calc,regionvlad,model]
                                          [--sizes 111,1000,10000] [--device cpu] [--torch-threads N]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from vpr_technique_nodes import registry

CORRIDOR = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "vpr-bench" / "corridor"
CNNS = ("alexnet", "netvlad", "amosnet", "hybridnet", "calc", "regionvlad")
CAFFE = ("amosnet", "hybridnet", "calc", "regionvlad")
TOO_LARGE = {"regionvlad": 10_000}  # 98,304 float32 per reference: 3.9 GB at 10,000


def best_of(fn, repeat: int = 3, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        start = clock()
        fn()
        times.append(clock() - start)
    return min(times)


def random_weights(name: str, folder: Path) -> dict[str, str]:
    """The technique's weight parameters: random full-size files written in `folder`."""
    import torch

    from vpr_technique_nodes import cnn

    if name in CAFFE:
        from vpr_technique_nodes.caffe_nets import MEAN_KEY, build_network, network

        net = network(name)
        state = build_network(net).state_dict()
        if net.mean is not None:
            state[MEAN_KEY] = torch.full((3, 256, 256), 117.0)
        torch.save(state, folder / f"{name}.pt")
        out = {"weights": str(folder / f"{name}.pt")}
        if name == "regionvlad":
            np.save(folder / "vocabulary.npy", np.random.default_rng(0).normal(0, 30, (256, 384)))
            out["vocabulary"] = str(folder / "vocabulary.npy")
        return out
    if name == "alexnet":
        state = {f"features.{k}": v for k, v in cnn.alexnet_conv3().state_dict().items()}
    else:
        encoder, dim = cnn.vgg16_conv5()
        state = {**{f"encoder.{k}": v for k, v in encoder.state_dict().items()},
                 **{f"pool.{k}": v for k, v in cnn.netvlad_layer(dim, 64).state_dict().items()}}
    path = folder / f"{name}.pt"
    torch.save(state, path)
    return {"weights": str(path)}


def resnet18():
    """A ResNet-18-shaped descriptor network (torchvision's layout, random weights) in eval mode: (n, 512)."""
    import torch.nn as nn

    class Block(nn.Module):
        def __init__(self, cin: int, cout: int, stride: int) -> None:
            super().__init__()
            self.body = nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                                      nn.ReLU(inplace=True), nn.Conv2d(cout, cout, 3, 1, 1, bias=False),
                                      nn.BatchNorm2d(cout))
            self.skip = (nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
                         if stride != 1 or cin != cout else nn.Identity())

        def forward(self, x):
            return (self.body(x) + self.skip(x)).relu()

    stages, cin = [], 64
    for cout, stride in ((64, 1), (128, 2), (256, 2), (512, 2)):
        stages += [Block(cin, cout, stride), Block(cout, cout, 1)]
        cin = cout
    return nn.Sequential(nn.Conv2d(3, 64, 7, 2, 3, bias=False), nn.BatchNorm2d(64), nn.ReLU(inplace=True),
                         nn.MaxPool2d(3, 2, 1), *stages, nn.AdaptiveAvgPool2d(1), nn.Flatten()).eval()


def model_files(folder: Path) -> dict[str, dict[str, str]]:
    """model-ts and model-onnx: the ResNet-18-shaped network scripted and exported (ONNX when onnx and
    onnxruntime are installed), as the model technique's parameters."""
    import warnings

    import torch

    net, out = resnet18(), {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's notices that TorchScript and this exporter are deprecated
        torch.jit.save(torch.jit.script(net), str(folder / "resnet18.pt"))
        out["model-ts"] = {"model": str(folder / "resnet18.pt"), "input_size": [224, 224]}
        try:
            import onnxruntime  # noqa: F401

            torch.onnx.export(net, (torch.rand(1, 3, 224, 224),), str(folder / "resnet18.onnx"), dynamo=False,
                              input_names=["image"], dynamic_axes={"image": {0: "n"}})
            out["model-onnx"] = {"model": str(folder / "resnet18.onnx"), "input_size": [224, 224]}
        except (ImportError, torch.onnx.OnnxExporterError) as error:
            print(f"model-onnx skipped: {error}")
    return out


def python_loop(query: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """VPR-Bench style: one cosine similarity per reference in a Python loop."""
    out = np.empty(len(refs), np.float32)
    qn = np.linalg.norm(query)
    for i in range(len(refs)):
        out[i] = np.dot(query, refs[i]) / (qn * np.linalg.norm(refs[i]))
    return out


def l1_loop(query: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """VPR-Bench's AMOSNet / HybridNet perform_VPR: one L1 score per reference in a Python loop."""
    out = np.empty(len(refs), np.float32)
    for i in range(len(refs)):
        out[i] = 1 - np.sum(np.abs(query - refs[i])) / (256 * 256)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--techniques", default="hog,sad,cohog,alexnet,netvlad,amosnet,hybridnet,calc,regionvlad,model")
    parser.add_argument("--sizes", default="111,1000,10000")
    parser.add_argument("--device", default="cpu", help="the CNN and model techniques' device (cpu, cuda)")
    parser.add_argument("--torch-threads", type=int, default=0,
                        help="torch's CPU threads (default: torch's choice; 1 keeps a busy machine's timings sane)")
    args = parser.parse_args()
    if args.torch_threads:
        import torch

        torch.set_num_threads(args.torch_threads)
    sizes = [int(s) for s in args.sizes.split(",")]
    images = [cv2.imread(str(p)) for p in sorted((CORRIDOR / "ref").glob("*.jpg"))]
    query = cv2.imread(str(sorted((CORRIDOR / "query").glob("*.jpg"))[0]))
    rng = np.random.default_rng(0)
    print(f"{'technique':<10} {'encode ms':>9} {'bytes/ref':>10} {'refs':>6} {'match ms':>10} {'sum ms':>9} {'max ms':>9} "
          f"{'m/sum':>9} {'m/max':>9} {'py loop ms':>10} {'match us/ref':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        names = [n for name in args.techniques.split(",")
                 for n in ((name,) if name != "model" else ("model-ts", "model-onnx"))]
        models = model_files(Path(tmp)) if "model-ts" in names else {}
        for name in names:
            if name.startswith("model-"):
                if name not in models:
                    continue
                technique = registry.create("model", **models[name], device=args.device)
                batch = best_of(lambda: technique.describe([query] * 16), 3) / 16
                print(f"{name:<10} (encode: {batch * 1e3:.2f} ms per image in batches of 16; {technique.length} "
                      f"values, {technique.kind} on {technique.network.runs_on})")
            else:
                extra = {**random_weights(name, Path(tmp)), "device": args.device} if name in CNNS else {}
                technique = registry.create(name, **extra)
            encode = best_of(lambda: technique.describe([query]), 3 if name in CNNS or name in models else 5)
            if name == "cohog":
                encode += best_of(lambda: technique.goodness(query), 5)  # a query's region selection is part of it
            if name in CAFFE:  # CPU time too: on a machine whose cores are shared, wall time overstates it
                cpu = best_of(lambda: technique.describe([query]), 5, time.process_time)
                print(f"{name:<10} (encode: {cpu * 1e3:.2f} ms of this process's CPU time, all its threads)")
            technique.fit(images)
            real = technique.references
            bytes_per_ref = real.shape[1] * 4
            for n in sizes:
                if name == "cohog" and n > 1000:
                    print(f"{name:<10} {'':>9} {'':>10} {n:>6} {'(skipped: same cost per reference as at 1,000)':>47}")
                    continue
                if n >= TOO_LARGE.get(name, n + 1):
                    print(f"{name:<10} {'':>9} {'':>10} {n:>6} (skipped: {n * bytes_per_ref / 1e9:.1f} GB of "
                          f"descriptors; the same cost per reference as at the size before)")
                    continue
                tiles = -(-n // len(real))
                refs = np.tile(real, (tiles, 1))[:n]
                refs += rng.normal(0, 1e-3, refs.shape).astype(np.float32)
                technique.references = np.ascontiguousarray(refs)
                q = technique.describe([query])
                if name == "cohog":
                    good = technique.goodness(query)
                    match = best_of(lambda: technique.match(q[0], good), 2)
                else:
                    match = best_of(lambda: technique.nearest(q[0], 20), 5)  # a query's ballot: match + top-20
                read_sum = best_of(lambda: np.add.reduce(refs, axis=None), 5)  # every value once: a sum
                read_max = best_of(lambda: refs.max(), 5)  # numpy's fastest single pass here
                loop_of = l1_loop if name in ("amosnet", "hybridnet") else python_loop
                loop = best_of(lambda: loop_of(q[0], refs), 1) if name not in ("cohog", "sad") else float("nan")
                print(f"{name:<10} {encode * 1e3:9.2f} {bytes_per_ref:10d} {n:6d} {match * 1e3:10.2f} {read_sum * 1e3:9.2f} "
                      f"{read_max * 1e3:9.2f} {match / read_sum:9.2f} {match / read_max:9.2f} {loop * 1e3:10.1f} {match / n * 1e6:12.2f}")
                del refs


if __name__ == "__main__":
    main()
