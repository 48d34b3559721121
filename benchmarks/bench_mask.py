"""Mask pipeline speed: ms per pose at 480 x 480 on one core, k-means vs the histogram quantiser, and the
cost per textured frame; baseline in the same run: one 3 x 3 closing + findContours on the same frame.

"One core": ``cv2.setNumThreads(1)`` and, where the OS allows, the process pinned to one CPU for the
timings (so no library can borrow a second core); the affinity is restored afterwards. Every pose of a
fresh 2-pose capture is timed (median of 7 runs each, after a warm-up) and the median over poses printed,
with the slowest pose beside it.

Every monitorgen import sits inside the function that needs it: ``--code-root DIR`` times the monitorgen
package found in DIR (an older commit's), which must come first on ``sys.path`` before anything imports it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from benchmarks.timing import median_seconds


@contextmanager
def _one_core():
    """Pin the process to one of its CPUs for the block (no-op where affinity is not supported)."""
    get = getattr(os, "sched_getaffinity", None)
    if get is None:
        yield "unpinned"
        return
    before = get(0)
    try:
        os.sched_setaffinity(0, {max(before)})
        yield f"pinned to CPU {max(before)}"
    finally:
        os.sched_setaffinity(0, before)


def main() -> None:
    cv2.setNumThreads(1)
    from monitorgen.io import read_image, read_json
    from monitorgen.mask import steps
    from monitorgen.mask.config import MaskConfig
    from monitorgen.mask.pipeline import Camera, PlacedObject, mask_pose

    with tempfile.TemporaryDirectory() as tmp:
        from monitorgen.capture import run_capture
        from monitorgen.config import CaptureConfig

        out = Path(tmp) / "cap"
        run_capture(CaptureConfig(out=out, poses=2, textures=4, size=480, seed=0, progress=False))
        poses = []
        for pose in read_json(out / "manifest.json")["poses"]:
            poses.append((read_image(out / pose["blue"]), read_image(out / pose["black"]),
                          [PlacedObject.from_manifest(o) for o in pose["objects"]],
                          Camera.from_manifest(pose["camera"]), len(pose["textured"])))
    blue = poses[0][0]
    n_frames = poses[0][4]

    def baseline():
        m = cv2.morphologyEx(blue, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        cv2.findContours((m[..., 2] < 128).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)

    half = cv2.resize(blue, (240, 240), interpolation=cv2.INTER_AREA)
    with _one_core() as where:
        print(f"one core: cv2.setNumThreads(1), {where}; {len(poses)} poses, load average "
              f"{os.getloadavg()[0]:.1f}")
        base = median_seconds(baseline, repeats=21)
        print(f"baseline (closing + findContours, 480x480): {base * 1e3:.2f} ms")
        for q in ("histogram", "kmeans"):
            cfg = MaskConfig(quantiser=q)
            per_pose = [median_seconds(lambda p=p: mask_pose(p[0], p[1], p[2], p[3], cfg, np.random.default_rng(0)),
                                       repeats=7) for p in poses]
            t = float(np.median(per_pose))
            print(f"pipeline, {q:9s} quantiser: {t * 1e3:6.1f} ms/pose (median over poses; slowest "
                  f"{max(per_pose) * 1e3:.1f}), {t * 1e3 / n_frames:5.1f} ms per textured frame "
                  f"({n_frames}/pose), {t / base:5.1f}x baseline")
            tq = median_seconds(lambda: steps.quantise_colours(blue, 8, np.random.default_rng(0), q), repeats=7)
            tq2 = median_seconds(lambda: steps.quantise_colours(half, 8, np.random.default_rng(0), q), repeats=7)
            print(f"  quantiser alone: {tq * 1e3:.1f} ms at 480 x 480, {tq2 * 1e3:.1f} ms at 240 x 240 "
                  f"(what the pipeline runs, screen_scale 2)")
    a = steps.quantise_colours(blue, 8, np.random.default_rng(0), "kmeans")
    b = steps.quantise_colours(blue, 8, np.random.default_rng(0), "histogram")
    print(f"histogram vs k-means cluster-label agreement: {steps.label_agreement(a, b):.4f}")


def time_captures(captures: list[Path], repeats: int = 5, floor: bool = False):
    """Median over every pose of the ``captures`` of the median of ``repeats`` timed runs of ``mask_pose``
    (after one warm-up), on one core; returns (median, slowest pose) in seconds. Poses get the per-pose
    generator ``monitorgen mask`` gives them (run seed 0).

    With ``floor``, also the pose's I/O floor, timed the same way between its mask runs: reading and decoding
    the frames ``mask_pose`` consumes (blue and black, ``monitorgen.io.read_image``), and returns (median,
    slowest, median floor, median over poses of mask / floor)."""
    cv2.setNumThreads(1)
    from monitorgen.io import read_image, read_json
    from monitorgen.mask.config import MaskConfig
    from monitorgen.mask.pipeline import Camera, PlacedObject, mask_pose

    cfg = MaskConfig()
    per_pose, floors = [], []
    with _one_core():
        for cap in captures:
            for i, pose in enumerate(read_json(Path(cap) / "manifest.json")["poses"]):
                blue, black = read_image(Path(cap) / pose["blue"]), read_image(Path(cap) / pose["black"])
                placed = [PlacedObject.from_manifest(o) for o in pose["objects"]]
                camera = Camera.from_manifest(pose["camera"])

                def run(i=i):
                    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(i,)))
                    mask_pose(blue, black, placed, camera, cfg, rng)

                def read(pose=pose, cap=cap):
                    read_image(Path(cap) / pose["blue"]), read_image(Path(cap) / pose["black"])

                per_pose.append(median_seconds(run, repeats=repeats))
                if floor:
                    floors.append(median_seconds(read, repeats=repeats))
    if floor:
        ratios = [m / f for m, f in zip(per_pose, floors)]
        return float(np.median(per_pose)), float(max(per_pose)), float(np.median(floors)), float(np.median(ratios))
    return float(np.median(per_pose)), float(max(per_pose))


def opacity_sweep(root: Path, size: int = 480, seeds=(0,), poses: int = 6) -> list[dict]:
    """Where detection breaks down: captures of clear sheets (``--objects-set film_NNN``, one material
    opacity each, 0.5 down to 0.03), labelled and scored against the simulator. Per opacity: the opacity
    the pair measures (median of the matte over the ground truth's object pixels), medical_bag IoU and
    instances found / visible, summed over ``seeds``. Captures and datasets go under ``root``."""
    from monitorgen.capture import run_capture
    from monitorgen.config import CaptureConfig, SceneConfig
    from monitorgen.dataset import DatasetConfig, build_dataset
    from monitorgen.errors import MonitorgenError
    from monitorgen.io import read_image, read_json
    from monitorgen.labels import MEDICAL_BAG, LabelMap
    from monitorgen.quality import run_quality
    from monitorgen.scene.objectset import OBJECTS_DIR, load_object_set

    rows = []
    # The sweep's object sets scenes/objects/film_050.toml ... film_001.toml, most opaque first.
    for name in sorted((p.stem for p in OBJECTS_DIR.glob("film_*.toml")), key=lambda n: -int(n[5:])):
        a = load_object_set(name).train_pool()[0].geoms[0].look.rgba[3]
        measured, inter, union, found, visible = [], 0, 0, 0, 0
        for seed in seeds:
            cap, ds = root / f"{name}_s{seed}_{size}", root / f"ds_{name}_s{seed}_{size}"
            if not (cap / "manifest.json").is_file():
                run_capture(CaptureConfig(out=cap, poses=poses, textures=1, size=size, seed=seed, progress=False,
                                          scene=SceneConfig(objects_set=name)))
            manifest = read_json(cap / "manifest.json")
            try:
                build_dataset(DatasetConfig(capture=cap, out=ds), progress=False)
                q = run_quality(ds)
                labelled = {im["pose"]: im for im in read_json(ds / "dataset.json")["images"]}
            except MonitorgenError:  # nothing found at all
                q, labelled = None, {}
            for pose in manifest["poses"]:
                gt = LabelMap.read(cap / pose["ground_truth"])
                obj = gt.semantic == MEDICAL_BAG
                n_gt = len(set(gt.instance[obj].tolist()))
                if pose["id"] in labelled:
                    matte = cv2.imread(str(ds / labelled[pose["id"]]["matte"]), cv2.IMREAD_UNCHANGED) / 65535.0
                    pred = LabelMap.read(ds / labelled[pose["id"]]["label"])
                    inter += int((obj & (pred.semantic == MEDICAL_BAG)).sum())
                    union += int((obj | (pred.semantic == MEDICAL_BAG)).sum())
                    if matte[obj].size:
                        measured.append(float(np.median(matte[obj][matte[obj] > 0]) if (matte[obj] > 0).any() else 0.0))
                else:
                    union += int(obj.sum())
                visible += n_gt
            if q is not None:
                found += q.instances["found"]
        rows.append({"material_alpha": a, "measured_alpha": float(np.median(measured)) if measured else None,
                     "iou": inter / union if union else None, "found": found, "visible": visible})
        r = rows[-1]
        print(f"{size} px, material opacity {a:.2f}: measured {r['measured_alpha'] or 0:.3f}, IoU "
              f"{r['iou'] or 0:.4f}, found {found}/{visible}", flush=True)
    return rows


if __name__ == "__main__":
    # python -m benchmarks.bench_mask CAPTURE... [--code-root DIR]: ms per pose over whole captures; with
    # --code-root, the monitorgen package found in DIR is timed instead (e.g. an older commit's, from
    # `git archive <commit> monitorgen | tar -x -C DIR`), so two versions can be timed in one session.
    args = sys.argv[1:]
    if args and args[0] == "--opacity-sweep":  # --opacity-sweep ROOT SIZE SEED...
        cv2.setNumThreads(1)
        opacity_sweep(Path(args[1]), int(args[2]), tuple(int(x) for x in args[3:]) or (0,))
        sys.exit(0)
    if "--code-root" in args:
        k = args.index("--code-root")
        sys.path.insert(0, str(Path(args[k + 1]).resolve()))
        del args[k : k + 2]
    import monitorgen

    med, worst = time_captures([Path(a) for a in args])
    print(f"{Path(monitorgen.__file__).parent}: {med * 1e3:.1f} ms/pose (median over poses of the median of 5 "
          f"runs; slowest pose {worst * 1e3:.1f}), one core, load average {os.getloadavg()[0]:.1f}")
