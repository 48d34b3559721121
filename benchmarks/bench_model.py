"""EfficientPPS size and CPU speed at 480 x 480 on 2 threads (``python -m benchmarks model``).

Figures: parameters per part; median inference ms per image for the full part-panoptic output (M_P fusion,
label maps at input size) against the backbone-alone forward measured in the same run, with channels_last
on and off, and with the frozen backbone BN folded into the convs; the fusion's share with every detection let through (the worst case); a training step (batch 2,
forward + backward + AdamW). Goals (issue 4): <= 8 M parameters, >= 5 Hz (<= 200 ms) for the full output.
Weights are the default ones (ImageNet Lite0 backbone, untrained heads): speed does not depend on them,
except through how many detections reach the fusion, hence the worst-case row.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from benchmarks.timing import median_seconds

SIZE = 480
THREADS = 2


def _params(module: torch.nn.Module) -> float:
    return sum(p.numel() for p in module.parameters()) / 1e6


def _rounds(fns: dict, rounds: int, warmup: int) -> dict:
    """Milliseconds of each function per round, the functions interleaved within every round."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict = {key: [] for key in fns}
    for _ in range(rounds):
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[key].append(1000 * (time.perf_counter() - t0))
    return times


def main() -> None:
    from model import EfficientPPS
    from model.backbone import Backbone
    from model.synthetic import synthetic_scene
    from model.targets import targets_from_label_map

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
        times = _rounds(fns, rounds=9, warmup=2)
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
        pair = _rounds({"b0": lambda: b0(x), "lite0": lambda: nets[True].backbone(x)}, rounds=9, warmup=2)
        ratio = np.median(np.array(pair["b0"]) / np.array(pair["lite0"]))
        print(f"backbone choice (channels_last): efficientnet_b0 {np.median(pair['b0']):.1f} ms vs "
              f"efficientnet_lite0 {np.median(pair['lite0']):.1f} ms (b0 / lite0 = {ratio:.2f})")

    rng = np.random.default_rng(0)
    scenes = [synthetic_scene(rng, SIZE, SIZE) for _ in range(2)]
    images = [s[0] for s in scenes]
    targets = [targets_from_label_map(s[1]) for s in scenes]
    train_net = EfficientPPS().train()
    optimiser = torch.optim.AdamW([p for p in train_net.parameters() if p.requires_grad], lr=1e-4)

    def step() -> None:
        loss = sum(train_net(images, targets).values())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    train_ms = 1000 * median_seconds(step, repeats=3, warmup=1)
    print(f"training step, batch 2 at {SIZE}x{SIZE}: {train_ms:.0f} ms ({train_ms / 2:.0f} ms per image; "
          f"{train_ms / 2 / rows[True][1]:.1f}x an inference)")


if __name__ == "__main__":
    main()
