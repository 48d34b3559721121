"""EfficientPPS against its peers at 480 x 480, in the same process and the same rounds (``python -m benchmarks peers``).

Rows, each the median over rounds of one forward on one 480 x 480 image (a D1 test image when the test sets
exist, else a fixed random one), 2 threads, after 2 warm-up rounds; every round times every candidate once,
one after the other, so load drift hits all alike, and each ratio is the median of the per-round ratios:

* ``efficientpps``: the default network (BN folded, as ``monitorgen predict`` runs it), the full part-panoptic
  output: semantic, instance, part label maps with M_P fusion, mapped back to the input size;
* ``efficientpps_all_fused``: the same with every detection let through the fusion (``instance_score_thresh=0``):
  the worst case of the fusion, as untrained heads' scores stay under the default threshold;
* ``backbone``: the same network's EfficientNet-Lite0 alone on the preprocessed batch;
* ``yolo11n_seg``: ultralytics' YOLO11n-seg built from its yaml (80 classes, no weights, nothing downloaded),
  forward only (boxes, mask coefficients and prototypes; no NMS, no mask assembly): instance masks only;
* ``maskrcnn_r50_fpn``: torchvision's Mask R-CNN R50-FPN (``weights=None, weights_backbone=None``) with its
  transform set to 480 (min and max size), the whole ``forward`` (untrained: up to 100 detections reach the mask
  head); fewer rounds, it takes seconds.

The peers need the ``bench`` extra (``make bench`` installs it; see pyproject.toml); without it their rows are
absent and the line says how to install them. Goals: efficientpps / yolo11n_seg <= 1.0 and
efficientpps / backbone <= 1.5.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from benchmarks.results import write_results
from benchmarks.timing import rounds

SIZE = 480
THREADS = int(os.environ.get("BENCH_PEERS_THREADS", "2"))
ROUNDS = int(os.environ.get("BENCH_PEERS_ROUNDS", "9"))
MASKRCNN_ROUNDS = int(os.environ.get("BENCH_PEERS_MASKRCNN_ROUNDS", "3"))
D1 = Path(os.environ.get("BENCH_D1", "out/testsets/D1"))
INSTALL = "install the peers with: .venv/bin/python -m pip install -e '.[bench]' && .venv/bin/python -m pip install --no-deps ultralytics==8.4.190"


def bench_image() -> tuple[torch.Tensor, str]:
    """One 480 x 480 float image: D1's first image when the test sets exist, else a seeded random one."""
    from model.data import image_tensor
    from monitorgen.io import read_image, read_json

    if (D1 / "dataset.json").is_file():
        first = read_json(D1 / "dataset.json")["images"][0]["file"]
        image = image_tensor(read_image(D1 / first))
        if tuple(image.shape[-2:]) == (SIZE, SIZE):
            return image, f"{D1 / first}"
    return torch.rand(3, SIZE, SIZE, generator=torch.Generator().manual_seed(1)), "a random image (seed 1; no D1)"


def yolo11n_seg():
    """YOLO11n-seg from its yaml, or None when ultralytics is not installed."""
    os.environ.setdefault("YOLO_OFFLINE", "1")  # no update checks, no downloads
    try:
        from ultralytics.nn.tasks import SegmentationModel
    except ImportError:
        return None
    return SegmentationModel("yolo11n-seg.yaml", nc=80, verbose=False).eval()


def maskrcnn():
    from torchvision.models.detection import maskrcnn_resnet50_fpn

    return maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, min_size=SIZE, max_size=SIZE).eval()


def ratio(times: dict, a: str, b: str) -> float | None:
    if a not in times or b not in times:
        return None
    n = min(len(times[a]), len(times[b]))
    return float(np.median(np.array(times[a][:n]) / np.array(times[b][:n])))


def main() -> None:
    from model import EfficientPPS

    torch.set_num_threads(THREADS)
    image, source = bench_image()
    torch.manual_seed(0)
    net = EfficientPPS().eval().fold_backbone_batch_norm()
    torch.manual_seed(0)
    worst = EfficientPPS(instance_score_thresh=0.0).eval().fold_backbone_batch_norm()
    worst.load_state_dict(net.state_dict())
    c = net.config
    print(f"EfficientPPS default: backbone={c.backbone} fpn={c.fpn_channels} heads={c.head_channels} input={SIZE}x{SIZE} "
          f"threads={THREADS}; image {source}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    yolo = yolo11n_seg()
    with torch.inference_mode():
        x = [image]
        batch = net.preprocess(x)[0].tensors
        y = image[None].contiguous()
        fns = {"efficientpps": lambda: net(x, fusion="M_P"), "efficientpps_all_fused": lambda: worst(x, fusion="M_P"),
               "backbone": lambda: net.backbone(batch)}
        if yolo is not None:
            fns["yolo11n_seg"] = lambda: yolo(y)
        times = rounds(fns, ROUNDS)
        if yolo is not None:
            rcnn = maskrcnn()
            slow = rounds({"maskrcnn_r50_fpn": lambda: rcnn(x)}, MASKRCNN_ROUNDS, warmup=1)
            times["maskrcnn_r50_fpn"] = slow["maskrcnn_r50_fpn"]
        detections = len(net(x)[0]["boxes"])
        fused = len(worst(x)[0]["instance_index"])
    ms = {k: float(np.median(v)) for k, v in times.items()}
    for k, v in ms.items():
        print(f"  {k:24s} {v:8.1f} ms = {1000 / v:6.2f} Hz")
    if yolo is None:
        print(f"  (no ultralytics: {INSTALL})")
    results = {
        "peers_ms_480": ms,
        **{f"{k}_ms_480": v for k, v in ms.items()},
        "full_vs_yolo11n_seg": ratio(times, "efficientpps", "yolo11n_seg"),
        "full_vs_backbone": ratio(times, "efficientpps", "backbone"),
        "full_all_fused_vs_yolo11n_seg": ratio(times, "efficientpps_all_fused", "yolo11n_seg"),
        "full_all_fused_vs_backbone": ratio(times, "efficientpps_all_fused", "backbone"),
        "maskrcnn_vs_full": (ms["maskrcnn_r50_fpn"] / ms["efficientpps"]) if "maskrcnn_r50_fpn" in ms else None,
        "detections": detections, "all_fused_instances": fused, "image": source, "threads": THREADS,
        "rounds": ROUNDS, "load_average_1min": os.getloadavg()[0],
        "yolo_params_millions": None if yolo is None else sum(p.numel() for p in yolo.parameters()) / 1e6,
        "efficientpps_params_millions": sum(p.numel() for p in net.parameters()) / 1e6,
    }
    for key in ("full_vs_yolo11n_seg", "full_vs_backbone", "full_all_fused_vs_yolo11n_seg", "full_all_fused_vs_backbone"):
        v = results[key]
        print(f"  {key:30s} {'-' if v is None else f'{v:.2f}'}")
    print(f"  ({detections} detections at default thresholds; {fused} instances fused in the all-fused case)")
    write_results("peers", results)


if __name__ == "__main__":
    main()
