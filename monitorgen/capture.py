"""The capture: for each pose, place objects, move the arm, render blue, black and textured frames plus the
simulator's ground truth, and write them to ``OUT`` in the frozen manifest format. With ``--refraction`` the
clean frames see the screen bent through transparent objects (:mod:`monitorgen.refraction`) before the camera.

Owns the per-pose loop (the ground truth of each pose from :mod:`monitorgen.ground_truth`), atomic
pose folders (written under ``poses/.pose_XXXXX.tmp`` and renamed when complete) and resume; the manifest
(rewritten as poses complete, listing complete poses only, with the object set's taxonomy) and the argument
check against an existing capture are the format's (:mod:`monitorgen.formats.manifest`).
Must not import the mask pipeline or the network (data flows one way: capture -> mask -> model).

Determinism: pose ``i`` draws everything (objects, view, camera settings, textures, sensor noise, and the
designs of an object set's design families) from streams spawned by ``numpy.random.default_rng([seed, i])``,
so a pose's bytes depend only on the arguments and its index: a resumed capture equals an uninterrupted one,
whatever thread ran which stage. The designs come from the fifth child (:data:`DESIGN_STREAM`), drawn only
for a set with families, so the other streams, and the bytes of a capture without families, are unchanged.

Layout of OUT (see docs/capture.md)::

    OUT/manifest.json
    OUT/poses/pose_00000/{blue,black,textured_00,...}.png, ground_truth.png, depth.npy, record.json
"""

from __future__ import annotations

import io as _io
import multiprocessing as mp
import os
import shutil
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any, Callable

import mujoco
import numpy as np
from tqdm import tqdm

from . import __version__
from .config import CaptureConfig, shard_indices
from .depth_sensor import DepthLayers, simulate_depth
from .errors import MonitorgenError
from .formats import manifest as manifest_format
from .formats.manifest import FORMAT as MANIFEST_FORMAT, VERSION as MANIFEST_VERSION  # noqa: F401  (re-exported)
from .formats.manifest import POSES_DIR, complete_poses, pose_id  # noqa: F401  (re-exported)
from .ground_truth import compose_ground_truth, render_ground_truth  # noqa: F401  (re-exported)
from .io import encode_image, read_json, replace_dir, write_json
from .labels import LabelMap
from .realism import CameraSettings, apply_camera, apply_screen_appearance, sample_camera_settings
from .refraction import Refractor, screen_gain
from .render import SceneRenderer, geom_alpha, intrinsics, world_T_camera
from .scene import SceneDescription
from .scene.builder import build_scene
from .scene.designs import DesignSlots
from .scene.objectset import check_same_set
from .scene.placement import place_objects
from .scene.surfaces import TABLETOP_KINDS, build_tabletop_scene, surface_texture
from .taxonomy import Taxonomy
from .textures import texture_source
from .viewpoints import ViewpointSampler

BLUE = np.array([0, 0, 255], np.uint8)
DESIGN_STREAM = 4
"""Which child of the pose's generator draws its designs (0-2: scene, textures, noise; 3: depth sensor)."""
BLACK = np.array([0, 0, 0], np.uint8)


def pose_rng(seed: int, index: int) -> np.random.Generator:
    """The one generator of pose ``index``: independent of every other pose, so resume is exact."""
    return np.random.default_rng([seed, index])


def screen_crop(image: np.ndarray, texture_size: tuple[int, int]) -> np.ndarray:
    """Centre-crop a square source texture to the screen's 16:9 texture (height, width): no stretching."""
    th, tw = texture_size
    h, w = image.shape[:2]
    y, x = (h - th) // 2, (w - tw) // 2
    return np.ascontiguousarray(image[y: y + th, x: x + tw])


# --- the per-pose renderer ----------------------------------------------------------------------------


@dataclass
class PosePlan:
    """What a pose will show, decided before any rendering: objects, view, camera settings, screen textures."""

    index: int
    placements: list
    view: Any
    settings: Any
    textures: list[tuple[str, str, np.ndarray]]
    """(file stem, texture name, screen texture) per frame: blue, black, then the textured ones."""
    noise_rng: np.random.Generator
    pool: tuple = ()
    """The pool as this pose shows it: a family slot holds the design drawn for it (empty: the scene's pool)."""
    designs: dict = field(default_factory=dict)
    """Pool slot -> :class:`~monitorgen.scene.families.Design` drawn for the pose (family slots only)."""


@dataclass
class PoseResult:
    """Everything one pose writes: frames by file stem, the label map, depth, and its manifest record."""

    frames: dict[str, np.ndarray]
    ground_truth: LabelMap
    depth: np.ndarray
    record: dict[str, Any]
    placements: list = field(default_factory=list)
    """The scene's placements (pool slots), for callers that re-pose the scene (the benchmark)."""
    settings: Any = None
    noise_rng: np.random.Generator | None = None
    developed: bool = False
    """False while ``frames`` are the renderer's clean images; :meth:`PoseRenderer.develop` applies the camera."""
    sensor_depth: np.ndarray | None = None
    """The simulated depth sensor's image (``--depth-sensor``; metres, 0 = no return), None without one."""


class PoseRenderer:
    """Holds the compiled scene, the GL renderer, the viewpoint sampler and the texture source of a capture.

    A pose goes through three stages, so that a capture can run them in a pipeline (plan the next pose and
    develop + write the last one while this one renders):

    1. :meth:`plan` (no GL): objects, viewpoint (IK), camera settings, screen textures;
    2. :meth:`draw` (GL, the calling thread owns the context): the frames, depth, ground truth, record;
    3. :meth:`develop` (no GL): the camera model on every RGB frame.

    Randomness: the pose's generator ``default_rng([seed, index])`` spawns three independent streams
    (scene, textures, sensor noise), so the stages may run in any thread and the bytes stay the same.
    :meth:`render` runs the three in a row. Creating one builds the model and the GL context (about a
    second). Reusable outside the CLI (the demo and the benchmark use it).
    """

    def __init__(self, cfg: CaptureConfig) -> None:
        self.cfg = cfg
        self.object_set = cfg.scene.object_set()
        """The object-set file (docs/objects.md): its train models are the pool (the manifest's ``object_set``)."""
        self.taxonomy: Taxonomy = self.object_set.taxonomy
        """The classes and parts of the object set (the manifest's ``taxonomy``; ids in the ground truth)."""
        slots = self.object_set.capture_slots()  # a design family's slot compiles its template
        pool = tuple(asset for asset, _ in slots)
        self.families = tuple(family for _, family in slots)
        th, tw = cfg.scene.texture_size
        self.textures = texture_source(cfg.texture_dir, max(th, tw))
        if cfg.cell == "tabletop":  # the tabletop cell (monitorgen.scene.surfaces): a real table, no monitor
            self.scene = build_tabletop_scene(pool, image_size=cfg.size,
                                              arm=cfg.scene.arm)
            th, tw = self.scene.screen.texture_shape[:2]
        else:
            self.scene = build_scene(
                SceneDescription(pool=pool, arm=cfg.scene.arm, texture_size=(th, tw), image_size=cfg.size)
            )
        self.designs = DesignSlots(self.scene, self.families) if any(self.families) else None
        """Rewrites the family slots' geoms for each pose's designs (None: a set without families)."""
        self.refractor = Refractor(self.scene) if cfg.realism.refraction else None
        """Bends the background seen through transparent objects (``--refraction``; None: off)."""
        self.data = self.scene.make_data()
        self.renderer = SceneRenderer(self.scene, cfg.size, cfg.size, shadows=cfg.scene.shadows)
        self.viewpoints = ViewpointSampler(self.scene, cfg.viewpoints, cfg.size, cfg.size)
        self._uniform = {
            "blue": np.broadcast_to(BLUE, (th, tw, 3)).copy(),
            "black": np.broadcast_to(BLACK, (th, tw, 3)).copy(),
        }

    def close(self) -> None:
        self.renderer.close()

    def _screen_texture(self, image: np.ndarray) -> np.ndarray:
        return screen_crop(image, self.cfg.scene.texture_size)

    def render(self, index: int) -> PoseResult:
        """All three stages of one pose in the calling thread."""
        return self.develop(self.draw(self.plan(index)))

    def plan(self, index: int) -> PosePlan:
        cfg = self.cfg
        scene_rng, texture_rng, noise_rng = pose_rng(cfg.seed, index).spawn(3)
        scene = self.scene
        designs = self.draw_designs(index)
        pool = tuple(designs[s].asset if s in designs else a for s, a in enumerate(scene.pool))
        placements = place_objects(pool, cfg.scene.objects, scene.screen.centre,
                                   cfg.scene.placement_half_extent, cfg.scene.overlap, cfg.scene.min_gap, scene_rng)
        view = self.viewpoints.sample(scene_rng)
        realism = cfg.realism.enabled
        # Clean captures record the identity settings (and draw nothing for them).
        settings = sample_camera_settings(cfg.realism, scene_rng) if realism else CameraSettings.identity()
        sources = [("blue", "uniform:blue", self._uniform["blue"]), ("black", "uniform:black", self._uniform["black"])]
        for k in range(cfg.textures):
            if cfg.cell == "tabletop":  # the table's own surface (wood, laminate, plastic, cloth), not a picture
                kind = TABLETOP_KINDS[int(texture_rng.integers(len(TABLETOP_KINDS)))]
                sources.append((f"textured_{k:02d}", f"surface:{kind}",
                                surface_texture(kind, self.scene.screen.texture_shape[0], texture_rng)))
                continue
            name, image = self.textures.sample(texture_rng)
            sources.append((f"textured_{k:02d}", name, self._screen_texture(image)))
        if realism and cfg.cell == "monitor":  # the monitor's look, on every screen texture of the pose alike
            sources = [(stem, name, apply_screen_appearance(t, settings)) for stem, name, t in sources]
        return PosePlan(index, placements, view, settings, sources, noise_rng, pool, designs)

    def draw_designs(self, index: int) -> dict:
        """One design per family slot of pose ``index`` (slot order, from the pose's design stream); {} without
        families."""
        if self.designs is None:
            return {}
        rng = pose_rng(self.cfg.seed, index).spawn(DESIGN_STREAM + 1)[DESIGN_STREAM]
        return {slot: family.sample(rng) for slot, family in enumerate(self.families) if family is not None}

    def draw(self, plan: PosePlan) -> PoseResult:
        cfg = self.cfg
        scene = self.scene
        placements, view, settings = plan.placements, plan.view, plan.settings
        r = self.renderer
        if self.designs is not None:
            _upload_meshes(r, self.designs.apply(plan.designs))
        scene.pose_scene(self.data, view.joint_angles, placements)
        if cfg.cell == "monitor":  # the tabletop's surface emits nothing (monitorgen.scene.surfaces)
            r.set_screen_emission(settings.screen_emission)
        r.update(self.data)
        frames: dict[str, np.ndarray] = {}
        for stem, _, texture in plan.textures:
            r.set_screen_texture(texture)
            frames[stem] = r.rgb()
        depth = r.depth()
        gt, front = render_ground_truth(r, self.data, scene, placements)
        refraction = None
        if self.refractor is not None:
            frames, refraction = self._refract(plan, frames, depth, front)

        pid = pose_id(plan.index)
        rel = f"{POSES_DIR}/{pid}"
        objects = []
        pool = plan.pool or scene.pool
        for p in placements:
            asset = pool[p.slot]
            objects.append({
                "class": asset.class_name, "class_id": asset.class_id, "instance": p.instance,
                "asset": asset.name, "position": list(p.position), "quat_wxyz": list(p.quat_wxyz),
                "yaw": p.yaw, "half_extent": [float(v) for v in asset.half_extent()],
                **({"rest": p.rest} if asset.rest != "modelled" else {}),  # which rest pose (docs/objects.md)
                **({"design": plan.designs[p.slot].record()} if p.slot in plan.designs else {}),
            })
        record = {
            "id": pid,
            "blue": f"{rel}/blue.png",
            "black": f"{rel}/black.png",
            "textured": [f"{rel}/textured_{k:02d}.png" for k in range(cfg.textures)],
            "textures": [name for _, name, _ in plan.textures[2:]],
            "ground_truth": f"{rel}/ground_truth.png",
            "depth": f"{rel}/depth.npy",
            "camera": {
                "K": intrinsics(scene.model, scene.camera_id, cfg.size, cfg.size).tolist(),
                "world_T_camera": world_T_camera(self.data, scene.camera_id).tolist(),
                "width": cfg.size,
                "height": cfg.size,
            },
            "objects": objects,
            "joint_angles": [float(q) for q in view.joint_angles],
            "viewpoint": {"distance": view.distance, "elevation_deg": float(np.rad2deg(view.elevation)),
                          "azimuth_deg": float(np.rad2deg(view.azimuth)), "roll_deg": float(np.rad2deg(view.roll)),
                          "attempts": view.attempts},
            "camera_settings": settings.to_json(),
        }
        if refraction is not None:
            record["refraction"] = refraction
        result = PoseResult(frames, gt, depth.astype(np.float32), record, placements, settings, plan.noise_rng)
        if cfg.depth_sensor is not None:
            result.sensor_depth = self._sensor_depth(plan.index, frames, depth, front, record)
        return result

    def _refract(self, plan: PosePlan, frames: dict[str, np.ndarray], depth: np.ndarray,
                 front: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The pose's clean frames seen through its refracting objects (:mod:`monitorgen.refraction`), the gain
        measured on its blue and black frames (flat screens, rendered anyway), and the record's summary."""
        field = self.refractor.field(self.renderer, self.data, plan.pool or self.scene.pool, depth, front)
        textures = {stem: texture for stem, _, texture in plan.textures}
        gain = screen_gain(field, frames["blue"], frames["black"], textures["blue"], textures["black"])
        return Refractor.apply(frames, textures, field, gain), field.summary()

    def _sensor_depth(self, index: int, frames: dict[str, np.ndarray], depth: np.ndarray, front: np.ndarray,
                      record: dict[str, Any]) -> np.ndarray:
        """The depth sensor's image of the pose just drawn (two more depth passes, see ``depth_layers``).

        Its generator is the pose generator's fourth child, so the other three streams (and the bytes of
        every frame) are those of a capture without a sensor. Specular holes come from the clean RGB frame
        (the first textured one, else the blue one).
        """
        cfg = self.cfg
        rng = pose_rng(cfg.seed, index).spawn(4)[3]
        depths, alphas = self.renderer.depth_layers(self.data, depth, front, geom_alpha(self.scene.model))
        rgb = next((im for stem, im in frames.items() if stem not in ("blue", "black")), frames.get("blue"))
        K = np.asarray(record["camera"]["K"], float)
        out = simulate_depth(DepthLayers(depths, alphas), K, cfg.depth_sensor, rng, rgb=rgb).depth
        record["depth_sensor"] = f"{POSES_DIR}/{record['id']}/depth_sensor.npy"
        return out

    def develop(self, result: PoseResult) -> PoseResult:
        """Apply the camera (exposure, white balance, blur, noise, JPEG) to every RGB frame, in place.

        Each frame gets its own noise stream, spawned in frame order from the pose's noise generator.
        """
        if result.developed:
            return result
        if self.cfg.realism.enabled:
            streams = result.noise_rng.spawn(len(result.frames))
            for (stem, image), rng in zip(list(result.frames.items()), streams):
                result.frames[stem] = apply_camera(image, result.settings, rng)
        result.developed = True
        return result


def _upload_meshes(renderer, mesh_ids: list[int]) -> None:
    """Send the meshes the pose's designs re-shaped (pillows) to the renderer's GL context; the
    :class:`~monitorgen.render.SceneRenderer` draws through the ``mujoco.Renderer`` it holds."""
    inner = renderer._renderer
    if inner._gl_context is not None:
        inner._gl_context.make_current()
    for mesh in mesh_ids:
        mujoco.mjr_uploadMesh(renderer.model, inner._mjr_context, mesh)


# --- writing, manifest, resume ------------------------------------------------------------------------


def write_pose(out: Path, result: PoseResult) -> None:
    """Write a (developed) pose into ``poses/.<id>.tmp`` and rename it to ``poses/<id>`` once complete."""
    if not result.developed:
        raise ValueError("write_pose needs a developed pose (PoseRenderer.develop)")
    pid = result.record["id"]
    final = out / POSES_DIR / pid
    tmp = out / POSES_DIR / f".{pid}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for stem, image in result.frames.items():
        (tmp / f"{stem}.png").write_bytes(encode_image(image, ".png"))
    (tmp / "ground_truth.png").write_bytes(encode_image(result.ground_truth.encode(), ".png"))
    buf = _io.BytesIO()
    np.save(buf, result.depth, allow_pickle=False)
    (tmp / "depth.npy").write_bytes(buf.getvalue())
    if result.sensor_depth is not None:
        buf = _io.BytesIO()
        np.save(buf, result.sensor_depth, allow_pickle=False)
        (tmp / "depth_sensor.npy").write_bytes(buf.getvalue())
    write_json(tmp / "record.json", result.record)
    replace_dir(tmp, final)


def manifest_header(cfg: CaptureConfig, taxonomy: Taxonomy | None = None) -> dict[str, Any]:
    """The manifest's header (:func:`monitorgen.formats.manifest.manifest_header`)."""
    return manifest_format.manifest_header(cfg, taxonomy)


def shard_block(cfg: CaptureConfig) -> dict[str, Any] | None:
    """The manifest's ``shard`` entry of a ``--shard i/N`` capture (None unsharded): which slice of which
    run, and the versions that determine the bytes (``monitorgen merge`` refuses shards that differ)."""
    if cfg.shard is None:
        return None
    r = shard_indices(cfg.poses, cfg.shard)
    return {"index": cfg.shard[0], "count": cfg.shard[1], "poses": [r.start, r.stop],
            "versions": {"monitorgen": __version__, "mujoco": version("mujoco"), "numpy": np.__version__,
                         "opencv": version("opencv-python-headless")}}


def write_manifest(out: Path, cfg: CaptureConfig, records: dict[int, dict[str, Any]],
                   taxonomy: Taxonomy | None = None) -> None:
    """``OUT/manifest.json`` of the complete poses (:func:`monitorgen.formats.manifest.write_manifest`)."""
    manifest_format.write_manifest(out, cfg, records, taxonomy, shard_block(cfg), cfg.scene.object_set().record())


def check_out(cfg: CaptureConfig) -> None:
    """Refuse an OUT that is a file, a non-empty folder without a capture, a capture of other arguments or
    another shard (:func:`monitorgen.formats.manifest.check_capture_out`)."""
    manifest_format.check_capture_out(cfg.out, cfg.arguments(), shard_block(cfg))
    if (Path(cfg.out) / manifest_format.MANIFEST).is_file():  # same arguments: the same object-set file too
        check_same_set(read_json(Path(cfg.out) / manifest_format.MANIFEST).get("object_set"), cfg.scene.object_set(),
                       f"--out {cfg.out}")


@dataclass
class CaptureSummary:
    out: Path
    poses_total: int
    poses_rendered: int
    frames_rendered: int
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.frames_rendered / self.seconds if self.seconds > 0 else float("nan")


def _pipeline(renderer: PoseRenderer, out: Path, todo: list[int], done: Callable[[int, PoseResult], None]) -> None:
    """Render ``todo`` in a three-stage pipeline and call ``done(index, result)`` once each pose is on disk.

    A planner thread prepares pose i + 1 (IK, textures) and a writer thread develops and writes pose i - 1
    while the calling thread renders pose i (GL stays in this thread; numpy, OpenCV and PNG encoding release
    the GIL). At most one pose waits in each stage.
    """
    with ThreadPoolExecutor(1) as planner, ThreadPoolExecutor(1) as writer:
        pending: tuple[int, PoseResult, Future] | None = None

        def develop_and_write(result: PoseResult) -> None:
            write_pose(out, renderer.develop(result))

        def finish(job: tuple[int, PoseResult, Future]) -> None:
            index, result, future = job
            future.result()
            done(index, result)

        next_plan = planner.submit(renderer.plan, todo[0]) if todo else None
        for k, index in enumerate(todo):
            plan = next_plan.result()
            next_plan = planner.submit(renderer.plan, todo[k + 1]) if k + 1 < len(todo) else None
            result = renderer.draw(plan)
            if pending is not None:
                finish(pending)
            pending = (index, result, writer.submit(develop_and_write, result))
        if pending is not None:
            finish(pending)


def _worker(cfg: CaptureConfig, todo: list[int], queue) -> None:
    """A capture process of ``--workers N``: renders its share of the poses, reports each written pose."""
    # One llvmpipe thread per process: N single-threaded processes beat one process with N threads.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    try:
        renderer = PoseRenderer(cfg)
        try:
            _pipeline(renderer, cfg.out, todo, lambda index, result: queue.put(("pose", index, result.record)))
        finally:
            renderer.close()
        queue.put(("done", None, None))
    except MonitorgenError as e:
        queue.put(("error", None, str(e)))
    except BaseException as e:  # a crash in a worker must reach the parent, not hang it
        queue.put(("error", None, f"capture worker failed: {type(e).__name__}: {e}"))


def _run_workers(cfg: CaptureConfig, todo: list[int], done: Callable[[int, dict], None]) -> None:
    """Split ``todo`` round-robin over ``cfg.workers`` spawned processes; the parent writes the manifest."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    shares = [todo[k:: cfg.workers] for k in range(cfg.workers)]
    procs = [ctx.Process(target=_worker, args=(cfg, share, queue), daemon=True) for share in shares if share]
    for p in procs:
        p.start()
    try:
        running = len(procs)
        while running:
            try:
                kind, index, payload = queue.get(timeout=1.0)
            except Exception:  # queue.Empty: check that nobody died silently
                if any(p.exitcode not in (None, 0) for p in procs):
                    raise MonitorgenError("a capture worker died; re-run the same command to resume") from None
                continue
            if kind == "pose":
                done(index, payload)
            elif kind == "done":
                running -= 1
            else:
                raise MonitorgenError(payload)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()


def run_capture(cfg: CaptureConfig, on_pose: Callable[[int, PoseResult], None] | None = None) -> CaptureSummary:
    """Make (or complete) the capture described by ``cfg``; see the module docstring.

    Every check that can fail on the user's input runs before the first byte is written: arguments, the
    texture folder, OUT, the GL backend.
    """
    if on_pose is not None and cfg.workers != 1:
        raise ValueError("on_pose needs workers=1 (the poses live in other processes otherwise)")
    cfg.validate()
    check_out(cfg)
    renderer = PoseRenderer(cfg)  # texture dir, scene files and GL context checked here
    try:
        out = cfg.out
        (out / POSES_DIR).mkdir(parents=True, exist_ok=True)
        for stale in (out / POSES_DIR).glob(".pose_*.tmp"):
            shutil.rmtree(stale)  # a pose in flight when the last run was killed
        indices = shard_indices(cfg.poses, cfg.shard)  # all poses unless --shard
        records = {i: r for i, r in complete_poses(out, cfg.poses).items() if i in indices}
        write_manifest(out, cfg, records, renderer.taxonomy)
        todo = [i for i in indices if i not in records]
        frames_per_pose = 2 + cfg.textures
        t0 = time.perf_counter()
        with tqdm(total=len(indices), initial=len(records), desc="capture", unit="pose", file=sys.stderr,
                  disable=not cfg.progress, dynamic_ncols=True) as bar:

            # Rewriting the manifest costs O(poses) (0.1-0.5 s at 1000 poses): after every pose that makes a long
            # capture quadratic. It is rewritten once the time since the last rewrite is 20x what that rewrite
            # took (<= 5 % of the run), and at the end; the pose folders are what resume reads, so nothing is lost.
            pacing = {"next": 0.0}

            def done(index: int, record: dict[str, Any]) -> None:
                records[index] = record  # the manifest lists a pose only once its folder is in place
                start = time.perf_counter()
                if start >= pacing["next"] or len(records) == len(indices):
                    write_manifest(out, cfg, records, renderer.taxonomy)
                    end = time.perf_counter()
                    pacing["next"] = end + 20 * (end - start)
                bar.update(1)

            if cfg.workers == 1:
                def done_here(index: int, result: PoseResult) -> None:
                    done(index, result.record)
                    if on_pose is not None:
                        on_pose(index, result)

                _pipeline(renderer, out, todo, done_here)
            else:
                renderer.close()  # checks done; each worker opens its own GL context
                _run_workers(cfg, todo, done)
        seconds = time.perf_counter() - t0
    finally:
        renderer.close()
    return CaptureSummary(cfg.out, len(indices), len(todo), len(todo) * frames_per_pose, seconds)
