"""The four test sets of the paper (section 3.1) with the simulator's exact labels:
``monitorgen testsets --out DIR [--images N] [--size S] [--seed K] [--sets D1,D2,D3,D4]``.

* D1: tabletop without overlaps, D2: tabletop with overlaps, D3: objects in a cabinet drawer without
  overlaps, D4: drawer with overlaps. No monitor: real-looking surfaces (:mod:`monitorgen.scene.surfaces`),
  other lighting, objects partly out of frame, and in every image at least one object variant never seen in
  training (the object set's ``split = "test"`` models, docs/objects.md) beside the training objects.
* Rendered from the flange camera as in the capture (the same arm, IK viewpoints, renderer, ground-truth
  composition :func:`monitorgen.ground_truth.compose_ground_truth` with its film-hidden pass, and camera realism
  :func:`monitorgen.realism.apply_camera`; with ``--refraction`` the surface seen through transparent objects
  bent, :mod:`monitorgen.refraction`). Where objects overlap the front object owns its pixels, and a seal
  is labelled where it is visible (through its own bag's port film, as an annotator sees it; not through
  another object lying on it).

Owns the per-set image loop, the placement with forced overlaps or containment in the drawer, the per-image
lights, the occlusion and out-of-frame measures, and the test-set layout. Must not import the mask pipeline's
steps or the network; it writes through the dataset format (:mod:`monitorgen.formats.dataset`: labels, COCO
panoptic, ``dataset.json`` with the taxonomy, the Panoptic Parts toolkit's specs) and checks each set's folder
with :func:`monitorgen.formats.runs.check_run_folder`.

Layout (each set is a dataset folder: any tool that reads a dataset reads a test set)::

    DIR/testsets.json                    the sets written so far (name, folder, scene, overlap, images)
    DIR/D1/dataset.json                  "format": "monitorgen-dataset", "testset": "D1", "scene": "tabletop",
                                         every image "split": "test", with its objects' occlusion measures
    DIR/D1/images/img_00000.png          the developed camera image
    DIR/D1/labels/img_00000.png          R semantic, G instance, B part (monitorgen.labels)
    DIR/D1/panoptic/img_00000.png        COCO panoptic PNG; DIR/D1/panoptic.json, panoptic_parts.json
    DIR/D1/panoptic_parts_*spec.yaml     the Panoptic Parts toolkit's dataset and eval specs of the taxonomy
    DIR/D1/records/img_00000.json        the image's record, written last: the resume marker

Determinism: image ``i`` of set ``Dk`` draws everything from ``default_rng([seed, k, i])``, so a set's bytes
depend only on the arguments, not on which other sets or images ran, and a resumed run equals an
uninterrupted one. Every file is written to a temporary name and renamed; a kill loses at most the image in
flight.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import labels as L
from .config import MAX_SIZE, MIN_SIZE, ViewpointConfig
from .errors import MonitorgenError
from .formats import dataset as D
from .formats.runs import check_run_folder
from .io import atomic_write_bytes, encode_image, read_json, write_json
from .realism import RealismConfig
from .scene.surfaces import DRAWER, TABLETOP, Surface
from .taxonomy import Taxonomy

TESTSETS_FORMAT = "monitorgen-testsets"
VERSION = 1
MAX_IMAGES = 100_000
GENERATOR_VERSION = 3
"""Bumped when the images a given seed makes change: a folder of another version is refused, not mixed."""


@dataclass(frozen=True)
class TestSetSpec:
    """One test set: its scene, whether objects overlap, objects per image, the camera's range."""

    name: str
    number: int
    surface: Surface
    overlap: bool
    objects: tuple[int, int]
    distance: tuple[float, float]
    elevation: tuple[float, float]
    description: str
    target_jitter: float = 0.05
    """The camera looks at a point up to this far (metres, x and y) from the objects' centroid: with the
    placement area larger than the frame, the objects far from it lie partly out of frame."""
    min_gap: float = 0.02
    """Clearance between footprints without overlap: wide enough that a bottle's side does not hide a
    neighbour's edge in an oblique view."""


SETS: dict[str, TestSetSpec] = {
    s.name: s for s in (
        TestSetSpec("D1", 1, TABLETOP, False, (3, 5), (0.35, 0.50), (60.0, 90.0), "tabletop without overlaps"),
        TestSetSpec("D2", 2, TABLETOP, True, (3, 5), (0.35, 0.50), (60.0, 90.0), "tabletop with overlaps"),
        TestSetSpec("D3", 3, DRAWER, False, (2, 4), (0.40, 0.53), (65.0, 90.0),
                    "objects in a cabinet drawer without overlaps"),
        TestSetSpec("D4", 4, DRAWER, True, (3, 5), (0.40, 0.53), (65.0, 90.0),
                    "objects in a cabinet drawer with overlaps"),
    )
}  # fmt: skip


@dataclass(frozen=True)
class TestSetsConfig:
    """``monitorgen testsets``: where, how many images per set, their size, the seed, which sets."""

    out: Path
    images: int = 50
    size: int = 480
    seed: int = 0
    sets: tuple[str, ...] = ("D1", "D2", "D3", "D4")
    realism: RealismConfig = field(default_factory=RealismConfig)
    shadows: bool = True
    progress: bool = True
    objects_set: str = "default"
    """The object set (``--objects FILE``, or a short name of ``scenes/objects/``): its train models are the
    training objects, its ``split = "test"`` models the unseen variants (docs/objects.md)."""

    def object_set(self):
        """The parsed set (:func:`monitorgen.scene.objectset.load_object_set`, cached)."""
        from .scene.objectset import load_object_set

        return load_object_set(self.objects_set)

    def validate(self) -> None:
        """Reject bad arguments and an OUT that holds something else, with one line, before writing."""
        unknown = [s for s in self.sets if s not in SETS]
        if unknown or not self.sets:
            raise MonitorgenError(f"--sets: unknown test set {', '.join(unknown) or '(none)'}; "
                                  f"choose from {','.join(SETS)}")
        if len(set(self.sets)) != len(self.sets):
            raise MonitorgenError(f"--sets: a set is named twice ({','.join(self.sets)})")
        if not 1 <= self.images <= MAX_IMAGES:
            raise MonitorgenError(f"--images must lie in 1..{MAX_IMAGES}, got {self.images}")
        if not MIN_SIZE <= self.size <= MAX_SIZE:
            raise MonitorgenError(f"--size must lie in {MIN_SIZE}..{MAX_SIZE} pixels, got {self.size}")
        if not 0 <= self.seed < 2**63:
            raise MonitorgenError(f"--seed must lie in 0..2**63-1, got {self.seed}")
        if not self.object_set().test_pool():
            raise MonitorgenError(f"{self.object_set().path}: no split = \"test\" model: the test sets place one "
                                  "unseen variant in every image")
        out = Path(self.out)
        if out.exists() and not out.is_dir():
            raise MonitorgenError(f"--out {out}: exists and is not a directory")
        index = out / "testsets.json"
        if index.exists():
            meta = read_json(index)
            if not isinstance(meta, dict) or meta.get("format") != TESTSETS_FORMAT:
                raise MonitorgenError(f"{index}: not a monitorgen test-sets index")
        from .scene.objectset import check_same_set

        for name in self.sets:
            meta = check_run_folder(out / name, D.DATASET_JSON, f"test set {name}", arguments=self.arguments(name),
                                    kind=lambda meta, name=name: isinstance(meta, dict) and meta.get("testset") == name)
            if isinstance(meta, dict):
                check_same_set(meta.get("object_set"), self.object_set(), f"--out {out}: {name}")

    def arguments(self, name: str) -> dict[str, Any]:
        """What determines set ``name``'s bytes (not the image count: more images extend a set)."""
        from .scene.objectset import short_name

        objects = short_name(self.objects_set)  # recorded only when not the default set (earlier sets' arguments)
        return {"testset": name, "size": self.size, "seed": self.seed, "shadows": self.shadows,
                "realism": _jsonable(self.realism.arguments()), "generator_version": GENERATOR_VERSION,
                **({} if objects == "default" else {"objects_set": objects})}


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def image_rng(seed: int, set_number: int, index: int) -> np.random.Generator:
    """The one generator of image ``index`` of set number ``set_number`` (independent of all others)."""
    return np.random.default_rng([seed, set_number, index])


def image_id(index: int) -> str:
    return f"img_{index:05d}"


# --- placement (pure numpy) ----------------------------------------------------------------------------


def place_for_set(pool, unseen: np.ndarray, spec: TestSetSpec, centre: np.ndarray, rng: np.random.Generator,
                  tries: int = 80, attempts: int = 10) -> list:
    """Objects for one image: ``spec.objects`` of them, at least one unseen variant (the others drawn with
    training objects :data:`TRAINING_WEIGHT` times as likely), in random order (largest first in the drawer
    without overlap).

    A draw is accepted when the unseen variant found a place, at least two objects did and, with overlap,
    one lies on another; otherwise the whole image is drawn again (up to ``attempts`` times, the last kept).
    """
    placed = []
    for _ in range(attempts):
        placed = _place_once(pool, unseen, spec, centre, rng, tries)
        stacked = any(p.position[2] > float(centre[2]) + 1e-9 for p in placed)
        if (any(p.slot in set(unseen.tolist()) for p in placed) and len(placed) >= min(2, spec.objects[0])
                and (stacked or not spec.overlap)):
            break
    return placed


def _place_once(pool, unseen: np.ndarray, spec: TestSetSpec, centre: np.ndarray, rng: np.random.Generator,
                tries: int) -> list:
    """One draw of :func:`place_for_set`.

    Without overlap, footprints (inflated by ``spec.min_gap``) are disjoint; with overlap, every object after
    the first is dropped onto an earlier one (its centre within the earlier's footprint) until at least one
    overlap exists, then half of them are, the rest anywhere; an object meeting others lies on the highest of
    them (as :func:`monitorgen.scene.placement.place_objects` stacks). In the drawer (``contain``) whole
    footprints stay on the floor. An object that finds no place in ``tries`` draws is left out.
    """
    from .scene.description import Placement
    from .scene.placement import draw_rest, footprint, rectangles_overlap

    lo, hi = spec.objects
    count = min(int(rng.integers(lo, hi + 1)), len(pool))  # a small object set: every object at most once
    first = int(rng.choice(unseen))
    rest = np.array([i for i in range(len(pool)) if i != first])
    # Beside the one unseen variant, a training object is TRAINING_WEIGHT times as likely as another variant.
    weight = np.where(np.isin(rest, unseen), 1.0, TRAINING_WEIGHT)
    slots = [first] + [int(s) for s in rng.choice(rest, size=count - 1, replace=False, p=weight / weight.sum())]
    slots = [slots[i] for i in rng.permutation(count)]
    if spec.surface.contain and not spec.overlap:
        # In the drawer, large objects first: placed last they rarely find room (the floor fills up with bottles).
        slots.sort(key=lambda i: -float(np.prod(pool[i].half_extent()[:2])))
    area = np.asarray(spec.surface.placement_half_extent, float)
    placed: list[tuple[Any, np.ndarray, float]] = []
    for slot in slots:
        asset = pool[slot]
        rest = draw_rest(asset, rng)  # as modelled: no draw (docs/objects.md)
        half = rest.half_xy
        drop = spec.overlap and placed and (not any(_overlaps(placed)) or rng.random() < 0.5)
        for _ in range(tries):
            yaw = float(rng.uniform(-np.pi, np.pi))
            if drop:
                _, rect, _ = placed[int(rng.integers(len(placed)))]
                w = rng.uniform(0.1, 0.9, size=4)
                xy = (w / w.sum()) @ rect  # a point inside the earlier footprint (a convex combination)
            else:
                xy = np.asarray(centre[:2], float) + rng.uniform(-1.0, 1.0, size=2) * area
            rect = footprint(xy, yaw, half + (0.0 if spec.overlap else spec.min_gap / 2))
            if spec.surface.contain and np.any(np.abs(rect - centre[:2]) > area):
                continue
            hits = [top for _, other, top in placed if rectangles_overlap(rect, other)]
            if hits and not spec.overlap:
                continue
            if drop and not hits:
                continue
            base = float(centre[2]) + (max(hits) + 0.001 if hits else 0.0)
            p = Placement(slot=slot, instance=len(placed) + 1, position=(float(xy[0]), float(xy[1]), base + rest.lift),
                          yaw=yaw, rest_quat=rest.quat, rest=rest.index)
            placed.append((p, rect, base - float(centre[2]) + rest.height))
            break
    return [p for p, _, _ in placed]


TRAINING_WEIGHT = 3.0
"""Draw weight of a training object against an unseen variant, for the objects after the guaranteed variant."""


def _overlaps(placed: list) -> list[bool]:
    """For each placed object, whether it lies on another (its base above the surface)."""
    base = min(p.position[2] for p, _, _ in placed)
    return [p.position[2] > base + 1e-6 for p, _, _ in placed]


# --- lights --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Lights:
    """One image's lighting: key light position and colour, fill strength, headlight ambient."""

    key_pos: tuple[float, float, float]
    key_diffuse: tuple[float, float, float]
    fill: float
    ambient: float

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


def sample_lights(surface: Surface, rng: np.random.Generator) -> Lights:
    """Room light over the table (key light anywhere above, warm to cool); dim light over the drawer from
    high above the cabinet side, slanted so the walls shade the floor."""
    warmth = rng.uniform(-1.0, 1.0)
    tint = np.array([1.0 + 0.08 * warmth, 1.0, 1.0 - 0.08 * warmth])
    if surface is DRAWER:
        az = rng.uniform(-0.9, 0.9) + np.pi / 2  # from +y (the cabinet) or its sides
        radius, height = rng.uniform(0.3, 0.7), rng.uniform(1.0, 1.5)
        strength, fill, ambient = rng.uniform(0.25, 0.5), rng.uniform(0.03, 0.12), rng.uniform(0.04, 0.12)
    else:
        # Mostly from beyond the table's centre (the arm stands at -y): its shadow falls off the frame.
        az = rng.uniform(0.1 * np.pi, 0.9 * np.pi) if rng.random() < 0.8 else rng.uniform(-np.pi, np.pi)
        radius, height = rng.uniform(0.2, 1.0), rng.uniform(1.2, 2.0)
        strength, fill, ambient = rng.uniform(0.4, 0.8), rng.uniform(0.1, 0.35), rng.uniform(0.1, 0.28)
    pos = (float(radius * np.cos(az)), float(radius * np.sin(az)), float(height))
    return Lights(pos, tuple(float(v) for v in np.clip(strength * tint, 0, 1)), float(fill), float(ambient))


# --- the renderer of one set ---------------------------------------------------------------------------


class SetRenderer:
    """The compiled scene, GL renderer and viewpoint sampler of one test set; :meth:`render` makes one image.

    Reusable outside the CLI (the tests and the benchmark call it). Creating one builds the model and the
    GL context (about a second).
    """

    PARK_Z = -2.0
    """Unplaced objects wait below the room's floor plane, where no view into the drawer can see them."""

    def __init__(self, spec: TestSetSpec, cfg: TestSetsConfig) -> None:
        from .gl import require_mujoco

        require_mujoco()
        from .refraction import Refractor
        from .render import SceneRenderer
        from .scene.surfaces import build_drawer_scene, build_tabletop_scene

        self.spec, self.cfg = spec, cfg
        pool = cfg.object_set().testsets_pool()
        build = build_drawer_scene if spec.surface is DRAWER else build_tabletop_scene
        self.scene = build(pool, image_size=cfg.size)
        self.unseen = np.array([i for i, a in enumerate(pool) if a.unseen])
        self.data = self.scene.make_data()
        self.renderer = SceneRenderer(self.scene, cfg.size, cfg.size, shadows=cfg.shadows)
        self.refractor = Refractor(self.scene) if cfg.realism.refraction else None
        vcfg = ViewpointConfig(distance=spec.distance, elevation=spec.elevation, require_full_screen=False)
        self.viewpoints = surface_viewpoints(self.scene, vcfg, cfg.size, cfg.size,
                                            np.asarray(spec.surface.frame_half_extent), spec.target_jitter)
        m = self.scene.model
        import mujoco

        self._key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "key")
        self._fill = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "fill")
        self._wall_materials = [i for i in (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, n)
                                            for n in ("wall", "rim", "front")) if i >= 0]

    def close(self) -> None:
        self.renderer.close()

    def plan(self, index: int) -> dict[str, Any]:
        from .realism import CameraSettings, sample_camera_settings
        from .scene.surfaces import surface_texture

        spec, cfg = self.spec, self.cfg
        scene_rng, look_rng, noise_rng = image_rng(cfg.seed, spec.number, index).spawn(3)
        placements = place_for_set(self.scene.pool, self.unseen, spec, self.scene.screen.centre, scene_rng)
        if placements:
            self.viewpoints.target = np.mean([p.position for p in placements], axis=0)
        view = self.viewpoints.sample(scene_rng)
        kind = spec.surface.kinds[int(look_rng.integers(len(spec.surface.kinds)))]
        texture = surface_texture(kind, self.scene.screen.texture_shape[0], look_rng)
        lights = sample_lights(spec.surface, look_rng)
        walls = look_rng.uniform(0.3, 0.75) * np.array([1.0, *look_rng.uniform(0.85, 1.0, 2)])
        realism = cfg.realism.enabled
        settings = sample_camera_settings(cfg.realism, look_rng) if realism else CameraSettings.identity()
        return {"index": index, "placements": placements, "view": view, "surface": kind, "texture": texture,
                "lights": lights, "walls": walls, "settings": settings, "noise_rng": noise_rng}

    def _pose(self, joint_angles: np.ndarray, placements: list) -> None:
        import mujoco

        scene, data = self.scene, self.data
        scene.pose_scene(data, joint_angles, placements)
        placed = {p.slot for p in placements}
        for slot, mocap in enumerate(scene.slot_mocap):
            if slot not in placed:
                data.mocap_pos[mocap] = (slot * 0.3 - 1.0, 0.0, self.PARK_Z)
        mujoco.mj_kinematics(scene.model, data)
        mujoco.mj_camlight(scene.model, data)

    def _light(self, lights: Lights, walls: np.ndarray) -> None:
        m = self.scene.model
        centre = self.scene.screen.centre
        pos = np.array(lights.key_pos) + np.array([centre[0], centre[1], 0.0])
        m.light_pos[self._key] = pos
        m.light_dir[self._key] = (centre - pos) / np.linalg.norm(centre - pos)
        m.light_diffuse[self._key] = lights.key_diffuse
        m.light_diffuse[self._fill] = (lights.fill,) * 3
        m.vis.headlight.ambient[:] = lights.ambient
        m.vis.headlight.diffuse[:] = lights.ambient * 0.8
        for k, mat in enumerate(self._wall_materials):
            m.mat_rgba[mat, :3] = np.clip(walls * (1.0 + 0.15 * k), 0, 1)

    def render(self, index: int) -> dict[str, Any]:
        """Image ``index``: the developed RGB, the label map and the record (objects with their measures)."""
        from .ground_truth import render_ground_truth
        from .realism import apply_camera
        from .render import intrinsics, world_T_camera

        plan = self.plan(index)
        scene, r = self.scene, self.renderer
        placements, view = plan["placements"], plan["view"]
        self._light(plan["lights"], plan["walls"])
        self._pose(view.joint_angles, placements)
        r.set_screen_texture(plan["texture"])
        r.update(self.data)
        rgb = r.rgb()
        refraction = None
        if self.refractor is not None:
            rgb, refraction = self.refractor.refract_view(r, self.data, scene.pool, plan["texture"], rgb)
        gt, _ = render_ground_truth(r, self.data, scene, placements)
        objects = self._measure(placements, gt, view.joint_angles)
        settings = plan["settings"]
        if self.cfg.realism.enabled:
            rgb = apply_camera(rgb, settings, plan["noise_rng"])
        size = self.cfg.size
        record = {
            "pose": image_id(index), "frame": 0, "index": index, "surface": plan["surface"],
            "objects": objects,
            "overlapping": any(o["occluded_share"] > OCCLUDED_SHARE for o in objects),
            "out_of_frame": any(o["touches_border"] for o in objects),
            "unseen": sum(o["unseen"] for o in objects),
            "camera": {"K": intrinsics(scene.model, scene.camera_id, size, size).tolist(),
                       "world_T_camera": world_T_camera(self.data, scene.camera_id).tolist(),
                       "width": size, "height": size},
            "joint_angles": [float(q) for q in view.joint_angles],
            "viewpoint": {"distance": view.distance, "elevation_deg": float(np.rad2deg(view.elevation)),
                          "azimuth_deg": float(np.rad2deg(view.azimuth)), "roll_deg": float(np.rad2deg(view.roll)),
                          "attempts": view.attempts},
            "lights": plan["lights"].to_json(),
            "camera_settings": settings.to_json(),
            **({} if refraction is None else {"refraction": refraction}),
        }
        return {"rgb": rgb, "labels": gt, "record": record}

    def _measure(self, placements: list, gt: L.LabelMap, joint_angles: np.ndarray) -> list[dict[str, Any]]:
        """Per object: visible pixels (its instance in the labels), its unoccluded footprint (a segmentation
        render with the other objects parked), the occluded share, and whether it touches the image border."""
        scene, r = self.scene, self.renderer
        border = np.zeros(gt.instance.shape, bool)
        border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
        out = []
        for p in placements:
            asset = scene.pool[p.slot]
            self._pose(joint_angles, [p])
            r.update(self.data)
            alone = scene.labels.slot[r.segmentation() + 1] == p.slot
            mine = gt.instance == p.instance
            footprint_px, visible = int(alone.sum()), int(mine.sum())
            out.append({
                "class": asset.class_name, "class_id": asset.class_id, "instance": p.instance,
                "asset": asset.name, "unseen": asset.unseen,
                "position": list(p.position), "yaw": p.yaw,
                **({"quat_wxyz": list(p.quat_wxyz), "rest": p.rest} if asset.rest != "modelled" else {}),
                "on_top": bool(p.position[2] > scene.screen.centre[2] + 1e-6),
                "visible_px": visible, "footprint_px": footprint_px,
                "occluded_share": float(1.0 - visible / footprint_px) if footprint_px else 0.0,
                "touches_border": bool((mine & border).any()),
                "seal_px": int(((gt.part == L.SEAL) & mine).sum()) if asset.has_parts else 0,
            })
        self._pose(joint_angles, placements)
        return out


OCCLUDED_SHARE = 0.05
"""An object counts as overlapped when more than this share of its unoccluded footprint is hidden."""


def surface_viewpoints(scene, cfg: ViewpointConfig, height: int, width: int, frame_half_extent: np.ndarray,
                       target_jitter: float):
    """The capture's viewpoint sampler (:class:`monitorgen.viewpoints.ViewpointSampler`: mink IK, arm out of
    frame) with another candidate: the camera looks at a point up to ``target_jitter`` (x, y) from its
    ``target`` (set before :meth:`sample`: the objects' centroid, so they are in view while the ones far from
    it are cut by the frame), and the frame's four corners must meet the surface plane within
    ``frame_half_extent`` of the centre (the table; the drawer up to its rim). Defined here, not at import,
    because importing the viewpoints loads MuJoCo (whose GL backend is checked first)."""
    from .viewpoints import ViewpointSampler, cap_position, frame_on_screen, look_at

    class SurfaceViewpoints(ViewpointSampler):
        def candidate(self, rng):
            c, centre = self.cfg, self.scene.screen.centre
            aim = np.array([*self.target[:2], centre[2]])
            for k in range(FRAME_TRIES):
                # Objects near a wall may leave no frame around them: slide the aim towards the centre,
                # where every distance in range fits (the last tries look at the centre itself).
                aim_k = centre + (aim - centre) * max(0.0, 1.0 - 2.0 * k / FRAME_TRIES)
                distance = rng.uniform(*c.distance)
                elevation = np.deg2rad(rng.uniform(*c.elevation))
                azimuth = np.deg2rad(rng.uniform(*c.azimuth))
                roll = np.deg2rad(rng.uniform(-c.roll_jitter, c.roll_jitter)) + (np.pi if rng.random() < 0.5 else 0.0)
                target = aim_k + np.r_[rng.uniform(-target_jitter, target_jitter, 2), 0.0]
                position = cap_position(target, distance, elevation, azimuth)
                rotation = look_at(position, target, roll)
                if frame_on_screen(position, rotation, self.fovy, self.height, self.width, centre,
                                   frame_half_extent, 0.0):
                    return distance, elevation, azimuth, roll, position, rotation
            raise MonitorgenError(f"no view keeps the frame on the surface in {FRAME_TRIES} tries")

    sampler = SurfaceViewpoints(scene, cfg, height, width)
    sampler.target = np.asarray(scene.screen.centre, float)
    return sampler


FRAME_TRIES = 200


# --- writing -------------------------------------------------------------------------------------------


def _header(spec: TestSetSpec, cfg: TestSetsConfig, taxonomy: Taxonomy) -> dict[str, Any]:
    return D.testset_header(taxonomy, testset=spec.name, scene=spec.surface.name, overlap=spec.overlap,
                            description=spec.description, arguments=cfg.arguments(spec.name), seed=cfg.seed,
                            labels_source="simulator (exact); the drawer's walls, rim, front panel and cabinet are void"
                            ) | {"object_set": cfg.object_set().record()}  # name, file and sha256 (docs/objects.md)


def write_image_files(folder: Path, result: dict[str, Any]) -> dict[str, Any]:
    """Write one image's files (atomically each), then its record last; returns the dataset.json entry."""
    rec = result["record"]
    stem = rec["pose"]
    pan_rgb, segments = D.panoptic_png(result["labels"])
    label_bytes = D.encode_labels(result["labels"], folder / "labels" / f"{stem}.png")  # <= 255 instances
    atomic_write_bytes(folder / "images" / f"{stem}.png", encode_image(result["rgb"]))
    atomic_write_bytes(folder / "labels" / f"{stem}.png", label_bytes)
    atomic_write_bytes(folder / "panoptic" / f"{stem}.png", encode_image(pan_rgb))
    h, w = result["labels"].semantic.shape
    entry = {"file": f"images/{stem}.png", "label": f"labels/{stem}.png", "panoptic": f"panoptic/{stem}.png",
             **rec, "split": "test", "width": int(w), "height": int(h), "segments_info": segments}
    write_json(folder / "records" / f"{stem}.json", entry)
    return entry


def complete_images(folder: Path, images: int) -> dict[int, dict[str, Any]]:
    """Entries of the images whose record exists and whose files are all in place."""
    done = {}
    for i in range(images):
        path = folder / "records" / f"{image_id(i)}.json"
        if not path.is_file():
            continue
        try:
            entry = read_json(path)
        except MonitorgenError:
            continue
        if all((folder / entry[k]).is_file() for k in ("file", "label", "panoptic")):
            done[i] = entry
    return done


def write_indexes(folder: Path, spec: TestSetSpec, cfg: TestSetsConfig, done: dict[int, dict[str, Any]],
                  taxonomy: Taxonomy | None = None) -> None:
    """dataset.json (complete images only, in index order), panoptic.json, panoptic_parts.json and the toolkit's
    specs (:func:`monitorgen.formats.dataset.write_testset_indexes`), with the object set's ``taxonomy``."""
    tax = taxonomy or cfg.object_set().taxonomy
    entries = [done[i] | {"id": k} for k, i in enumerate(sorted(done))]
    D.write_testset_indexes(folder, tax, _header(spec, cfg, tax), entries, summarise(entries),
                            f"monitorgen test set {spec.name}: {spec.description}", VERSION)


def summarise(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The set's make-up: objects per image, and the shares of images with an overlap, an object out of
    frame, an unseen variant, and of objects overlapped, out of frame, unseen."""
    objects = [o for e in entries for o in e["objects"]]
    n, m = max(len(entries), 1), max(len(objects), 1)
    return {
        "images": len(entries),
        "objects_per_image": len(objects) / n,
        "images_with_overlap": sum(e["overlapping"] for e in entries) / n,
        "images_with_out_of_frame": sum(e["out_of_frame"] for e in entries) / n,
        "images_with_unseen": sum(e["unseen"] > 0 for e in entries) / n,
        "objects_overlapped": sum(o["occluded_share"] > OCCLUDED_SHARE for o in objects) / m,
        "objects_out_of_frame": sum(o["touches_border"] for o in objects) / m,
        "objects_unseen": sum(o["unseen"] for o in objects) / m,
        "objects_invisible": sum(o["visible_px"] == 0 for o in objects) / m,
    }


def write_root_index(out: Path, cfg: TestSetsConfig, summaries: dict[str, dict[str, Any]]) -> None:
    """DIR/testsets.json: every set written into DIR so far (earlier runs' sets kept)."""
    path = out / "testsets.json"
    sets = {s["name"]: s for s in (read_json(path).get("sets", []) if path.is_file() else [])}
    for name, summary in summaries.items():
        spec = SETS[name]
        sets[name] = {"name": name, "path": name, "scene": spec.surface.name, "overlap": spec.overlap,
                      "description": spec.description, "images": summary["images"],
                      "arguments": cfg.arguments(name)}
    write_json(path, {"format": TESTSETS_FORMAT, "version": VERSION,
                      "sets": [sets[k] for k in sorted(sets)]})


@dataclass
class SetSummary:
    name: str
    images_total: int
    images_rendered: int
    seconds: float
    summary: dict[str, Any]


def run_testsets(cfg: TestSetsConfig) -> list[SetSummary]:
    """Make (or complete) every requested set; see the module docstring. All checks run before writing."""
    from tqdm import tqdm

    cfg.validate()
    out = Path(cfg.out)
    results = []
    for name in cfg.sets:
        spec = SETS[name]
        renderer = SetRenderer(spec, cfg)  # GL and scene files checked before this set writes anything
        try:
            folder = out / name
            folder.mkdir(parents=True, exist_ok=True)
            for stale in folder.glob("*/.*.tmp"):
                stale.unlink()  # a file in flight when the last run was killed (io.atomic_write_bytes' temp name)
            done = complete_images(folder, cfg.images)
            write_indexes(folder, spec, cfg, done)  # the fingerprint is on disk before the first image
            todo = [i for i in range(cfg.images) if i not in done]
            t0 = time.perf_counter()
            with tqdm(total=cfg.images, initial=len(done), desc=name, unit="img", file=sys.stderr,
                      disable=not cfg.progress, dynamic_ncols=True) as bar:
                for i in todo:
                    done[i] = write_image_files(folder, renderer.render(i))
                    write_indexes(folder, spec, cfg, done)
                    bar.update(1)
            seconds = time.perf_counter() - t0
        finally:
            renderer.close()
        entries = [done[i] for i in sorted(done)]
        results.append(SetSummary(name, cfg.images, len(todo), seconds, summarise(entries)))
    # Written once every requested set is complete, so that its presence means "done" (make's file target).
    write_root_index(out, cfg, {r.name: r.summary for r in results})
    return results


def write_sheet(root: Path, out: Path, per_set: int = 2, tile: int = 200) -> Path:
    """A contact sheet of ``per_set`` images of every set under ``root``: image, classes, instances, parts
    (docs/testsets_preview.jpg is ``python -m monitorgen.testsets out/testsets --out docs/testsets_preview.jpg``)."""
    from .io import read_image, write_image
    from .sheet import contact_sheet

    root = Path(root)
    index = read_json(root / "testsets.json")
    tiles = []
    for entry in index["sets"]:
        meta = read_json(root / entry["path"] / "dataset.json")
        for im in meta["images"][:per_set]:
            rgb = read_image(root / entry["path"] / im["file"])
            lm = L.LabelMap.read(root / entry["path"] / im["label"])
            occluded = sum(o["occluded_share"] > OCCLUDED_SHARE for o in im["objects"])
            tiles += [(f"{entry['name']} {im['pose']} {im['surface']}", rgb),
                      ("classes", L.overlay(rgb, lm, "semantic")),
                      (f"instances ({int(lm.instance.max())}, {occluded} overlapped)", L.overlay(rgb, lm, "instance")),
                      ("parts", L.overlay(rgb, lm, "part", alpha=0.65))]
    write_image(out, contact_sheet(tiles, columns=8, tile=tile), jpeg_quality=85)
    return Path(out)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Contact sheet of a test-sets root (monitorgen testsets --out ROOT).")
    parser.add_argument("root", type=Path)
    parser.add_argument("--out", type=Path, default=Path("testsets_preview.jpg"))
    parser.add_argument("--per-set", type=int, default=2)
    args = parser.parse_args()
    print(write_sheet(args.root, args.out, args.per_set))
