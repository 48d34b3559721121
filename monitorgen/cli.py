"""Command line: one click command per verb, each a thin wrapper that parses arguments into a typed
config and hands it to the component that does the work.

Errors a user can cause surface as ``Error: <one line>`` and exit status 2 (see :mod:`monitorgen.errors`).

Imports: each command imports the job it runs in its own body, so that ``--help`` and a command that never
renders load neither MuJoCo nor torch (a job module imports them at its top). A command whose job starts
MuJoCo calls :func:`monitorgen.gl.require_mujoco` before that import: a GL backend that fails as mujoco is
imported is then one ``Error:`` line, exit status 2.
"""

from __future__ import annotations

import os
import sys
from dataclasses import replace
from pathlib import Path

import click

from .errors import MonitorgenError
from .gl import require_mujoco


class _Group(click.Group):
    """Turns :class:`MonitorgenError` (and a bad value found late) into one line and exit status 2."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except MonitorgenError as e:
            click.echo(f"Error: {e}", err=True)
            sys.exit(e.exit_code)
        except KeyboardInterrupt:
            click.echo("Interrupted; re-run the same command to resume.", err=True)
            sys.exit(130)


@click.group(cls=_Group)
@click.version_option(package_name="monitorgen")
def main() -> None:
    """Monitor-background training data for transparent objects, and the EfficientPPS network."""


def _echo_label_report(out: Path, report, no_quality: bool, suffix: str = "") -> None:
    """What `mask` and `label-depth` print: poses labelled / resumed / skipped (with reasons), then the quality table."""
    click.echo(f"{out}: {report.done} poses labelled, {report.resumed} already done, "
               f"{len(report.skipped)} skipped; {report.images} images{suffix}")
    for pid, why in report.skipped:
        click.echo(f"  skipped {pid}: {why}")
    if not no_quality and report.images:
        from .quality import format_table, run_quality

        click.echo(format_table(run_quality(out)))


# Options that mean the same in every command that takes them, one decorator each.
_IMAGE_SIZE = click.option("--size", type=int, default=480, show_default=True, help="Image side in pixels (square).")
_SEED = click.option("--seed", type=int, default=0, show_default=True, help="Seed: same seed, same bytes.")


# --- commands are added below, one per verb -------------------------------------------------------


# capture (monitorgen.capture)
@main.command()
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Capture folder to write (re-running the same command resumes).")
@click.option("--poses", type=int, default=20, show_default=True, help="Camera poses (viewpoint + objects).")
@click.option("--textures", type=int, default=4, show_default=True, help="Textured frames per pose.")
@_IMAGE_SIZE
@_SEED
@click.option("--overlap", is_flag=True, help="Let objects overlap (stacked).")
@click.option("--texture-dir", type=click.Path(path_type=Path), default=None,
              help="Folder of images (e.g. dtd/images) instead of the generated DTD-like textures.")
@click.option("--clean", is_flag=True, help="No camera realism (noise, exposure, screen non-uniformity...).")
@click.option("--refraction", is_flag=True,
              help="Bend the screen seen through transparent objects (Snell's law; docs/textures_and_realism.md).")
@click.option("--per-pose", "per_pose", type=(int, int), default=(2, 4), show_default=True,
              help="Objects per pose: MIN MAX.")
@click.option("--distance", type=(float, float), default=(0.30, 0.42), show_default=True,
              help="Camera distance to the screen centre, metres: MIN MAX.")
@click.option("--elevation", type=(float, float), default=(65.0, 90.0), show_default=True,
              help="Camera elevation above the screen, degrees: MIN MAX.")
@click.option("--azimuth", type=(float, float), default=(-180.0, 180.0), show_default=True,
              help="Camera azimuth around the screen centre, degrees: MIN MAX.")
@click.option("--no-shadows", is_flag=True, help="Skip the shadow pass (about 3x faster RGB).")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Capture processes, one render thread each (same bytes for any number).")
@click.option("--arm", type=click.Choice(["own", "menagerie"]), default="own", show_default=True,
              help="The project's UR5e-dimension arm, or MuJoCo Menagerie's UR5e (mujoco-menagerie package).")
@click.option("--shard", default=None, metavar="I/N",
              help="Render only shard I of N (0-based) of these poses; join shards with `monitorgen merge`.")
@click.option("--depth-sensor", "depth_sensor", default="none", show_default=True, metavar="MODEL",
              help="Also write a simulated RGB-D sensor's depth (depth_sensor.npy): none, default (= realsense_d435), "
                   "realsense_d435, kinect_v1.")
@click.option("--scene", "cell", type=click.Choice(["monitor", "tabletop"]), default="monitor", show_default=True,
              help="The objects on the monitor (variant B), or on a real-looking table (variant A, label-depth).")
@click.option("--objects", "objects_file", type=click.Path(path_type=Path), default=None, metavar="FILE",
              help="Object-set file (docs/objects.md) whose train models the capture places "
                   "[default: scenes/objects/default.toml].")
@click.option("--objects-set", "objects_set", default=None, metavar="NAME",
              help="Short for --objects scenes/objects/NAME.toml: default, bag_b (a second transfusion-bag design; "
                   "mask with --parts monitorgen/mask/specs/bag_b.toml), film_050 ... film_001.")
def capture(out, poses, textures, size, seed, overlap, texture_dir, clean, refraction, per_pose, distance, elevation,
            azimuth, no_shadows, workers, arm, shard, depth_sensor, cell, objects_file, objects_set):
    """Render blue, black and textured frames with exact ground truth from a robot flange camera."""
    require_mujoco()
    from .capture import run_capture
    from .config import CaptureConfig, SceneConfig, ViewpointConfig, parse_shard
    from .depth_sensor import sensor_model
    from .realism import RealismConfig

    cfg = CaptureConfig(
        out=out, poses=poses, textures=textures, size=size, seed=seed, texture_dir=texture_dir,
        scene=SceneConfig(objects=tuple(per_pose), overlap=overlap, shadows=not no_shadows, arm=arm,
                          objects_set=_objects_choice(objects_file, objects_set)),
        viewpoints=ViewpointConfig(distance=tuple(distance), elevation=tuple(elevation), azimuth=tuple(azimuth)),
        realism=RealismConfig(enabled=not clean, refraction=refraction), workers=workers,
        shard=None if shard is None else parse_shard(shard),
        depth_sensor=sensor_model(depth_sensor), cell=cell,
    )
    summary = run_capture(cfg)
    click.echo(f"{out}: {summary.poses_total} poses ({summary.poses_rendered} rendered now, "
               f"{summary.frames_per_second:.1f} frames/s); manifest {out / 'manifest.json'}")


def _objects_choice(objects_file: Path | None, objects_set: str | None) -> str:
    """``--objects FILE`` or ``--objects-set NAME`` (not both) as the configs' ``objects_set``."""
    if objects_file is not None and objects_set is not None:
        raise MonitorgenError("give --objects FILE or --objects-set NAME, not both")
    if objects_file is not None:
        return str(objects_file) if str(objects_file).endswith(".toml") or "/" in str(objects_file) \
            else f"./{objects_file}"
    return objects_set or "default"


# merge (monitorgen.merge): the shards of `capture --shard i/N` into one capture
@main.command()
@click.argument("shards", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Capture folder to write (must not exist, or be empty).")
@click.option("--link", is_flag=True, help="Hard-link the pose files instead of copying them (one file system).")
def merge(shards, out, link):
    """Join SHARDS (all N of one `capture --shard i/N` run) into the capture an unsharded run writes."""
    from .merge import merge_shards

    n = merge_shards(list(shards), out, link=link)
    click.echo(f"{out}: {n} poses from {len(shards)} shards; manifest {out / 'manifest.json'}")


# label-depth (monitorgen.label_depth): variant A, labels from the simulated RGB-D camera on a tabletop capture
@main.command("label-depth")
@click.argument("capture_dir", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Dataset folder to write (same format as `mask`; re-running resumes).")
@click.option("--k", "k", type=int, default=5, show_default=True, help="Neighbours in the k-NN vote into pixels.")
@click.option("--depth", type=click.Choice(["sensor", "clean"]), default="sensor", show_default=True,
              help="The capture's sensor depth (depth_sensor.npy), or the simulator's exact depth (ablation).")
@click.option("--strict", is_flag=True, help="Stop with exit status 2 at the first bad pose instead of skipping it.")
@click.option("--val-fraction", type=float, default=0.2, show_default=True, help="Share of poses in the val split.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of RANSAC and the split.")
@click.option("--no-quality", is_flag=True, help="Skip the quality table against the capture's ground truth.")
@click.option("--parts", "parts_file", type=click.Path(path_type=Path), default=None,
              help="Part spec (TOML, docs/mask.md 'Part specs') for the capture's object set; its colour cues apply.")
def label_depth(capture_dir, out, k, depth, strict, val_fraction, seed, no_quality, parts_file):
    """Label a tabletop capture from its depth sensor's point cloud (the paper's variant A)."""
    from .label_depth.pipeline import LabelDepthConfig, build_label_dataset
    from .mask.spec import load_spec

    parts = None if parts_file is None else load_spec(parts_file)  # checked against the capture's taxonomy there
    report = build_label_dataset(capture_dir, out, LabelDepthConfig(k=k, depth=depth, val_fraction=val_fraction,
                                                                    seed=seed), strict=strict, parts=parts)
    _echo_label_report(out, report, no_quality, f"; parts from {report.parts_source}")


# mask / quality / preview (monitorgen.dataset, monitorgen.quality, monitorgen.preview)
@main.command()
@click.argument("capture_dir", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Dataset folder to write (re-running resumes).")
@click.option("--strict", is_flag=True, help="Stop with exit status 2 at the first bad pose instead of skipping it.")
@click.option("--quantiser", type=click.Choice(["histogram", "kmeans"]), default="histogram", show_default=True,
              help="Colour quantisation: k-means on the colour histogram (fast) or cv2.kmeans on every pixel.")
@click.option("--clusters", type=int, default=8, show_default=True, help="Colours after quantisation.")
@click.option("--val-fraction", type=float, default=0.2, show_default=True, help="Share of poses in the val split.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the quantiser and the split.")
@click.option("--no-quality", is_flag=True, help="Skip the quality table against the capture's ground truth.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Processes labelling poses at once (same bytes for any number).")
@click.option("--parts", "parts_file", type=click.Path(path_type=Path), default=None,
              help="Part spec (TOML, docs/mask.md 'Part specs'); default: the packaged one for the project's objects.")
@click.option("--labels", "label_source", type=click.Choice(["auto", "simulator"]), default="auto", show_default=True,
              help="auto: the 8-step pipeline's labels; simulator: the capture's exact ground truth (same poses and "
                   "split), to measure what the automatic labels cost (docs/training.md).")
@click.option("--classes", "classes", default=None, metavar="NAMES",
              help="Comma-separated classes present in every pose whose record names none (no object records, no "
                   "'classes' list), e.g. a rig's capture of one class; those poses are labelled from their outlines.")
def mask(capture_dir, out, strict, quantiser, clusters, val_fraction, seed, no_quality, workers, parts_file,
         label_source, classes):
    """Label a capture's poses with the 8-step monitor pipeline into a training set.

    A pose whose objects carry their poses is labelled with them; one whose object records name only their
    class (or that lists only its 'classes', or, with --classes, names none) from the objects' outlines."""
    from .dataset import DatasetConfig, build_dataset
    from .mask.config import MaskConfig
    from .mask.spec import default_spec, load_spec
    from .quality import has_ground_truth, labelled_from_outlines

    parts = default_spec() if parts_file is None else load_spec(parts_file)  # checked before anything is written
    try:
        mask_config = MaskConfig(quantiser=quantiser, clusters=clusters, parts=parts)
    except ValueError as e:
        raise MonitorgenError(str(e)) from None
    names = tuple(c.strip() for c in classes.split(",") if c.strip()) if classes is not None else ()
    if classes is not None and not names:
        raise MonitorgenError("--classes names no class")
    report = build_dataset(DatasetConfig(capture_dir, out, strict, val_fraction, seed, mask_config, workers=workers,
                                         labels=label_source, classes=names))
    outlines = labelled_from_outlines(out)
    undecided = sum(e["cue"] == "none" for r in outlines.values() for e in r.get("ends", []))
    suffix = (f"; {len(outlines)} of the poses labelled from their outlines (no placed poses), {undecided} "
              "objects' ends undecided (poses/*.json 'ends')" if outlines else "")
    truth = has_ground_truth(capture_dir)
    _echo_label_report(out, report, no_quality or not truth, suffix)
    if not (no_quality or truth):
        click.echo("quality: not measured (the capture has no simulator ground truth)")


@main.command()
@click.argument("dataset_dir", type=click.Path(path_type=Path))
@click.option("--capture", type=click.Path(path_type=Path), default=None,
              help="The capture folder, when it moved since `mask` ran.")
@click.option("--tolerance", type=int, default=2, show_default=True, help="Boundary F-score tolerance (px).")
@click.option("--without-poses", is_flag=True,
              help="Also label the capture from the classes present alone (no placed poses) and score that, side by "
                   "side with the dataset's labels.")
def quality(dataset_dir, capture, tolerance, without_poses):
    """Compare a dataset's auto-labels with the capture's ground truth; writes DATASET/quality.json."""
    from .quality import format_side_by_side, format_table, run_quality

    rep = run_quality(dataset_dir, capture, tolerance, without_poses)
    click.echo(format_table(rep))
    if rep.without_poses is not None:
        click.echo(format_side_by_side(rep))


@main.command()
@click.argument("dataset_dir", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Contact sheet PNG to write.")
@click.option("--images", type=int, default=4, show_default=True, help="Poses to show (first frame of each).")
@click.option("--split", type=click.Choice(["train", "val"]), default=None, help="Only poses of this split.")
def preview(dataset_dir, out, images, split):
    """A contact sheet of a dataset's images with class, instance and part overlays and the opacity matte."""
    from .preview import write_preview

    click.echo(str(write_preview(dataset_dir, out, images, split)))


# objects (monitorgen.object_report): an object set checked, described and drawn before a capture
@main.command()
@click.argument("objects_file", metavar="FILE")
@click.option("--sheet", type=click.Path(path_type=Path), default=None,
              help="Also render each model on the monitor into this PNG: frames, exact classes and parts.")
@click.option("--size", type=int, default=240, show_default=True, help="The sheet's render size in pixels.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the sheet's textured frame.")
def objects(objects_file, sheet, size, seed):
    """Check the object-set FILE (a path, or a name of scenes/objects/) and print its taxonomy, models, rest
    poses and sizes."""
    require_mujoco()  # the object set's models are compiled by MuJoCo
    from .object_report import SheetConfig, describe, view_line, write_sheet
    from .scene.objectset import load_object_set

    cfg = SheetConfig(size=size, seed=seed)
    loaded = load_object_set(objects_file)
    click.echo("\n".join(describe(loaded)))
    if sheet is not None:
        views = write_sheet(loaded, sheet, cfg)
        click.echo(f"{sheet}: {len(views)} models")
        click.echo("\n".join(view_line(v) for v in views))


@main.command()
@click.option("--checkpoint", default=None, type=click.Path(path_type=Path), help="EfficientPPS checkpoint (.pt).")
@click.option("--onnx", "onnx_file", default=None, type=click.Path(path_type=Path),
              help="Instead of --checkpoint: an ONNX export (`monitorgen export`), run on ONNX Runtime.")
@click.option("--fusion", default=None, help="M_B, M_C, M_T or M_P (default: the checkpoint's config, M_P).")
@click.option("--out", required=True, type=click.Path(path_type=Path), help="Folder for label PNGs and overlays.")
@click.option("--no-overlays", is_flag=True, help="Write only the label PNGs.")
@click.argument("images", nargs=-1, required=True, type=click.Path(path_type=Path))
def predict(checkpoint, onnx_file, fusion, out, no_overlays, images):
    """Run EfficientPPS on IMAGES: OUT/NAME.png (R semantic, G instance, B part) and OUT/NAME_overlay.png."""
    from model.export.predict import PredictConfig, predict_images

    config = PredictConfig(checkpoint, tuple(images), out, fusion, overlays=not no_overlays, onnx=onnx_file)
    click.echo(f"{out}: {len(predict_images(config))} label maps")


# evaluate (monitorgen.evaluate)
@main.command()
@click.option("--testset", required=True, type=click.Path(path_type=Path),
              help="A test set (dataset folder) or a root of test sets (testsets.json, D1..D4).")
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="Folder for results.json, results.md, counts.json and the figure7_<set>.jpg pictures.")
@click.option("--predictions", type=click.Path(path_type=Path), default=None,
              help="Label PNGs to score, named as the test set's labels (DIR/<set>/ for a root of sets).")
@click.option("--checkpoint", type=click.Path(path_type=Path), default=None,
              help="EfficientPPS checkpoint: run the network, every fusion variant from one pass.")
@click.option("--sets", default=None, help="Comma-separated set names to score (default: all), e.g. D1,D3.")
@click.option("--fusions", default=",".join(("M_B", "M_C", "M_T", "M_P")), show_default=True,
              help="Fusion variants run from a checkpoint.")
@click.option("--pictures", type=int, default=4, show_default=True, help="Images per set in the Figure-7 sheet.")
@click.option("--batch-size", type=int, default=1, show_default=True, help="Images per network pass.")
@click.option("--official", is_flag=True,
              help="Also score with the Panoptic Parts toolkit itself (official.md: ours / toolkit per class).")
def evaluate(testset, out, predictions, checkpoint, sets, fusions, pictures, batch_size, official):
    """PartPQ and PQ of predictions (or a checkpoint's fusion variants) on test sets, as the paper's Table 1."""
    from .evaluate import EvaluateConfig, evaluate as run_evaluate

    def names(text):
        return tuple(n.strip() for n in text.split(",") if n.strip()) if text else None

    config = EvaluateConfig(testset=testset, out=out, predictions=predictions, checkpoint=checkpoint,
                            sets=names(sets), fusions=names(fusions) or (), pictures=pictures, batch_size=batch_size,
                            official=official)
    run_evaluate(config)
    click.echo((out / "results.md").read_text())
    if official:
        click.echo((out / "official.md").read_text())


# seeds (model.evaluation.seed_table)
@main.command()
@click.argument("evals", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--testset", "testset", default=Path("out/testsets"), show_default=True, type=click.Path(path_type=Path),
              help="The test-set root the evaluations scored (its object records say which designs are unseen).")
@click.option("--markdown", "markdown_out", default=None, type=click.Path(path_type=Path),
              help="Also write the table to this file.")
def seeds(evals, testset, markdown_out):
    """Several training seeds' D1-D4 scores (M_P, the paper's counting), seal IoU and unseen designs found, with
    each config's mean and range. EVALS are `monitorgen evaluate` folders; RUN_sN/eval folders group as RUN."""
    from model.evaluation.seed_table import seed_table
    from monitorgen.io import atomic_write_bytes

    _, table = seed_table(list(evals), testset)
    if markdown_out is not None:
        atomic_write_bytes(markdown_out, table.encode())
    click.echo(table, nl=False)


# breakdown (model.evaluation.breakdown_runs)
@main.command()
@click.argument("evals", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--testset", "testset", default=Path("out/testsets"), show_default=True, type=click.Path(path_type=Path),
              help="The test-set root the predictions are of (its object records give overlap, design and frame).")
@click.option("--sets", default=None, help="Comma-separated set names (default: all), e.g. D2,D4.")
@click.option("--fusion", default="M_P", show_default=True, help="The fusion variant whose stored predictions to read.")
@click.option("--part-iou", "part_iou", type=float, default=0.5, show_default=True,
              help="A matched instance's part mean IoU below this is 'wrong parts'.")
@click.option("--out", "out", default=None, type=click.Path(path_type=Path),
              help="Also write breakdown.json and breakdown.md into this folder.")
def breakdown(evals, testset, sets, fusion, part_iou, out):
    """The fate of every ground-truth instance (matched, wrong parts, missed, wrong class, merged, split, poor
    mask) and of every false positive, per class, overlap share, design and frame, and the PartPQ points each
    costs; mean and range per config. EVALS are `monitorgen evaluate` folders (RUN_sN/eval group as RUN) or
    prediction roots (DIR/<set>/X.png)."""
    from model.evaluation.breakdown import BreakdownConfig
    from model.evaluation.breakdown_runs import breakdown_groups, markdown

    from .evaluate import paper_columns
    from .io import atomic_write_bytes, write_json

    if out is not None and out.exists() and not out.is_dir():
        raise MonitorgenError(f"{out}: exists and is not a folder")
    try:
        config = BreakdownConfig(part_iou=part_iou)
    except ValueError as e:
        raise MonitorgenError(f"--part-iou: {e}") from None
    names = tuple(n.strip() for n in sets.split(",") if n.strip()) if sets else None
    result = breakdown_groups(list(evals), testset, names, fusion, config, paper_columns)
    text = markdown(result)
    if out is not None:
        write_json(out / "breakdown.json", result)
        atomic_write_bytes(out / "breakdown.md", text.encode())
    click.echo(text, nl=False)


# testsets (monitorgen.testsets)
@main.command()
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Root folder of the test sets: OUT/D1..D4 (dataset folders) and OUT/testsets.json; re-running resumes.")
@click.option("--images", type=int, default=50, show_default=True, help="Images per set.")
@_IMAGE_SIZE
@_SEED
@click.option("--sets", default="D1,D2,D3,D4", show_default=True,
              help="Comma-separated sets: D1 tabletop, D2 tabletop with overlaps, D3 drawer, D4 drawer with overlaps.")
@click.option("--clean", is_flag=True, help="No camera realism (noise, exposure, blur, JPEG).")
@click.option("--refraction", is_flag=True,
              help="Bend the surface seen through transparent objects (Snell's law; docs/textures_and_realism.md).")
@click.option("--objects", "objects_file", type=click.Path(path_type=Path), default=None, metavar="FILE",
              help="Object-set file: its train models and, as unseen variants, its split = \"test\" models "
                   "[default: scenes/objects/default.toml].")
@click.option("--objects-set", "objects_set", default=None, metavar="NAME",
              help="Short for --objects scenes/objects/NAME.toml.")
def testsets(out, images, size, seed, sets, clean, refraction, objects_file, objects_set):
    """Render the test sets D1-D4 (tabletop and drawer, no monitor) with the simulator's exact labels."""
    require_mujoco()
    from .realism import RealismConfig
    from .testsets import TestSetsConfig, run_testsets

    names = tuple(s.strip() for s in sets.split(",") if s.strip())
    cfg = TestSetsConfig(out=out, images=images, size=size, seed=seed, sets=names,
                         realism=RealismConfig(enabled=not clean, refraction=refraction),
                         objects_set=_objects_choice(objects_file, objects_set))
    for r in run_testsets(cfg):
        s = r.summary
        click.echo(f"{out / r.name}: {r.images_total} images ({r.images_rendered} rendered now in {r.seconds:.0f} s); "
                   f"{s['objects_per_image']:.1f} objects/image, overlap in {100 * s['images_with_overlap']:.0f} %, "
                   f"out of frame in {100 * s['images_with_out_of_frame']:.0f} %, unseen in "
                   f"{100 * s['images_with_unseen']:.0f} % of images")


# grasp (monitorgen.grasp)
@main.command()
@click.option("--out", "out", default=Path("out/grasp"), show_default=True, type=click.Path(path_type=Path),
              help="Folder for the report, pictures and GIF (re-running the same command resumes).")
@click.option("--checkpoint", type=click.Path(path_type=Path), default=Path("out/train/run/checkpoint_best.pt"),
              show_default=True, help="EfficientPPS checkpoint (of `make train`).")
@click.option("--perception", type=click.Choice(["both", "network", "oracle"]), default="both", show_default=True,
              help="The network, the simulator's ground truth (oracle), or both runs.")
@click.option("--scene", "scene_kind", type=click.Choice(["clutter", "single"]), default="clutter", show_default=True,
              help="3-6 objects with bags of both designs overlapping, or one bag alone (the quick check).")
@click.option("--depth", type=click.Choice(["both", "sensor", "clean"]), default="sensor", show_default=True,
              help="The grasp's depth: the simulated RGB-D sensor's, the renderer's clean one, or both "
                   "(the network's runs; the oracle runs with the first).")
@click.option("--poses", type=int, default=15, show_default=True, help="Scenes (clutter) or bag poses (single).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the scenes, views and camera noise.")
@click.option("--trials", type=int, default=3, show_default=True, help="Trials per pose.")
@click.option("--size", type=int, default=480, show_default=True, help="Flange camera image side, pixels.")
@click.option("--fusion", default="M_P", show_default=True, help="The network's fusion (M_B, M_C, M_T, M_P).")
@click.option("--clean", is_flag=True, help="No camera realism on the flange camera.")
@click.option("--no-train", is_flag=True, help="Do not run `make train` when the checkpoint is missing: stop instead.")
@click.option("--no-gif", is_flag=True, help="Skip the animated GIF of the first pose.")
def grasp(out, checkpoint, perception, scene_kind, depth, poses, seed, trials, size, fusion, clean, no_train, no_gif):
    """Pick every transfusion bag by its lug, opposite the predicted seal, in POSES scenes; report."""
    require_mujoco()
    from .grasp.run import GraspConfig, run_grasp
    from .grasp.scene import GraspSceneConfig
    from .grasp.trial import TrialConfig

    cfg = GraspConfig(out=out, checkpoint=checkpoint, perception=perception, depth=depth, scene_kind=scene_kind,
                      poses=poses, seed=seed, fusion=fusion,
                      realism=not clean, train=not no_train, gif=not no_gif,
                      scene=replace(GraspSceneConfig(), image_size=size), trial=replace(TrialConfig(), max_trials=trials))
    report = run_grasp(cfg)
    click.echo(report["table"])
    click.echo(f"{out / 'grasp_report.json'}")


# composite (monitorgen.composite)
@main.command()
@click.argument("dataset_dir", type=click.Path(path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Composite dataset to write: DATASET's images plus the composites (re-running resumes).")
@click.option("--count", type=int, default=43, show_default=True, help="Composites added to the train split.")
@_SEED
@click.option("--objects", type=(int, int), default=(1, 2), show_default=True, help="Objects pasted per composite (min max).")
@click.option("--overlap", type=(float, float), default=(0.1, 0.4), show_default=True,
              help="Target share of a pasted object over the objects below it (min max).")
def composite(dataset_dir, out, count, seed, objects, overlap):
    """Lay DATASET's labelled objects, with their exact mattes, over its other frames and each other."""
    from .composite.build import CompositeConfig, build_composites
    from .composite.layout import LayoutConfig

    try:
        layout = LayoutConfig(objects=tuple(objects), overlap=tuple(overlap))
    except ValueError as e:
        raise MonitorgenError(f"bad layout: {e}") from None
    summary = build_composites(CompositeConfig(dataset_dir, out, count, seed, layout=layout))
    click.echo(f"{out}: {summary['count']} composites ({summary['objects']} objects pasted, "
               f"{summary['overlapping_objects']} overlapping, mean share {summary['mean_overlap_share']:.2f}) "
               f"beside {summary['monitor_train_images']} monitor train images")


# train (model.engine)
@main.command()
@click.option("--dataset", "dataset_dir", required=True, type=click.Path(path_type=Path),
              help="Dataset folder from `monitorgen mask` (its train and val splits).")
@click.option("--out", "out", required=True, type=click.Path(path_type=Path),
              help="Run folder: checkpoint_last.pt, checkpoint_best.pt, config.toml, log.csv, val_scores.json.")
@click.option("--config", "config_file", type=click.Path(path_type=Path), default=None,
              help="Training config (TOML, e.g. configs/default.toml); default: the embedded default "
                   "(= configs/default.toml), or the run's own config with --resume.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override one config field, e.g. --set epochs=2 --set model.input_size=256 (repeatable).")
@click.option("--resume", is_flag=True, help="Continue the run in --out from checkpoint_last.pt (a new run if none).")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def train(dataset_dir, out, config_file, overrides, resume, no_progress):
    """Train EfficientPPS on a dataset's train split, validating on its val split (torchrun-ready)."""
    from model.engine.loop import train as run_training

    result = run_training(dataset_dir, out, config_file, overrides, resume, progress=not no_progress)
    if int(os.environ.get("RANK", "0")) == 0:  # under torchrun, one summary line
        best = result.get("best") or {}
        show = {k: best.get(k) for k in ("PartPQ", "PQ", "mIoU", "iou_seal", "instances_recall")}
        click.echo(f"{out}: epoch {result['epoch']}, step {result['step']}, "
                   f"{result['images_per_s'] or 0:.2f} images/s; best (epoch {result['best_epoch']}): "
                   + ", ".join(f"{k} {'-' if v is None else f'{v:.1f}'}" for k, v in show.items()))


# export (model.export.onnx_export): the network to ONNX, for ONNX Runtime (`predict --onnx`)
@main.command()
@click.option("--checkpoint", required=True, type=click.Path(path_type=Path), help="EfficientPPS checkpoint (.pt).")
@click.option("--onnx", "onnx_file", required=True, type=click.Path(path_type=Path), help="ONNX file to write.")
@click.option("--image-size", type=(int, int), default=None, metavar="H W",
              help="Network-resolution input the graph takes (default: input_size square, e.g. 480 480).")
def export(checkpoint, onnx_file, image_size):
    """Export the checkpoint's network (backbone, FPN, heads, Mask R-CNN parts) to ONNX; see docs/onnx.md."""
    from model.export.onnx_export import export_checkpoint

    path = export_checkpoint(checkpoint, onnx_file, None if image_size is None else tuple(image_size))
    click.echo(f"{path}: {path.stat().st_size / 2**20:.1f} MB")


if __name__ == "__main__":
    main()
