"""The renderer of one test set: the compiled tabletop or drawer scene, its GL renderer and viewpoint
sampler; :meth:`SetRenderer.render` makes image ``i`` of the set from its own generator (the plan: objects,
view, surface texture, lights, camera settings), composes its exact ground truth
(:func:`monitorgen.ground_truth.render_ground_truth`), applies the camera's realism and, when asked, the
refraction (:mod:`monitorgen.refraction`), and measures each object's occlusion and whether it leaves the frame.

Owns the test sets' viewpoint candidate (:class:`SurfaceViewpoints`: the objects' centroid in view, the frame
on the surface). Writes nothing: :mod:`monitorgen.testsets.writer` does.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .. import labels as L
from ..config import ViewpointConfig
from ..errors import MonitorgenError
from ..gl import require_mujoco
from ..ground_truth import render_ground_truth
from ..realism import CameraSettings, apply_camera, sample_camera_settings
from ..refraction import Refractor
from ..render import SceneRenderer, intrinsics, world_T_camera
from ..scene.surfaces import DRAWER, build_drawer_scene, build_tabletop_scene, surface_texture
from ..viewpoints import ViewpointSampler, cap_position, frame_on_screen, look_at
from .config import OCCLUDED_SHARE, TestSetsConfig, TestSetSpec, image_id, image_rng
from .lights import Lights, sample_lights
from .placement import place_for_set

FRAME_TRIES = 200
"""Views a candidate tries before it gives up (the last ones aim at the surface's centre)."""


class SetRenderer:
    """The compiled scene, GL renderer and viewpoint sampler of one test set; :meth:`render` makes one image.

    Reusable outside the CLI (the tests and the benchmark call it). Creating one builds the model and the
    GL context (about a second).
    """

    PARK_Z = -2.0
    """Unplaced objects wait below the room's floor plane, where no view into the drawer can see them."""

    def __init__(self, spec: TestSetSpec, cfg: TestSetsConfig) -> None:
        require_mujoco()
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
        self._key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "key")
        self._fill = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "fill")
        self._wall_materials = [i for i in (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, n)
                                            for n in ("wall", "rim", "front")) if i >= 0]

    def close(self) -> None:
        self.renderer.close()

    def plan(self, index: int) -> dict[str, Any]:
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


class SurfaceViewpoints(ViewpointSampler):
    """The capture's viewpoint sampler with the test sets' candidate (see :func:`surface_viewpoints`)."""

    def __init__(self, scene, cfg: ViewpointConfig, height: int, width: int, frame_half_extent: np.ndarray,
                 target_jitter: float) -> None:
        super().__init__(scene, cfg, height, width)
        self.frame_half_extent, self.target_jitter = frame_half_extent, target_jitter
        self.target = np.asarray(scene.screen.centre, float)

    def candidate(self, rng):
        c, centre = self.cfg, self.scene.screen.centre
        target_jitter, frame_half_extent = self.target_jitter, self.frame_half_extent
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


def surface_viewpoints(scene, cfg: ViewpointConfig, height: int, width: int, frame_half_extent: np.ndarray,
                       target_jitter: float) -> SurfaceViewpoints:
    """The capture's viewpoint sampler (:class:`monitorgen.viewpoints.ViewpointSampler`: mink IK, arm out of
    frame) with another candidate: the camera looks at a point up to ``target_jitter`` (x, y) from its
    ``target`` (set before :meth:`sample`: the objects' centroid, so they are in view while the ones far from
    it are cut by the frame), and the frame's four corners must meet the surface plane within
    ``frame_half_extent`` of the centre (the table; the drawer up to its rim)."""
    return SurfaceViewpoints(scene, cfg, height, width, frame_half_extent, target_jitter)
