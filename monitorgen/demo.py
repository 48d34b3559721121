"""The demo (``make demo``): the main job on a small embedded default, on the CPU, in a few minutes.

capture (8 poses) -> contact sheet of one pose -> mask (the 8-step pipeline) -> label quality against the
simulator -> preview sheet of the auto-labelled training set.

Owns only the orchestration of the demo's steps; each step is a reusable function (:func:`demo_capture`,
:func:`pose_contact_sheet`, :func:`demo_dataset`), so later steps (train, evaluate) chain after them. Every
step resumes: re-running the demo redoes nothing that is complete.

    python -m monitorgen.demo --out out/demo
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click
import numpy as np

DEMO_POSES = 8
DEMO_TEXTURES = 4
DEMO_SIZE = 480


def demo_capture(out: Path, poses: int = DEMO_POSES, textures: int = DEMO_TEXTURES, size: int = DEMO_SIZE,
                 seed: int = 0, clean: bool = False, progress: bool = True) -> Path:
    """Capture ``poses`` poses into ``out`` (resumes if it is there already) and return ``out``."""
    from .capture import run_capture
    from .config import CaptureConfig
    from .realism import RealismConfig

    cfg = CaptureConfig(out=out, poses=poses, textures=textures, size=size, seed=seed,
                        realism=RealismConfig(enabled=not clean), progress=progress)
    run_capture(cfg)
    return out


def pose_contact_sheet(capture: Path, path: Path, pose_index: int = 0, max_textured: int = 4) -> Path:
    """Write a contact sheet of one pose: blue, black, textured frames, then the ground truth overlays
    (semantic, instance, part on the blue frame) and the depth map. Returns ``path``."""
    import cv2

    from .io import read_image, read_json, write_image
    from .labels import LabelMap, overlay
    from .sheet import contact_sheet

    manifest = read_json(capture / "manifest.json")
    pose = manifest["poses"][pose_index]
    blue = read_image(capture / pose["blue"])
    tiles = [(f"{pose['id']} blue", blue), ("black", read_image(capture / pose["black"]))]
    for rel, name in list(zip(pose["textured"], pose["textures"]))[:max_textured]:
        tiles.append((name.replace("generated:", "").split(":seed")[0], read_image(capture / rel)))
    gt = LabelMap.read(capture / pose["ground_truth"])
    for channel in ("semantic", "instance", "part"):
        tiles.append((f"ground truth: {channel}", overlay(blue, gt, channel, alpha=0.55)))
    depth = np.load(capture / pose["depth"])
    lo, hi = float(depth.min()), float(depth.max())
    depth8 = ((depth - lo) / max(hi - lo, 1e-6) * 255).astype(np.uint8)
    tiles.append((f"depth {lo:.2f}-{hi:.2f} m", cv2.applyColorMap(depth8, cv2.COLORMAP_VIRIDIS)[..., ::-1]))
    write_image(path, contact_sheet(tiles, columns=4, tile=300))
    return path


def demo_dataset(capture: Path, out: Path, progress: bool = True):
    """Auto-label ``capture`` into the training set ``out``; returns (mask report, quality report)."""
    from .dataset import DatasetConfig, build_dataset
    from .quality import run_quality

    report = build_dataset(DatasetConfig(capture, out), progress=progress)
    return report, run_quality(out)


@click.command()
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("out/demo"), show_default=True,
              help="Folder for the demo's capture and pictures.")
@click.option("--poses", type=int, default=DEMO_POSES, show_default=True)
@click.option("--textures", type=int, default=DEMO_TEXTURES, show_default=True)
@click.option("--size", type=int, default=DEMO_SIZE, show_default=True)
@click.option("--pose", "pose_index", type=int, default=0, show_default=True, help="Pose shown in the sheet.")
def main(out: Path, poses: int, textures: int, size: int, pose_index: int) -> None:
    """Capture a few poses, draw one, auto-label them all and score the labels against the simulator."""
    from .errors import MonitorgenError

    try:
        t0 = time.perf_counter()
        capture = demo_capture(out / "capture", poses=poses, textures=textures, size=size)
        t1 = time.perf_counter()
        sheet = pose_contact_sheet(capture, out / "contact_sheet.png", pose_index)
        dataset = out / "dataset"
        mask_report, quality = demo_dataset(capture, dataset)
        t2 = time.perf_counter()
        from .preview import write_preview

        preview = write_preview(dataset, out / "dataset_preview.png")
    except MonitorgenError as e:
        click.echo(f"Error: {e}", err=True)
        sys.exit(e.exit_code)
    from .quality import format_table

    click.echo("\nlabel quality of the auto-labels against the simulator's ground truth:")
    click.echo(format_table(quality))
    click.echo(f"\ncapture:         {capture}  ({poses} poses x {2 + textures} frames, {t1 - t0:.1f} s)")
    click.echo(f"contact sheet:   {sheet}")
    click.echo(f"dataset:         {dataset}  ({mask_report.images} images, {len(mask_report.skipped)} poses "
               f"skipped, {t2 - t1:.1f} s)")
    click.echo(f"dataset preview: {preview}")


if __name__ == "__main__":
    main()
