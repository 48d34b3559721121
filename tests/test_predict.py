"""Predictions to files and the `monitorgen predict` command on a saved tiny checkpoint."""

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from model import EfficientPPS
from model.data import image_tensor
from model.export import checkpoint
from model.export.predict import PredictConfig, predict_images
from model.synthetic import synthetic_scene
from monitorgen.cli import main
from monitorgen.io import read_image, write_image
from monitorgen.labels import LabelMap

TINY = dict(pretrained=False, fpn_channels=16, head_channels=16, input_size=64, mask_head_channels=16,
            box_representation_size=32, instance_score_thresh=0.0, box_score_thresh=0.0)


pytestmark = pytest.mark.usefixtures("torch_one_thread")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    torch.manual_seed(0)
    net = EfficientPPS(**TINY).eval()
    checkpoint.save(root / "tiny.pt", net)
    rng = np.random.default_rng(0)
    paths = []
    for i, (h, w) in enumerate(((72, 96), (64, 64))):
        image = (synthetic_scene(rng, h, w)[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        write_image(root / f"img{i}.png", image)
        paths.append(root / f"img{i}.png")
    return root, net, paths


def test_label_pngs_hold_exactly_the_networks_output(files, tmp_path):
    root, net, paths = files
    written = predict_images(PredictConfig(root / "tiny.pt", tuple(paths), tmp_path, "M_T"), progress=False)
    assert [p.name for p in written] == ["img0.png", "img1.png"]
    for path, image_path in zip(written, paths):
        label_map = LabelMap.read(path)
        with torch.inference_mode():
            (out,) = net([image_tensor(read_image(image_path))], fusion="M_T")
        for key in ("semantic", "instance", "part"):
            assert np.array_equal(getattr(label_map, key), out[key].numpy().astype(np.uint8)), key
        overlay = read_image(tmp_path / f"{image_path.stem}_overlay.png")
        assert overlay.ndim == 3 and overlay.shape[1] > overlay.shape[0]  # four tiles side by side


def test_cli_writes_labels_and_overlays(files, tmp_path):
    root, _, paths = files
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["predict", "--checkpoint", str(root / "tiny.pt"), "--fusion", "M_P",
                                       *map(str, paths), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["img0.png", "img0_overlay.png", "img1.png", "img1_overlay.png"]
    assert LabelMap.read(out / "img0.png").shape == (72, 96)


@pytest.mark.parametrize(
    "case, message",
    [("missing_checkpoint", "checkpoint not found"), ("unreadable_image", "not a readable image"),
     ("missing_image", "file not found"), ("unknown_fusion", "unknown fusion")],
)
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(files, tmp_path, case, message):
    root, _, paths = files
    ckpt, images, fusion = root / "tiny.pt", [str(p) for p in paths], "M_P"
    if case == "missing_checkpoint":
        ckpt = tmp_path / "nope.pt"
    elif case == "unreadable_image":
        bad = tmp_path / "bad.png"
        bad.write_bytes(b"not an image")
        images.append(str(bad))
    elif case == "missing_image":
        images.append(str(tmp_path / "gone.png"))
    else:
        fusion = "M_X"
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["predict", "--checkpoint", str(ckpt), "--fusion", fusion, *images, "--out", str(out)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:") and message in lines[0], result.output
    assert not out.exists()


def test_output_names_take_the_parent_folder_when_file_names_collide(tmp_path):
    from model.export.predict import output_names
    from monitorgen.errors import MonitorgenError

    assert output_names((tmp_path / "a/x.png", tmp_path / "b/y.png")) == ["x", "y"]
    assert output_names((tmp_path / "pose_1/t.png", tmp_path / "pose_2/t.png")) == ["pose_1_t", "pose_2_t"]
    with pytest.raises(MonitorgenError, match="same output name"):
        output_names((tmp_path / "p/t.png", tmp_path / "p/t.jpg"))
