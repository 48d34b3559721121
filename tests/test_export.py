"""model.export.onnx_export + model.export.onnx_runtime: the ONNX graph on ONNX Runtime agrees with torch; ``export`` and
``predict --onnx`` on the command line; each bad input one line, exit 2, nothing written.

Never skipped: onnx and onnxruntime are in the ``test`` extra, and a missing one fails here.
Tolerances (docs/onnx.md): logits within 1e-3 of torch's (absolute, on logits of magnitude ~1-10), boxes
within 1e-2 px, the same detections, and >= 99.5 % of pixels with the same label in each channel (in practice
all of them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import onnxruntime  # noqa: F401  (a missing runtime must fail the test, not skip it)
from model import EfficientPPS
from model.export import checkpoint
from model.export.onnx_runtime import OnnxEfficientPPS
from model.synthetic import synthetic_scene
from monitorgen.cli import main
from monitorgen.io import write_image
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy

SIZE = 128
OTHER_SET = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                     (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")
"""The exported network's classes: not the default set's, so that the taxonomy has to travel in the ONNX file."""


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, Path]:
    """A small random network of another taxonomy (every detection fused, so the instance path runs) saved and
    exported by the CLI."""
    root = tmp_path_factory.mktemp("export")
    torch.manual_seed(0)
    net = EfficientPPS(taxonomy=OTHER_SET, pretrained=False, input_size=SIZE, instance_score_thresh=0.0, fpn_channels=32, head_channels=16,
                       mask_head_channels=32, box_representation_size=64)
    ck = root / "net.pt"
    checkpoint.save(ck, net)
    onnx_file = root / "net.onnx"
    r = CliRunner().invoke(main, ["export", "--checkpoint", str(ck), "--onnx", str(onnx_file)])
    assert r.exit_code == 0, r.output
    return ck, onnx_file


def _images() -> list[np.ndarray]:
    """Two RGB uint8 images: a synthetic scene at the network size, and one resized to it inside."""
    rng = np.random.default_rng(3)
    tensors = [synthetic_scene(rng, SIZE, SIZE, taxonomy=OTHER_SET)[0], synthetic_scene(rng, 160, 160, taxonomy=OTHER_SET)[0]]
    return [(t.permute(1, 2, 0) * 255).round().to(torch.uint8).numpy() for t in tensors]


def test_onnx_runtime_agrees_with_torch(exported):
    ck, onnx_file = exported
    torch.set_num_threads(1)
    net = checkpoint.load(ck, fold_batch_norm=True)
    ort_net = OnnxEfficientPPS(onnx_file, threads=1)
    assert ort_net.image_size == (SIZE, SIZE) and ort_net.config == net.config
    assert ort_net.taxonomy == net.taxonomy == OTHER_SET  # read back from the ONNX metadata
    assert int(graph_parts(ort_net)) == OTHER_SET.num_parts
    from model.data import image_tensor

    detections = 0
    for image in _images():
        x = image_tensor(image)
        with torch.inference_mode():
            batch, _, _ = net.preprocess([x])
            semantic, part, dets, _ = net._heads(batch)
            graph = ort_net.run_graph(ort_net._resize(x))
            for name, ref in (("semantic_logits", semantic), ("part_logits", part)):
                assert graph[name].shape == ref.shape
                assert torch.allclose(graph[name], ref, atol=1e-3, rtol=0), (name, float((graph[name] - ref).abs().max()))
            assert torch.equal(graph["labels"], dets[0]["labels"])
            assert torch.allclose(graph["boxes"], dets[0]["boxes"], atol=1e-2, rtol=0)
            assert torch.allclose(graph["scores"], dets[0]["scores"], atol=1e-4, rtol=0)
            assert torch.allclose(graph["masks"], dets[0]["masks"], atol=1e-3, rtol=0)
            detections += len(dets[0]["labels"])
            (a,), (b,) = net([x], fusion="M_P"), ort_net([x], fusion="M_P")
        for key in ("semantic", "instance", "part"):
            assert a[key].shape == b[key].shape == image.shape[:2]
            assert float((a[key] == b[key]).float().mean()) >= 0.995, key
    assert detections > 0  # the instance head and its fusion were compared, not just the dense heads


def test_predict_onnx_writes_the_labels_of_torch(exported, tmp_path):
    ck, onnx_file = exported
    paths = []
    for i, image in enumerate(_images()):
        paths.append(tmp_path / f"im{i}.png")
        write_image(paths[-1], image)
    for flag, value, out in (("--checkpoint", ck, tmp_path / "torch"), ("--onnx", onnx_file, tmp_path / "ort")):
        r = CliRunner().invoke(main, ["predict", flag, str(value), "--out", str(out), "--no-overlays", *map(str, paths)])
        assert r.exit_code == 0, r.output
    for i in range(len(paths)):
        a, b = LabelMap.read(tmp_path / "torch" / f"im{i}.png"), LabelMap.read(tmp_path / "ort" / f"im{i}.png")
        for key in ("semantic", "instance", "part"):
            assert float((getattr(a, key) == getattr(b, key)).mean()) >= 0.995, (i, key)


def _refused(args: list[str], written: Path, words: str) -> None:
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], r.output
    assert not written.exists()


def test_bad_export_inputs(exported, tmp_path):
    ck, _ = exported
    out = tmp_path / "x.onnx"
    _refused(["export", "--checkpoint", str(tmp_path / "missing.pt"), "--onnx", str(out)], out, "not found")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    _refused(["export", "--checkpoint", str(tmp_path / "junk.pt"), "--onnx", str(out)], out, "not an EfficientPPS")
    _refused(["export", "--checkpoint", str(ck), "--onnx", str(tmp_path / "x.txt")], tmp_path / "x.txt", ".onnx")
    _refused(["export", "--checkpoint", str(ck), "--onnx", str(out), "--image-size", "8", "128"], out, "32..4096")


def test_export_into_a_folder_that_cannot_be_written(exported, tmp_path):
    ck, _ = exported
    (tmp_path / "file").write_bytes(b"")  # a file where the folder should be, and a folder below a file
    for out in (tmp_path / "file" / "x.onnx", tmp_path / "file" / "sub" / "x.onnx"):
        _refused(["export", "--checkpoint", str(ck), "--onnx", str(out)], out, "cannot make the folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing written beside it either


def test_export_makes_a_missing_folder(exported, tmp_path):
    ck, _ = exported
    out = tmp_path / "new" / "sub" / "x.onnx"
    r = CliRunner().invoke(main, ["export", "--checkpoint", str(ck), "--onnx", str(out)])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 0 and sorted(p.name for p in out.parent.iterdir()) == ["x.onnx"]


def test_bad_predict_onnx_inputs(exported, tmp_path):
    ck, onnx_file = exported
    image = tmp_path / "im.png"
    write_image(image, _images()[0])
    out = tmp_path / "pred"
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    _refused(["predict", "--onnx", str(tmp_path / "junk.onnx"), "--out", str(out), str(image)], out, "not a readable ONNX")
    _refused(["predict", "--onnx", str(tmp_path / "none.onnx"), "--out", str(out), str(image)], out, "not found")
    _refused(["predict", "--onnx", str(onnx_file), "--checkpoint", str(ck), "--out", str(out), str(image)], out,
             "one of --checkpoint and --onnx")
    _refused(["predict", "--out", str(out), str(image)], out, "one of --checkpoint and --onnx")
    wide = tmp_path / "wide.png"
    write_image(wide, np.zeros((64, 128, 3), np.uint8))  # becomes 64 x 128 inside: not the graph's 128 x 128
    _refused(["predict", "--onnx", str(onnx_file), "--out", str(out), str(wide)], out, "--image-size 64 128")


def graph_parts(ort_net) -> int:
    """The part logits' channel count of the exported graph (its output shape)."""
    shape = [o.shape for o in ort_net.session.get_outputs() if o.name == "part_logits"][0]
    return shape[1]
