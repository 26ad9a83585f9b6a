"""The `model` technique: tiny networks built here (a few convolutions and a pooling head, random weights: no
accuracy is claimed), scripted, traced and exported to ONNX; the files agree with eager torch; the preprocessing
against tensors computed by hand; the one-line refusals; the sidecar and its override rule; the node and
vpr-evaluate paths."""
from __future__ import annotations

import csv
import json
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import BAGS
from vpr_technique_nodes import registry
from vpr_technique_nodes.technique import TechniqueError

torch = pytest.importorskip("torch", reason="the model technique's TorchScript path and these tests' models need torch")
nn = torch.nn

from vpr_technique_nodes.model import Model, Settings, network_input, resolve  # noqa: E402

SIZE = (24, 32)  # (H, W) the tiny networks take in these tests


def have_onnxruntime() -> bool:
    try:
        import onnx  # noqa: F401  (torch's exporter writes through it)
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


needs_onnx = pytest.mark.skipif(not have_onnxruntime(), reason="needs onnxruntime and onnx (the onnx extra: "
                                "requirements-onnx.lock, installed by `make bootstrap`)")


def tiny(channels: int = 3, dims: int = 16, seed: int = 0, head: bool = True) -> nn.Module:
    """Two convolutions, then global average pooling and flatten (the pooling head), in eval mode."""
    torch.manual_seed(seed)
    layers = [nn.Conv2d(channels, 8, 3, padding=1), nn.ReLU(), nn.Conv2d(8, dims, 3, stride=2, padding=1), nn.ReLU()]
    return nn.Sequential(*layers, *([nn.AdaptiveAvgPool2d(1), nn.Flatten()] if head else [])).eval()


class Fixed(nn.Module):
    """A network that takes only SIZE inputs: flatten, then a linear layer."""

    def __init__(self) -> None:
        super().__init__()
        torch.manual_seed(1)
        self.linear = nn.Linear(3 * SIZE[0] * SIZE[1], 8)

    def forward(self, x):
        return self.linear(torch.flatten(x, 1))


class TwoOutputs(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.body = tiny()

    def forward(self, x):
        d = self.body(x)
        return d, d * 2


class NotFinite(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.body = tiny()

    def forward(self, x):
        d = self.body(x)
        return d / (d * 0)  # 0 / 0 and x / 0: NaN and inf


def example(channels: int = 3, n: int = 2):
    return torch.rand(n, channels, *SIZE)


def script(model: nn.Module, path: Path) -> Path:
    torch.jit.save(torch.jit.script(model), str(path))
    return path


def trace(model: nn.Module, path: Path, channels: int = 3) -> Path:
    torch.jit.save(torch.jit.trace(model, example(channels)), str(path))
    return path


def export(model: nn.Module, path: Path, channels: int = 3, dynamic: bool = True) -> Path:
    """An ONNX file of `model` (torch's TorchScript-based exporter); with `dynamic`, batch, height and width
    are free, else the input is fixed at (1, channels, *SIZE)."""
    axes = {"image": {0: "n", 2: "h", 3: "w"}} if dynamic else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's deprecation notice
        torch.onnx.export(model, (example(channels, 1),), str(path), dynamo=False, input_names=["image"],
                          dynamic_axes=axes)
    return path


def images(n: int = 5, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (48 + 8 * i, 64 + 4 * i, 3), dtype=np.uint8) for i in range(n)]


def one_line(error: pytest.ExceptionInfo) -> str:
    text = str(error.value)
    assert "\n" not in text and text.startswith("model"), text
    return text


# --- descriptors ----------------------------------------------------------------------------------------------
@needs_onnx
@pytest.mark.parametrize("resize, colour", [("stretch", "rgb"), ("crop", "bgr")])
def test_scripted_traced_and_onnx_files_give_the_descriptors_of_eager_torch_to_1e5(tmp_path, resize, colour):
    model = tiny()
    files = [script(model, tmp_path / "m.pt"), trace(model, tmp_path / "m.ts"), export(model, tmp_path / "m.onnx")]
    pictures = images()
    for path in files:
        technique = registry.create("model", model=str(path), input_size=list(SIZE), resize=resize, colour=colour,
                                    batch=2)  # batches of 2 over 5 images: the last one short
        got = technique.describe(pictures)
        with torch.inference_mode():  # the same inputs (the preprocessing is checked on its own below)
            eager = model(torch.from_numpy(np.stack([network_input(i, technique.settings) for i in pictures]))).numpy()
        eager /= np.linalg.norm(eager, axis=1, keepdims=True)
        assert got.shape == (5, 16) and got.dtype == np.float32 and technique.length == 16
        np.testing.assert_allclose(got, eager, atol=1e-5, err_msg=str(path))
        assert np.allclose(np.linalg.norm(got, axis=1), 1, atol=1e-6)


@needs_onnx
def test_an_onnx_file_of_a_fixed_input_gives_its_size_and_is_run_at_its_batch_size(tmp_path):
    model = tiny()
    technique = registry.create("model", model=str(export(model, tmp_path / "fixed.onnx", dynamic=False)), batch=4)
    assert technique.settings.input_size == SIZE and technique.network.fixed_batch == 1
    reference = registry.create("model", model=str(script(model, tmp_path / "m.pt")), input_size=list(SIZE))
    np.testing.assert_allclose(technique.describe(images(3)), reference.describe(images(3)), atol=1e-5)


def test_normalise_off_keeps_the_network_output(tmp_path):
    path = script(tiny(), tmp_path / "m.pt")
    raw = registry.create("model", model=str(path), input_size=list(SIZE), normalise=False).describe(images(3))
    unit = registry.create("model", model=str(path), input_size=list(SIZE)).describe(images(3))
    assert not np.allclose(np.linalg.norm(raw, axis=1), 1)
    np.testing.assert_allclose(raw / np.linalg.norm(raw, axis=1, keepdims=True), unit, atol=1e-6)


# --- preprocessing, by hand ---------------------------------------------------------------------------------------
def by_hand(image: np.ndarray, resize: str, colour: str, mean, std) -> np.ndarray:
    """The input of a (2H, 4W) BGR image for input_size (H, W), computed without cv2: bilinear sampling at a scale
    of 1/2 averages pixels 2i and 2i + 1, at 1/4 pixels 4i + 1 and 4i + 2 (cv2's pixel-centre convention)."""
    height, width = SIZE
    x = image.astype(np.float64) / 255
    x = (0.299 * x[:, :, 2] + 0.587 * x[:, :, 1] + 0.114 * x[:, :, 0])[:, :, None] if colour == "grey" else x
    rows = (x[0::2] + x[1::2]) / 2  # height 2H -> H
    if resize == "stretch":  # width 4W -> W
        out = (rows[:, 1::4] + rows[:, 2::4]) / 2
    else:  # scale max(H / 2H, W / 4W) = 1/2: width 4W -> 2W, then the centre W columns
        out = ((rows[:, 0::2] + rows[:, 1::2]) / 2)[:, width // 2 : width // 2 + width]
    out = out[:, :, ::-1] if colour == "rgb" else out
    return ((out - np.asarray(mean)) / np.asarray(std)).transpose(2, 0, 1)


@pytest.mark.parametrize("resize", ["stretch", "crop"])
@pytest.mark.parametrize("colour", ["rgb", "bgr", "grey"])
def test_preprocessing_matches_a_tensor_computed_by_hand(resize, colour):
    image = np.random.default_rng(3).integers(0, 256, (2 * SIZE[0], 4 * SIZE[1], 3), dtype=np.uint8)
    mean, std = ([0.3], [0.2]) if colour == "grey" else ([0.1, 0.2, 0.3], [0.5, 0.25, 0.2])
    got = network_input(image, Settings(SIZE, resize=resize, colour=colour, mean=tuple(mean), std=tuple(std)))
    assert got.shape == ((1 if colour == "grey" else 3), *SIZE) and got.dtype == np.float32
    np.testing.assert_allclose(got, by_hand(image, resize, colour, mean, std), atol=1e-5)


def test_a_grey_image_gives_its_channel_three_times_and_crop_of_the_right_size_only_cuts():
    grey = np.random.default_rng(4).integers(0, 256, (SIZE[0], 3 * SIZE[1]), dtype=np.uint8)  # no scaling needed
    got = network_input(grey, Settings(SIZE, resize="crop", mean=(0.0,), std=(1.0,)))
    left = SIZE[1]  # (3W - W) // 2
    for channel in got:
        np.testing.assert_allclose(channel, grey[:, left : left + SIZE[1]] / 255, atol=1e-6)


def test_the_default_mean_and_std_are_imagenets_in_the_networks_channel_order(tmp_path):
    path = tmp_path / "m.pt"
    rgb = resolve({}, {}, path, SIZE)
    bgr = resolve({"colour": "bgr"}, {}, path, SIZE)
    assert rgb.mean == pytest.approx((0.485, 0.456, 0.406)) and rgb.std == pytest.approx((0.229, 0.224, 0.225))
    assert bgr.mean == pytest.approx((0.406, 0.456, 0.485)) and bgr.std == pytest.approx((0.225, 0.224, 0.229))
    assert (rgb.resize, rgb.colour, rgb.normalise, rgb.batch) == ("stretch", "rgb", True, 16)
    with pytest.raises(TechniqueError) as error:
        resolve({"colour": "grey"}, {}, path, SIZE)  # ImageNet's three values do not fit one channel
    assert "colour grey takes one mean value" in one_line(error)


# --- refusals -------------------------------------------------------------------------------------------------------
def formats(tmp_path: Path, model: nn.Module, name: str) -> list[Path]:
    onnx = [export(model, tmp_path / f"{name}.onnx")] if have_onnxruntime() else []
    return [script(model, tmp_path / f"{name}.pt"), *onnx]


def test_a_wrong_input_size_is_one_line_naming_the_file_and_the_shape(tmp_path):
    for path in formats(tmp_path, Fixed(), "fixed"):
        with pytest.raises(TechniqueError) as error:
            registry.create("model", model=str(path), input_size=[20, 20])
        text = one_line(error)
        assert str(path) in text and "refuses an input of shape (1, 3, 20, 20)" in text and "set input_size" in text
    with pytest.raises(TechniqueError) as error:  # the channel count is the network's too
        registry.create("model", model=str(tmp_path / "fixed.pt"), input_size=list(SIZE), colour="grey", mean=[0.5],
                        std=[0.5])
    assert "refuses an input of shape (1, 1, 24, 32)" in one_line(error)


def test_two_outputs_are_one_line(tmp_path):
    for path in formats(tmp_path, TwoOutputs().eval(), "two"):
        with pytest.raises(TechniqueError) as error:
            registry.create("model", model=str(path), input_size=list(SIZE))
        assert f"{path} returns 2 outputs; the technique takes one" in one_line(error)


def test_a_nan_or_inf_output_is_one_line(tmp_path):
    for path in formats(tmp_path, NotFinite().eval(), "nan"):
        with pytest.raises(TechniqueError) as error:
            registry.create("model", model=str(path), input_size=list(SIZE))
        assert f"{path} gave NaN or inf in 1 of 1 descriptors" in one_line(error)


def test_an_output_that_is_not_2d_says_its_shape_and_for_a_feature_map_to_add_a_pooling_head(tmp_path):
    for path in formats(tmp_path, tiny(head=False), "map"):
        with pytest.raises(TechniqueError) as error:
            registry.create("model", model=str(path), input_size=list(SIZE))
        assert "returns an output of shape (1, 16, 12, 16), a feature map: add a pooling head" in one_line(error)
    flat = script(nn.Sequential(tiny(), nn.Flatten(0)).eval(), tmp_path / "flat.pt")
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(flat), input_size=list(SIZE))
    assert "returns an output of shape (16,), not (n, d) descriptors" in one_line(error)


def test_a_missing_corrupt_or_unknown_file_is_one_line(tmp_path):
    with pytest.raises(TechniqueError) as error:
        registry.create("model")
    assert "model needs a file: set the model parameter" in one_line(error)
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(tmp_path / "nowhere.onnx"), input_size=list(SIZE))
    assert f"model file {tmp_path / 'nowhere.onnx'} does not exist" in one_line(error)
    (tmp_path / "weights.h5").write_bytes(b"\x89HDF")
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(tmp_path / "weights.h5"), input_size=list(SIZE))
    assert "(.h5); accepted: .pt, .ts, .torchscript (TorchScript) or .onnx (ONNX)" in one_line(error)
    torch.save(tiny().state_dict(), tmp_path / "state.pt")  # a state_dict, not a TorchScript file
    corrupt = [(tmp_path / "state.pt", "is not a TorchScript file"), (tmp_path / "cut.pt", "is not a TorchScript file")]
    (tmp_path / "cut.pt").write_bytes(script(tiny(), tmp_path / "whole.pt").read_bytes()[:300])
    if have_onnxruntime():
        (tmp_path / "cut.onnx").write_bytes(export(tiny(), tmp_path / "whole.onnx").read_bytes()[:300])
        corrupt.append((tmp_path / "cut.onnx", "is not an ONNX file onnxruntime can run"))
    for path, what in corrupt:
        with pytest.raises(TechniqueError) as error:
            registry.create("model", model=str(path), input_size=list(SIZE))
        assert f"{path} {what}" in one_line(error) and "torch." in str(error.value)  # how to save it


def test_without_input_size_anywhere_it_asks_for_it(tmp_path):
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(script(tiny(), tmp_path / "m.pt")))
    assert "needs input_size (H, W)" in one_line(error) and "--param model.input_size=224,224" in str(error.value)


def test_without_onnxruntime_an_onnx_file_is_refused_with_the_install_line(tmp_path, monkeypatch):
    (tmp_path / "m.onnx").write_bytes(b"any")
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime: ModuleNotFoundError
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(tmp_path / "m.onnx"), input_size=list(SIZE))
    assert "ONNX files need onnxruntime, which is not installed: `.venv/bin/pip install onnxruntime==1.32.0`" \
        in one_line(error)


def test_without_torch_a_torchscript_file_is_refused_with_the_cnn_techniques_line(tmp_path, monkeypatch):
    from vpr_technique_nodes.cnn import TORCH_MISSING

    path = script(tiny(), tmp_path / "m.pt")
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(path), input_size=list(SIZE))
    assert one_line(error) == f"model: {TORCH_MISSING}"


def test_a_cuda_device_without_cuda_is_refused(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(script(tiny(), tmp_path / "m.pt")), input_size=list(SIZE), device="cuda")
    assert "torch sees no CUDA device; use device:=cpu" in one_line(error)


# --- the sidecar ----------------------------------------------------------------------------------------------------
def test_the_sidecar_carries_the_preprocessing_and_a_parameter_overrides_it(tmp_path):
    path = script(tiny(), tmp_path / "net.torchscript")
    (tmp_path / "net.yaml").write_text("input_size: [24, 32]\nresize: crop\ncolour: bgr\nmean: [0.5, 0.5, 0.5]\n"
                                       "std: [0.25]\nbatch: 3\nnormalise: false\n")
    from_file = registry.create("model", model=str(path))
    assert from_file.settings == Settings(SIZE, "crop", (0.5, 0.5, 0.5), (0.25,), "bgr", False, 3)
    overridden = registry.create("model", model=str(path), input_size=[16, 16], resize="stretch", colour="rgb",
                                 mean=[0.4, 0.4, 0.4], std=[0.2, 0.2, 0.2], batch=2)
    assert overridden.settings == Settings((16, 16), "stretch", (0.4, 0.4, 0.4), (0.2, 0.2, 0.2), "rgb", False, 2)
    assert from_file.parameters() != overridden.parameters()  # the cache keys differ


@pytest.mark.parametrize("text, expected", [
    ("dims: 128\n", "has unknown key(s) dims; its keys: input_size, resize"),
    ("input_size: 224x224\n", "net.yaml: input_size must be two positive integers, the height and width (H, W), "
                              "got '224x224'"),
    ("input_size: [24, 32]\nresize: fit\n", "net.yaml: resize must be one of stretch, crop, got 'fit'"),
    ("input_size: [24, 32]\nstd: [0, 1, 1]\n", "net.yaml: std must be 1 or 3 number(s) > 0"),
    ("input_size: [24, 32]\nnormalise: maybe\n", "net.yaml: normalise must be true or false, got 'maybe'"),
    ("- 24\n- 32\n", "holds a list, not a mapping"),
    ("input_size: [24, 32\n", "does not read as YAML"),
])
def test_a_bad_sidecar_is_one_line_naming_it(tmp_path, text, expected):
    path = script(tiny(), tmp_path / "net.pt")
    (tmp_path / "net.yaml").write_text(text)
    with pytest.raises(TechniqueError) as error:
        registry.create("model", model=str(path))
    assert expected in one_line(error)


def test_a_changed_model_file_keys_another_cache_file(tmp_path):
    from vpr_technique_nodes.cache import cache_file, fit_cached

    path, refs = tmp_path / "m.pt", images(4)
    first = registry.create("model", model=str(script(tiny(seed=0), path)), input_size=list(SIZE))
    assert fit_cached(first, refs, tmp_path / "cache") is False and fit_cached(first, refs, tmp_path / "cache") is True
    second = registry.create("model", model=str(script(tiny(seed=1), path)), input_size=list(SIZE))  # same name
    assert second.sha256 != first.sha256 and cache_file(second, refs, tmp_path) != cache_file(first, refs, tmp_path)
    assert fit_cached(second, refs, tmp_path / "cache") is False
    assert not np.allclose(first.references, second.references)


# --- parameters of the node and of vpr-evaluate ----------------------------------------------------------------------
def test_the_node_declares_list_parameters_and_the_model_file_read_only():
    from vpr_msgs_py.parameters import check
    from vpr_technique_nodes.technique_interface import technique_parameters

    table = {p.name: p for p in technique_parameters("model")}
    assert table["input_size"].kind == "int_list" and table["mean"].kind == "float_list"
    assert table["model"].when == "start" and table["colour"].when == "configure"
    assert check(table["input_size"], [224, 224]) == [224, 224]
    assert check(table["mean"], [1, 0, 0]) == [1.0, 0.0, 0.0] and check(table["mean"], None) == []
    with pytest.raises(ValueError, match="input_size must be a list of integers"):
        check(table["input_size"], [224.5, 224])


def test_a_models_descriptors_feed_the_compact_path_of_every_dot_product_technique(tmp_path):
    from vpr_technique_nodes.technique import Query

    path = script(tiny(dims=16), tmp_path / "m.pt")
    maps = images(12, seed=1)
    full = registry.create("model", model=str(path), input_size=[24, 32])
    compact = registry.create("model", model=str(path), input_size=[24, 32], dims=4)
    assert full.dims == 0 and compact.dims == 4  # off by default: a network's descriptor as it is
    full.fit(maps), compact.fit(maps)
    assert full.references.shape == (12, 16) and compact.references.shape == (12, 4)
    assert compact.references.dtype == np.int8 and compact.projection.source_dims == 16
    ranking = compact.vote(Query(maps[3]), 3)
    assert len(ranking.ids) == 3 and ranking.ids[0] == 3  # a map image finds itself


def test_vpr_evaluate_param_takes_comma_separated_lists():
    from vpr_voter.evaluation.errors import EvaluationError
    from vpr_voter.evaluation.compute import parse_params

    params = parse_params(["model.model=m.onnx", "model.input_size=224,224", "model.mean=0.5,0.5,0.5",
                           "model.normalise=false", "model.batch=8"], ["model"])
    assert params == {"model": {"model": "m.onnx", "input_size": [224, 224], "mean": [0.5, 0.5, 0.5],
                                "normalise": False, "batch": 8}}
    with pytest.raises(EvaluationError, match="input_size takes a list of integers, e.g. 224,224"):
        parse_params(["model.input_size=224x224"], ["model"])


# --- the two paths of the "done when" ---------------------------------------------------------------------
@needs_onnx
def test_vpr_evaluate_runs_a_torchscript_file_and_its_onnx_export_to_the_same_decisions(tmp_path):
    from vpr_voter.evaluation.cli import main as evaluate_main

    model = tiny()
    decisions, accuracy = [], []
    for path in (script(model, tmp_path / "m.pt"), export(model, tmp_path / "m.onnx")):
        out = tmp_path / path.suffix[1:]
        assert evaluate_main([str(BAGS / "corridor"), "--techniques", "model", "--param", f"model.model={path}",
                              "--param", "model.input_size=24,32", "--rules", "plurality,borda", "--top-k", "1,5",
                              "--cache-dir", "none", "--out", str(out), "--quiet"]) == 0
        with open(out / "decisions.csv") as f:
            decisions.append([(r["frame"], r["k"], r["rule"], r["reference_id"]) for r in csv.DictReader(f)])
        report = json.loads((out / "report.json").read_text())
        accuracy.append({k: e["techniques"]["model"]["accuracy"] for k, e in report["by_k"].items()})
    assert len(decisions[0]) == 111 * 2 * 2 and all(winner != "" for *_, winner in decisions[0])
    assert decisions[0] == decisions[1] and accuracy[0] == accuracy[1]


@pytest.mark.ros
@needs_onnx
def test_a_technique_node_runs_an_onnx_model_and_publishes_ballots(in_domain, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Image
    from vpr_msgs.msg import Ballot

    from helpers.graph import Graph, Recorder
    from test_technique_node import image_msg, wait_for_technique

    refs = tmp_path / "refs"
    refs.mkdir()
    for i, picture in enumerate(images(5)):
        cv2.imwrite(str(refs / f"{i:03d}.png"), picture)
    path = export(tiny(), tmp_path / "mymodel.onnx")
    graph = Graph(in_domain, tmp_path)
    graph.technique("model", technique="model", model=str(path), input_size="[24,32]", mean="[0,0,0]", std="[1,1,1]",
                    reference=str(refs), top_k=3)  # integers for the lists of numbers: taken as numbers
    recorder = Recorder({"/vpr/ballots": Ballot, "/diagnostics": DiagnosticArray})
    try:
        publisher = recorder.node.create_publisher(Image, "/vpr/query/image", 10)
        wait_for_technique(recorder, publisher, "the model node to subscribe")
        publisher.publish(image_msg(7))
        recorder.wait_for(lambda: len(recorder.get("/vpr/ballots")) >= 1, 30, "a ballot of the model node")
        ballot = recorder.get("/vpr/ballots")[0]
        assert ballot.technique == "model" and len(ballot.ids) == 3 and ballot.reference_count == 5
        assert ballot.header.stamp.sec == 7
    finally:
        recorder.close()
        graph.stop_all()
    log = graph.log("model")
    assert f"{path} (ONNX, CPUExecutionProvider): 16-D descriptors" in log and "sha256 " in log
    assert "rgb inputs (stretch)" in log
    proc = graph.technique("no_size", technique="model", model=str(script(tiny(), tmp_path / "m.pt")),
                           reference=str(refs))
    assert proc.wait(60) != 0
    assert "needs input_size (H, W)" in graph.log("no_size")
