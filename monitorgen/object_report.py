"""See an object set before capturing it (``monitorgen objects FILE [--sheet OUT.png]``): what the file holds,
in words, and each model rendered on the monitor with the simulator's exact labels.

Owns the summary (:func:`describe`: taxonomy with its ids, materials, models and families with their split,
geoms, meshes, materials, parts, rest poses and sizes) and the model sheet (:func:`render_sheet`: one row per
model, its first rest pose in the middle of the screen, seen straight down by the flange camera; the blue,
black and one textured frame, then its class and its parts from the ground truth). Everything else is the
capture's: the set is read by :func:`~monitorgen.scene.objectset.load_object_set` (the same checks, one line
per mistake), the scene compiled by :func:`~monitorgen.scene.builder.build_scene`, the arm posed by the
viewpoint IK, drawn by :class:`~monitorgen.render.SceneRenderer`, labelled by
:func:`~monitorgen.ground_truth.render_ground_truth`, laid out by :func:`~monitorgen.sheet.contact_sheet`.
Writes nothing but the sheet.

The camera's distance ``d`` above the screen makes the object's footprint (half-size ``h``, top at ``t``
above the screen) span ``fill`` of the frame: ``d = t + h / (fill tan(fovy / 2))``, moved out by 25 % steps
where the arm cannot reach it or would be in view.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import labels as L
from .capture import BLACK, BLUE, screen_crop
from .config import ViewpointConfig
from .errors import MonitorgenError
from .ground_truth import render_ground_truth
from .io import write_image
from .render import SceneRenderer
from .scene.builder import build_scene
from .scene.description import IDENTITY, GeomPart, ObjectAsset, Placement, SceneDescription
from .scene.objectset import ObjectSet
from .sheet import contact_sheet, legend_tile
from .taxonomy import Taxonomy
from .textures import texture_source
from .viewpoints import ViewpointSampler, cap_position, frame_on_screen, look_at

MM = 1000.0
ELEVATIONS = (65.0, 75.0, 90.0)
"""The sheet camera's elevations above the screen, degrees, lowest first: the capture's range (65-90), seen
from its low end where the frame stays on the screen, so that the sides of a standing object show."""


# ---- the summary --------------------------------------------------------------------------------------------


def _mm(values) -> str:
    return " x ".join(f"{MM * float(v):.1f}" for v in values) + " mm"


def _taxonomy_lines(tax: Taxonomy) -> list[str]:
    lines = [f"taxonomy {tax.name!r}: {tax.num_semantic} semantic ids (0 void), {tax.num_parts} part ids (0 none)"]
    for cid, name in enumerate(tax.semantic_classes):
        if cid == 0:
            continue
        if name in tax.stuff:
            lines.append(f"  {cid:3d} {name} (stuff)")
            continue
        parts = ", ".join(f"{tax.part_id(name, p)} {p}" for p in tax.parts_of_class(name))
        lines.append(f"  {cid:3d} {name} (thing)" + (f": parts {parts}" if parts else ": no parts"))
    return lines


def _material_name(geom: GeomPart, materials: tuple) -> str:
    drawn = "rgba " + " ".join(f"{v:.2f}" for v in geom.look.rgba)  # a family's drawn look has no name
    return next((n for n, look in materials if look == geom.look), drawn)


def _geom_line(g: GeomPart, tax: Taxonomy, materials: tuple) -> str:
    if g.mesh is not None:
        shape = f"mesh {g.mesh.source} ({len(g.mesh.vertices)} vertices, {len(g.mesh.faces)} faces)"
    else:
        shape = f"{g.kind} size {' '.join(f'{MM * s:.1f}' for s in g.size)} mm"
    part = f"part {g.part} {tax.part_name(g.part)}" if g.part else "no part"
    look = _material_name(g, materials)
    alpha = g.look.rgba[3]
    return (f"      {g.name}: {shape}; {look} (alpha {alpha:.2f}); {part}" + ("; film" if g.film else ""))


def _rest_lines(asset: ObjectAsset) -> list[str]:
    lo, hi = asset.bounds()
    lines = [f"    size {_mm(hi - lo)} (object frame x, y, z)"]
    indices = range(len(asset.rests)) if asset.rests else [-1]
    for i in indices:
        r = asset.rest_geometry(i)
        what = "as modelled" if i < 0 else f"rest {i}: quat (w, x, y, z) " + " ".join(f"{q:+.3f}" for q in r.quat)
        lines.append(f"    {what}; footprint {_mm(2 * r.half_xy)}, origin {round(MM * r.lift, 1) + 0.0:.1f} mm and top "
                     f"{MM * r.height:.1f} mm above the screen")
    return lines


def _model_lines(asset: ObjectAsset, copies: int | str, objects: ObjectSet) -> list[str]:
    rest = {"modelled": "as modelled", "faces": f"{len(asset.rests)} stated faces",
            "drop": f"{len(asset.rests)} physics drops"}[asset.rest]
    lines = [f"  {asset.name}: {asset.class_name}, {asset.split}, copies {copies}, rest {rest}"]
    lines += _rest_lines(asset)
    lines += [_geom_line(g, objects.taxonomy, objects.materials) for g in asset.geoms]
    return lines


def describe(objects: ObjectSet) -> list[str]:
    """The lines ``monitorgen objects`` prints: the set, its taxonomy, materials, models and families."""
    train = [m for m in objects.models if m.split == "train"]
    lines = [f"object set {objects.name!r} ({objects.path}, sha256 {objects.sha256[:12]})"
             + (f", extends {objects.base.name!r}" if objects.base is not None else "")]
    if objects.description:
        lines.append(f"  {objects.description}")
    lines += _taxonomy_lines(objects.taxonomy)
    lines.append(f"materials ({len(objects.materials)}):")
    for name, look in objects.materials:
        lines.append(f"  {name}: rgba {' '.join(f'{v:.2f}' for v in look.rgba)}, specular {look.specular:.2f}, "
                     f"shininess {look.shininess:.2f}, emission {look.emission:.2f}, "
                     f"refractive index {look.refractive_index:.2f}" + (" (transparent)" if look.transparent else ""))
    lines.append(f"models ({len(train)} train, {len(objects.models) - len(train)} test; a capture's pool has "
                 f"{len(objects.train_pool())} slots):")
    for asset, n in zip(objects.models, objects.copies):
        lines += _model_lines(asset, n, objects)
    if objects.families:
        lines.append(f"design families ({len(objects.families)}; their nominal design):")
        for family, n in zip(objects.families, objects.family_copies):
            lines.append(f"  family {family.name}: {len(family.params)} parameters, {len(family.looks)} drawn looks")
            lines += _model_lines(family.nominal().asset, n, objects)
    return lines


# ---- the sheet ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SheetConfig:
    """How the model sheet is drawn: render size (px, square), the seed of its one texture, shadows, and the
    share of the frame the object's footprint spans."""

    size: int = 240
    seed: int = 0
    shadows: bool = True
    fill: float = 0.8

    def __post_init__(self) -> None:
        if not 32 <= self.size <= 2048:
            raise MonitorgenError(f"--size must lie in 32..2048, got {self.size}")
        if not 0.1 <= self.fill <= 1.0:
            raise MonitorgenError(f"fill must lie in 0.1..1, got {self.fill}")


@dataclass
class ModelView:
    """One model's row: its frames (blue, black, textured), its ground truth, and the labels found in it."""

    name: str
    split: str
    class_name: str
    taxonomy: Taxonomy
    frames: dict[str, np.ndarray]
    ground_truth: L.LabelMap
    class_pixels: int = 0
    part_pixels: dict[str, int] = field(default_factory=dict)
    """Pixels per part name of the model's class (0: the part is not seen from above)."""
    distance: float = 0.0
    """The camera's distance from the object's middle, metres."""


def sheet_models(objects: ObjectSet) -> list[ObjectAsset]:
    """The sheet's rows: every model in file order (train and test), then each family's nominal design."""
    return list(objects.models) + [f.nominal().asset for f in objects.families]


def _view(sampler, asset: ObjectAsset, fill: float) -> tuple[np.ndarray, float]:
    """Arm joints putting the flange camera on the robot's side of the object (at the screen centre), looking
    at its middle from the lowest of :data:`ELEVATIONS` whose frame lies on the screen, its bounding sphere
    spanning ``fill`` of the frame (farther where the arm cannot reach or would be in view)."""
    scene = sampler.scene
    rest = asset.rest_geometry(0 if asset.rests else -1)
    target = scene.screen.centre + np.array([0.0, 0.0, rest.height / 2])
    radius = float(np.linalg.norm([*rest.half_xy, rest.height / 2]))
    distance = radius / (fill * np.tan(np.deg2rad(sampler.fovy) / 2))
    for _ in range(8):
        for elevation in ELEVATIONS:
            position = cap_position(target, distance, np.deg2rad(elevation), 0.0)
            rotation = look_at(position, target, 0.0)
            if not frame_on_screen(position, rotation, sampler.fovy, sampler.height, sampler.width,
                                   scene.screen.centre, scene.screen.half_size, sampler.cfg.screen_margin):
                continue
            q = sampler.ik.solve(position, rotation)
            if q is not None and not sampler.arm_in_frame(q):
                return q, distance
        distance *= 1.25
    raise MonitorgenError(f"model {asset.name!r}: no view of it on the screen that the arm reaches "
                          f"(last tried {distance / 1.25:.2f} m from it)")


def _placement(scene, slot: int, asset: ObjectAsset) -> Placement:
    rest = asset.rest_geometry(0 if asset.rests else -1)
    c = scene.screen.centre
    return Placement(slot, 1, (float(c[0]), float(c[1]), float(c[2]) + rest.lift), 0.0,
                     rest.quat if asset.rests else IDENTITY, rest.index)


def render_sheet(objects: ObjectSet, cfg: SheetConfig = SheetConfig()) -> list[ModelView]:
    """Each model of ``objects`` (:func:`sheet_models`) rendered alone on the monitor, with its ground truth."""
    pool = tuple(sheet_models(objects))
    description = SceneDescription(pool=pool, image_size=cfg.size)
    scene = build_scene(description)
    th, tw = description.texture_size
    name, image = texture_source(None, max(th, tw)).sample(np.random.default_rng(cfg.seed))
    textures = {"blue": np.broadcast_to(BLUE, (th, tw, 3)).copy(), "black": np.broadcast_to(BLACK, (th, tw, 3)).copy(),
                "texture " + name.split(":seed")[0].replace("generated:", ""): screen_crop(image, (th, tw))}
    sampler = ViewpointSampler(scene, ViewpointConfig(), cfg.size, cfg.size)
    data = scene.make_data()
    views = []
    with SceneRenderer(scene, cfg.size, cfg.size, shadows=cfg.shadows) as r:
        r.set_screen_emission(1.0)
        for slot, asset in enumerate(pool):
            joints, distance = _view(sampler, asset, cfg.fill)
            placement = _placement(scene, slot, asset)
            scene.pose_scene(data, joints, [placement])
            r.update(data)
            frames = {}
            for stem, texture in textures.items():
                r.set_screen_texture(texture)
                frames[stem] = r.rgb()
            gt, _ = render_ground_truth(r, data, scene, [placement])
            views.append(_model_view(asset, frames, gt, distance))
    return views


def _model_view(asset: ObjectAsset, frames: dict[str, np.ndarray], gt: L.LabelMap, distance: float) -> ModelView:
    tax = asset.taxonomy
    mine = gt.instance > 0
    parts = {p: int(np.count_nonzero(mine & (gt.part == tax.part_id(asset.class_name, p))))
             for p in tax.parts_of_class(asset.class_name)}
    return ModelView(asset.name, asset.split, asset.class_name, tax, frames, gt,
                     int(np.count_nonzero(mine & (gt.semantic == asset.class_id))), parts, distance)


def view_line(view: ModelView) -> str:
    """What the sheet shows of one model, in words: its class's and its parts' pixels (0: not seen)."""
    parts = ", ".join(f"{p} {n}" for p, n in view.part_pixels.items()) or "no parts"
    unseen = [p for p, n in view.part_pixels.items() if n == 0]
    return (f"  {view.name} ({view.split}): {view.class_name} {view.class_pixels} px; {parts}"
            + (f"; not seen from above: {', '.join(unseen)}" if unseen else "")
            + f" (camera {view.distance:.2f} m away)")


def sheet_tiles(views: list[ModelView], tile: int = 240) -> list[tuple[str, np.ndarray]]:
    """Six tiles per model: its three frames, its class and its parts over the blue frame, and their legend."""
    tiles = []
    for v in views:
        gt, tax = v.ground_truth, v.taxonomy
        stems = list(v.frames)
        tiles.append((v.name, v.frames[stems[0]]))
        tiles.append((f"{v.split} model; {stems[1]}", v.frames[stems[1]]))
        tiles += [(stem, v.frames[stem]) for stem in stems[2:]]
        things = L.LabelMap(np.where(gt.instance > 0, gt.semantic, 0).astype(np.uint8), gt.instance, gt.part)
        tiles.append(("class (ground truth)", L.overlay(v.frames["blue"], things, "semantic", alpha=0.6)))
        tiles.append(("parts (ground truth)", L.overlay(v.frames["blue"], gt, "part", alpha=0.65)))
        cid = tax.class_id(v.class_name)
        entries = [(f"{cid} {v.class_name}", L.id_colours(L.SEMANTIC_COLOURS, cid)[cid])]
        for part, n in v.part_pixels.items():
            pid = tax.part_id(v.class_name, part)
            entries.append((f"{pid} {part}" + ("" if n else " (unseen)"), L.id_colours(L.PART_COLOURS, pid)[pid]))
        tiles.append(("legend", legend_tile(entries, tile)))
    return tiles


def write_sheet(objects: ObjectSet, out: Path, cfg: SheetConfig = SheetConfig()) -> list[ModelView]:
    """Render the sheet of ``objects`` into ``out`` (.png or .jpg); returns the rows."""
    out = Path(out)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise MonitorgenError(f"{out}: the sheet is written as .png or .jpg")
    views = render_sheet(objects, cfg)
    tile = max(cfg.size, 240)
    write_image(out, contact_sheet(sheet_tiles(views, tile), columns=6, tile=tile))
    return views


__all__ = ["ModelView", "SheetConfig", "describe", "render_sheet", "sheet_models", "sheet_tiles", "view_line",
           "write_sheet"]
