"""EfficientPPS size and CPU speed at 480 x 480 on 2 threads (``python -m benchmarks model``).

Figures: parameters per part; median inference ms per image for the full part-panoptic output (M_P fusion,
label maps at input size) against the backbone-alone forward measured in the same run, with channels_last
on and off, and with the frozen backbone BN folded into the convs; the fusion's share with every detection let through (the worst case); a training step (batch 2,
forward + backward + AdamW). Goals: <= 8 M parameters, >= 5 Hz (<= 200 ms) for the full output.
Weights are the default ones (ImageNet Lite0 backbone, untrained heads): speed does not depend on them,
except through how many detections reach the fusion, hence the worst-case row.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.bench_train import CONFIGS, _step_fn
from benchmarks.results import write_results
from benchmarks.timing import median_seconds, rounds
from model import EfficientPPS
from model.backbone import Backbone
from model.data import image_tensor
from model.export import checkpoint
from model.export.onnx_export import export_network
from model.export.onnx_runtime import OnnxEfficientPPS
from model.heads.semantic import classify
from model.train_config import load_config
from monitorgen.config import CaptureConfig
from monitorgen.io import read_image, read_json

SIZE = 480
THREADS = 2
D1 = Path(os.environ.get("BENCH_D1", "out/testsets/D1"))
"""Test set D1 (``monitorgen testsets``): the images of the torch-vs-ONNX agreement and speed rows."""
AGREEMENT_IMAGES = int(os.environ.get("BENCH_AGREEMENT_IMAGES", "50"))


def _params(module: torch.nn.Module) -> float:
    return sum(p.numel() for p in module.parameters()) / 1e6


def main() -> None:
    torch.set_num_threads(THREADS)
    torch.manual_seed(0)
    net = EfficientPPS().eval()
    print(f"config: backbone={net.config.backbone} fpn={net.config.fpn_channels} heads={net.config.head_channels} "
          f"input={SIZE}x{SIZE} threads={THREADS}")
    parts = [("backbone", net.backbone), ("fpn", net.fpn), ("semantic head", net.semantic_head),
             ("part head", net.part_head), ("instance head", net.instance_head)]
    for name, module in parts:
        print(f"params {name:14s} {_params(module):6.2f} M")
    total = _params(net)
    print(f"params {'total':14s} {total:6.2f} M   (goal <= 8 M: {'met' if total <= 8 else 'MISSED'})")

    image = [torch.rand(3, SIZE, SIZE, generator=torch.Generator().manual_seed(1))]
    with torch.inference_mode():
        # The machine is shared: every candidate is timed once per round, rounds repeat, and each figure is
        # the median over rounds (ratios are medians of per-round ratios), so drift in load hits all alike.
        nets, inputs = {}, {}
        for channels_last in (True, False):
            torch.manual_seed(0)
            nets[channels_last] = EfficientPPS(channels_last=channels_last).eval()
            inputs[channels_last] = nets[channels_last].preprocess(image)[0].tensors
        torch.manual_seed(0)
        folded = EfficientPPS(channels_last=True).eval().fold_backbone_batch_norm()
        fns = {("folded", True): lambda: folded(image, fusion="M_P")}
        for cl in (True, False):
            fns[("backbone", cl)] = lambda cl=cl: nets[cl].backbone(inputs[cl])
            fns[("full", cl)] = lambda cl=cl: nets[cl](image, fusion="M_P")
        times = rounds(fns, 9, warmup=2)
        rows = {}
        for cl in (True, False):
            backbone_ms, full_ms = np.median(times[("backbone", cl)]), np.median(times[("full", cl)])
            ratio = np.median(np.array(times[("full", cl)]) / np.array(times[("backbone", cl)]))
            rows[cl] = (backbone_ms, full_ms)
            print(f"channels_last={str(cl):5s} backbone alone {backbone_ms:6.1f} ms | full M_P output "
                  f"{full_ms:6.1f} ms = {1000 / full_ms:4.1f} Hz | full / backbone = {ratio:4.2f}")
        speedup = np.median(np.array(times[("full", False)]) / np.array(times[("full", True)]))
        print(f"channels_last speed-up of the full output: {speedup:.2f}x")
        folded_ms = np.median(times[("folded", True)])
        gain = np.median(np.array(times[("full", True)]) / np.array(times[("folded", True)]))
        print(f"backbone BN folded into its convs (what `monitorgen predict` runs): full M_P output {folded_ms:6.1f} ms "
              f"= {1000 / folded_ms:4.1f} Hz ({gain:.2f}x faster than unfolded)")
        batch = nets[True].preprocess(image)[0]
        for fusion in ("M_B", "M_C", "M_T"):
            ms = 1000 * median_seconds(lambda: net(image, fusion=fusion), repeats=5, warmup=1)
            print(f"full {fusion} output {ms:6.1f} ms (M_P {rows[True][1]:.1f} ms)")
        worst = EfficientPPS(instance_score_thresh=0.0).eval()
        worst.load_state_dict(net.state_dict())
        n = len(worst(image)[0]["instance_index"])
        ms = 1000 * median_seconds(lambda: worst(image, fusion="M_P"), repeats=5, warmup=1)
        print(f"worst case, all detections fused ({n} instances kept of {worst.config.box_detections_per_img} "
              f"max): {ms:6.1f} ms = {1000 / ms:4.1f} Hz")
        b0 = Backbone("efficientnet_b0", pretrained=False).eval().to(memory_format=torch.channels_last)
        x = batch.tensors.contiguous(memory_format=torch.channels_last)
        pair = rounds({"b0": lambda: b0(x), "lite0": lambda: nets[True].backbone(x)}, 9, warmup=2)
        ratio = np.median(np.array(pair["b0"]) / np.array(pair["lite0"]))
        print(f"backbone choice (channels_last): efficientnet_b0 {np.median(pair['b0']):.1f} ms vs "
              f"efficientnet_lite0 {np.median(pair['lite0']):.1f} ms (b0 / lite0 = {ratio:.2f})")

    results = {"params_millions": total, "infer_ms_480_torch_unfolded": float(rows[True][1]),
               "infer_ms_480_torch_folded_synthetic": float(folded_ms)}
    train = _run_child("train_child")
    print(f"training step, {train['config']} (forward + backward + optimiser, fresh process): "
          f"{train['step_ms']:.0f} ms = {train['images_per_s']:.2f} images/s; peak RSS {train['peak_rss_mb']:.0f} MB")
    results.update(train_images_per_s=train["images_per_s"], train_step_ms=train["step_ms"],
                   train_peak_rss_mb=train["peak_rss_mb"], train_config=train["config"])
    results.update(onnx_rows())
    results["profile_ms_480"] = profile_rows()
    results["load_average_1min"] = os.getloadavg()[0]
    write_results("model", results)


def _run_child(name: str) -> dict:
    """Run ``name()`` of this module in a fresh process (its own peak memory); its last stdout line is JSON."""
    code = f"import benchmarks.bench_model as b; b.{name}()"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{name}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def train_child() -> None:
    """Training throughput: median of 3 steps (after 1) of the training room's benchmark step
    (``benchmarks.bench_train._step_fn``) of the shipped default config (configs/default.toml: the engine's
    optimiser, that config's input size and batch).

    The step is forward (all seven losses) + backward + AdamW, as ``model.engine.loop`` does per step; the peak
    resident set is this process's (network, optimiser state, activations of one batch).
    """
    torch.set_num_threads(THREADS)
    torch.manual_seed(0)
    config = load_config(CONFIGS / "default.toml")
    seconds = median_seconds(_step_fn(config, torch.device("cpu")), repeats=3, warmup=1)
    print(json.dumps({"step_ms": 1000 * seconds, "images_per_s": config.batch_size / seconds,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "config": f"configs/default.toml ({config.model.input_size} px, batch {config.batch_size}, "
                                "benchmarks.bench_train's step)"}))


def profile_rows(repeats: int = 7) -> dict:
    """Where the time of one full M_P output goes (torch, BN folded, 2 threads; medians over ``repeats`` of each
    stage, timed one after the other on one D1 image or capture frame), with every detection fused (the worst
    case: untrained heads give the 20 detections ``box_detections_per_img`` allows)."""
    torch.set_num_threads(THREADS)
    torch.manual_seed(0)
    net = EfficientPPS(instance_score_thresh=0.0).eval().fold_backbone_batch_norm()
    x = [image_tensor(bench_images(1)[0][0])]
    stages: dict = {}

    def timed(name, fn):
        t = time.perf_counter()
        out = fn()
        stages.setdefault(name, []).append(1000 * (time.perf_counter() - t))
        return out

    with torch.inference_mode():
        for _ in range(repeats + 1):
            batch, _, sizes = timed("preprocess", lambda: net.preprocess(x))
            features = timed("backbone", lambda: net.backbone(batch.tensors))
            pyramid = timed("fpn", lambda: net.fpn(features))
            if net.config.part_head_shares_trunk:  # one trunk, two classifiers: timed as one stage
                semantic, part = timed("semantic + part heads", lambda: _dense_heads(net, pyramid))
            else:
                semantic = timed("semantic head", lambda: net.semantic_head(pyramid))
                part = timed("part head", lambda: net.part_head(pyramid))
            proposals, _ = timed("rpn", lambda: net.instance_head.rpn(batch, pyramid))
            detections, _ = timed("roi heads (box + mask)", lambda: net.instance_head.roi_heads(pyramid, proposals, batch.image_sizes))
            timed("fusion M_P + mapping back", lambda: net.postprocess(semantic, part, detections, batch.image_sizes, sizes, "M_P"))
    medians = {k: float(np.median(v[1:])) for k, v in stages.items()}
    total = sum(medians.values())
    print(f"profile of one full M_P output (torch, {THREADS} threads, all {len(detections[0]['boxes'])} detections fused):")
    for k, v in medians.items():
        print(f"  {k:28s} {v:6.1f} ms  {100 * v / total:4.0f} %")
    return medians


def _dense_heads(net, pyramid):
    features, size = net.semantic_head.features(pyramid)
    return classify(net.semantic_head.classifier, features, size), net.part_head(features, size)


def bench_images(limit: int = AGREEMENT_IMAGES) -> tuple[list[np.ndarray], str]:
    """D1's images when the test sets exist, else the textured frames of a fresh 480 x 480 capture (seed 21)."""
    if (D1 / "dataset.json").is_file():
        meta = read_json(D1 / "dataset.json")
        files = [D1 / im["file"] for im in meta["images"]][:limit]
        return [read_image(f) for f in files], f"{len(files)} images of {D1}"
    # Not at the top: train_child's fresh process measures the training's peak memory, which MuJoCo and its
    # GL libraries would raise by about 50 MB.
    from monitorgen.capture import run_capture

    with tempfile.TemporaryDirectory() as tmp:
        cap = Path(tmp) / "cap"
        poses = max(1, (limit + 1) // 2)
        run_capture(CaptureConfig(out=cap, poses=poses, textures=2, size=SIZE, seed=21, progress=False))
        files = [cap / t for pose in read_json(cap / "manifest.json")["poses"] for t in pose["textured"]][:limit]
        return [read_image(f) for f in files], f"{len(files)} textured frames of a capture (seed 21; no D1)"


def onnx_rows(checkpoint_path: Path | None = None) -> dict:
    """torch (BN folded, what ``predict`` runs) against ONNX Runtime (``predict --onnx``), full M_P output.

    Same weights (the default network, or ``checkpoint_path``), same images; per image the two are timed
    alternately (median over images of each image's time), so load drift hits both alike. Label agreement:
    share of pixels with equal semantic, instance and part ids over all the images; logits: the largest
    absolute difference of the graph's semantic/part logits from torch's.
    """
    torch.set_num_threads(THREADS)
    if checkpoint_path is None:
        torch.manual_seed(0)
        net = EfficientPPS().eval().fold_backbone_batch_norm()
        weights = "default network (ImageNet Lite0 backbone, untrained heads; no trained checkpoint)"
    else:
        net = checkpoint.load(checkpoint_path, fold_batch_norm=True)
        weights = str(checkpoint_path)
    images, source = bench_images()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = export_network(net, Path(tmp) / "net.onnx")
        export_s = time.perf_counter() - t0
        ort_net = OnnxEfficientPPS(path, threads=THREADS)
        equal = {"semantic": 0, "instance": 0, "part": 0}
        pixels, logit_diff, t_torch, t_onnx, t_graph = 0, 0.0, [], [], []
        cpu = {True: [], False: []}  # CPU seconds per output (all threads): less moved by other processes
        with torch.inference_mode():
            x0 = [image_tensor(images[0])]
            net(x0), ort_net(x0)  # warm-up
            for k, image in enumerate(images):
                x = [image_tensor(image)]
                order = ((net, t_torch), (ort_net, t_onnx)) if k % 2 == 0 else ((ort_net, t_onnx), (net, t_torch))
                outs = {}
                for model, times in order:
                    t, c = time.perf_counter(), time.process_time()
                    outs[model is net] = model(x, fusion="M_P")[0]
                    times.append(time.perf_counter() - t)
                    cpu[model is net].append(time.process_time() - c)
                a, b = outs[True], outs[False]
                for key in equal:
                    equal[key] += int((a[key] == b[key]).sum())
                pixels += a["semantic"].numel()
                t = time.perf_counter()
                graph = ort_net.run_graph(ort_net._resize(x[0]))
                t_graph.append(time.perf_counter() - t)
                batch = net.preprocess(x)[0]
                sem, part, _, _ = net._heads(batch)
                logit_diff = max(logit_diff, float((graph["semantic_logits"] - sem).abs().max()),
                                 float((graph["part_logits"] - part).abs().max()))
    torch_ms, onnx_ms, graph_ms = (1000 * float(np.median(t)) for t in (t_torch, t_onnx, t_graph))
    agreement = {k: v / pixels for k, v in equal.items()}
    speedup = float(np.median(np.array(t_torch) / np.array(t_onnx)))
    cpu_torch, cpu_onnx = (1000 * float(np.median(cpu[k])) for k in (True, False))
    print(f"torch vs ONNX Runtime, full M_P output at {SIZE}x{SIZE}, {THREADS} threads, {weights}, on {source}:")
    print(f"  torch (BN folded) {torch_ms:6.1f} ms = {1000 / torch_ms:5.1f} Hz | ONNX Runtime {onnx_ms:6.1f} ms = "
          f"{1000 / onnx_ms:5.1f} Hz (graph {graph_ms:.1f} ms + fusion/mapping back) | speed-up x{speedup:.2f} "
          f"(goal >= 15 Hz)")
    print(f"  CPU time per output (both threads): torch {cpu_torch:.1f} ms, ONNX Runtime {cpu_onnx:.1f} ms "
          f"(x{cpu_torch / cpu_onnx:.2f}); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"  label agreement: semantic {100 * agreement['semantic']:.3f} %, instance {100 * agreement['instance']:.3f} %, "
          f"part {100 * agreement['part']:.3f} % (goal >= 99.5 %); max |logit difference| {logit_diff:.2e}; "
          f"export {export_s:.1f} s")
    return {"infer_hz_480_torch": 1000 / torch_ms, "infer_hz_480_onnx": 1000 / onnx_ms,
            "infer_ms_480_torch": torch_ms, "infer_ms_480_onnx": onnx_ms, "onnx_graph_ms_480": graph_ms,
            "onnx_speedup": speedup, "infer_cpu_ms_480_torch": cpu_torch, "infer_cpu_ms_480_onnx": cpu_onnx, "onnx_label_agreement": agreement, "onnx_max_logit_difference": logit_diff,
            "infer_images": source, "infer_weights": weights}


if __name__ == "__main__":
    main()
