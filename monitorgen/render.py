"""The renderer: one offscreen GL context per capture process, drawing a :class:`~.scene.builder.BuiltScene`
from the flange camera as RGB (shadows, multisample anti-aliasing), segmentation (geom id per pixel) and
depth (metres along the optical axis).

Owns the GL side: backend errors, the screen texture swap (write ``model.tex_data``, then
``mjr_uploadTexture``: the model is never recompiled), the per-pose screen emission. Must not sample
anything (no randomness here) nor know about labels beyond geom ids; camera realism is applied by the
capture on the images this returns.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator, Self

import mujoco
import numpy as np

from . import geometry
from .errors import MonitorgenError
from .gl import GL_LIBRARIES, gl_error_message  # noqa: F401  (re-exported: the GL error lives in .gl)
from .scene.builder import CELL_GROUP, FILM_GROUP, OBJECT_GROUP, ARM_GROUP, BuiltScene


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer``; a missing GL backend becomes a one-line :class:`MonitorgenError`."""
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError:
        raise
    except Exception as e:  # ImportError from PyOpenGL, RuntimeError/GLError from EGL or OSMesa
        raise MonitorgenError(gl_error_message(e)) from None


def scene_option(groups: tuple[int, ...]) -> mujoco.MjvOption:
    """Drawing options that show the geoms of ``groups`` only, and no sites."""
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    for group in groups:
        opt.geomgroup[group] = 1
    opt.sitegroup[:] = 0
    return opt


class RenderPasses:
    """The three passes of a ``mujoco.Renderer`` held as ``self._renderer``, shared by both renderers below,
    and its life: opened for a model at one image size (:meth:`_open`), closed by :meth:`close` or a ``with``."""

    def _open(self, model: mujoco.MjModel, height: int, width: int, shadows: bool) -> None:
        self.model = model
        self.height, self.width = height, width
        self._renderer = make_renderer(model, height, width)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def rgb(self) -> np.ndarray:
        """H x W x 3 uint8 of the current scene."""
        self._renderer.disable_depth_rendering()
        self._renderer.disable_segmentation_rendering()
        return self._renderer.render()

    def segmentation(self) -> np.ndarray:
        """H x W int32: the front-most geom id per pixel, -1 where no geom is drawn.

        Transparent geoms are drawn solid here (MuJoCo's segmentation pass ignores alpha).
        """
        self._renderer.enable_segmentation_rendering()
        seg = self._renderer.render()
        self._renderer.disable_segmentation_rendering()
        return np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1).astype(np.int32)

    def depth(self) -> np.ndarray:
        """H x W float32 metres along the optical axis (the z of OpenCV's camera frame)."""
        self._renderer.enable_depth_rendering()
        depth = self._renderer.render()
        self._renderer.disable_depth_rendering()
        return depth


class SceneRenderer(RenderPasses):
    """Renders one built scene at a fixed image size from its flange camera.

    Usage per pose: :meth:`set_screen_emission`, :meth:`update` (after the scene's kinematics), then for
    each frame :meth:`set_screen_texture` + :meth:`rgb`; :meth:`segmentation` and :meth:`depth` for the
    ground truth. ``shadows=False`` turns the shadow pass off (about 3x faster RGB).
    """

    def __init__(self, scene: BuiltScene, height: int, width: int, shadows: bool = True) -> None:
        self.scene = scene
        self._open(scene.model, height, width, shadows)
        solid = (CELL_GROUP, ARM_GROUP, OBJECT_GROUP)
        self._options = {False: scene_option(solid + (FILM_GROUP,)), True: scene_option(solid)}  # by hide_films
        self._texture_size = int(np.prod(scene.screen.texture_shape))
        self.reference_light = self._calibrate()
        """Ambient + diffuse light on the lit screen centre (see :meth:`set_screen_emission`)."""

    # --- screen ---------------------------------------------------------------------------------------
    def set_screen_texture(self, image: np.ndarray) -> None:
        """Show ``image`` (texture height x width x 3, uint8, row 0 = the screen's +y edge) on the screen."""
        screen = self.scene.screen
        if image.shape != screen.texture_shape or image.dtype != np.uint8:
            raise ValueError(f"screen texture must be {screen.texture_shape} uint8, got {image.shape} {image.dtype}")
        self.model.tex_data[screen.texture_adr: screen.texture_adr + self._texture_size] = image.reshape(-1)
        gl = self._renderer._gl_context
        if gl is not None:
            gl.make_current()
        mujoco.mjr_uploadTexture(self.model, self._renderer._mjr_context, screen.texture_id)

    def set_screen_emission(self, emission: float) -> None:
        """Make the screen's brightness ``emission + (1 - emission) * L(x) / L_ref``; effective at :meth:`update`.

        MuJoCo's fixed lighting colours a textured emissive surface as ``tex * rgba * (e' + L(x))``, where
        ``L(x)`` is the light falling on it (ambient + diffuse, shadowed) and ``e'`` the material emission,
        without clamping the sum before the texture multiplies it. A real screen emits its picture and
        reflects a little room light. Choosing ``rgba = (1 - emission) / L_ref`` and
        ``e' = emission * L_ref / (1 - emission)`` gives the brightness above: exactly the texture where the
        screen is lit as at its centre (``L_ref``, measured once by :meth:`_calibrate`), slightly darker in
        shadows and away from the key light. ``emission = 1`` shows the texture exactly everywhere.
        """
        if not 0.0 < emission <= 1.0:
            raise ValueError(f"screen emission must lie in (0, 1], got {emission}")
        # emission = 1 is the limit gain -> 0 (lights have no share); a tiny gain keeps the formula.
        gain = max(1.0 - emission, 1e-6) / self.reference_light
        m = self.scene.screen.material_id
        self.model.mat_rgba[m] = (gain, gain, gain, 1.0)
        self.model.mat_emission[m] = emission / gain

    def _calibrate(self) -> float:
        """Light ``L_ref`` reaching the screen centre, unshadowed, seen from straight above.

        Renders a uniform grey texture with emission 0 and white material from a free camera 0.4 m above
        the centre (the headlight then falls as in a top view) and reads the centre pixel: grey * L_ref.
        """
        m = self.scene.screen.material_id
        saved = self.model.mat_rgba[m].copy(), float(self.model.mat_emission[m])
        data = mujoco.MjData(self.model)
        self.scene.pose_scene(data, np.zeros(len(self.scene.arm_qpos_adr)), [])
        # Fold the arm out of the way: its shadow must not fall on the centre.
        data.qpos[self.scene.arm_qpos_adr] = (np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.scene.screen.centre
        camera.distance, camera.elevation, camera.azimuth = 0.4, -90.0, 90.0
        self.model.mat_rgba[m] = (1.0, 1.0, 1.0, 1.0)
        self.model.mat_emission[m] = 0.0
        grey = 100
        self.set_screen_texture(np.full(self.scene.screen.texture_shape, grey, np.uint8))
        self._renderer.update_scene(data, camera=camera, scene_option=self._options[False])
        shadows = bool(self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW])
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        image = self.rgb()
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        self.model.mat_rgba[m], self.model.mat_emission[m] = saved
        h, w = image.shape[:2]
        centre = image[h // 2 - 2: h // 2 + 3, w // 2 - 2: w // 2 + 3].astype(float).mean()
        if not 1.0 < centre < 254.0:
            raise RuntimeError(f"screen light calibration read {centre:.1f} (expected 1..254)")
        return centre / grey

    # --- drawing ----------------------------------------------------------------------------------------
    def update(self, data: mujoco.MjData, hide_films: bool = False) -> None:
        """Refresh the drawn geometry from ``data`` (poses, materials); ``hide_films`` drops group 3."""
        self._renderer.update_scene(data, camera=self.scene.camera_id, scene_option=self._options[hide_films])

    def depth_layers(self, data: mujoco.MjData, front_depth: np.ndarray, front_segmentation: np.ndarray,
                     alpha_of_geom: np.ndarray) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """Depth layers for the depth-sensor model (:class:`monitorgen.depth_sensor.DepthLayers`), front first.

        Layer 0 is the normal view (``front_*``, already rendered by the caller); layer 1 the view with films
        hidden (the same group-3 switch as the ground truth's film-hidden segmentation pass); layer 2 the first
        opaque surface: every transparent geom's alpha set to 0 (MuJoCo then leaves it out of every pass,
        depth included), rendered, and put back. Alphas per layer come from ``alpha_of_geom`` (index geom id
        + 1, see :func:`geom_alpha`); the last layer is opaque by construction. Leaves the scene as
        :meth:`update` with ``hide_films=False`` would.
        """
        self.update(data, hide_films=True)
        mid_depth, mid_seg = self.depth(), self.segmentation()
        try:
            with transparent_hidden(self.model, alpha_of_geom):
                self.update(data, hide_films=True)
                back_depth = self.depth()
        finally:
            self.update(data)
        alphas = (alpha_of_geom[front_segmentation + 1], alpha_of_geom[mid_seg + 1], np.ones_like(back_depth))
        return (front_depth, mid_depth, back_depth), alphas


def intrinsics(model: mujoco.MjModel, camera_id: int, height: int, width: int) -> np.ndarray:
    """The pinhole matrix K of a MuJoCo camera: :func:`monitorgen.geometry.intrinsics` of its vertical field
    of view ``cam_fovy`` (square pixels, principal point at the image centre)."""
    return geometry.intrinsics(float(model.cam_fovy[camera_id]), height, width)


def geom_alpha(model: mujoco.MjModel) -> np.ndarray:
    """Opacity per geom, indexed by geom id + 1 (row 0, "no geom", is 1): the material's alpha where the geom
    has a material (MuJoCo then draws the material's colour), else the geom's own."""
    matid = model.geom_matid
    alpha = np.where(matid >= 0, model.mat_rgba[np.maximum(matid, 0), 3], model.geom_rgba[:, 3])
    return np.concatenate([[1.0], alpha]).astype(np.float64)


# MuJoCo's camera frame has x right, y up and looks along -z; OpenCV's has y down and looks along +z.
MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


def world_T_camera(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """4 x 4 pose of the camera in the world, OpenCV convention (x right, y down, z forward)."""
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ MUJOCO_TO_OPENCV
    pose[:3, 3] = data.cam_xpos[camera_id]
    return pose


class CameraRenderer(RenderPasses):
    """A renderer for any compiled model and any of its cameras: RGB, segmentation (geom id per pixel, -1
    none) and depth (metres along the optical axis), drawing only the geom groups in ``groups``.

    The general entry point beside :class:`SceneRenderer` (which is bound to the capture cell's screen):
    the grasp cell uses it. ``update(data, camera, hidden=...)`` draws without the groups in ``hidden``
    (e.g. a bag's films, for the ground truth's film-hidden pass); ``camera`` is a camera id or name.
    """

    def __init__(self, model: mujoco.MjModel, height: int, width: int, groups: tuple[int, ...] = (0, 1, 2, 3),
                 shadows: bool = True) -> None:
        self.groups = tuple(groups)
        self._open(model, height, width, shadows)

    def update(self, data: mujoco.MjData, camera: int | str, hidden: tuple[int, ...] = ()) -> None:
        shown = tuple(group for group in self.groups if group not in hidden)
        self._renderer.update_scene(data, camera=camera, scene_option=scene_option(shown))


@contextmanager
def transparent_hidden(model: mujoco.MjModel, alpha_of_geom: np.ndarray) -> Iterator[None]:
    """Inside the block every transparent geom (``alpha_of_geom[g + 1] < 1``, see :func:`geom_alpha`) and its
    material have alpha 0, so MuJoCo leaves it out of every pass, depth included; the alphas are put back after."""
    saved_geom, saved_mat = model.geom_rgba[:, 3].copy(), model.mat_rgba[:, 3].copy()
    clear = alpha_of_geom[1:] < 1.0
    try:
        model.geom_rgba[clear, 3] = 0.0
        mats = model.geom_matid[clear]
        model.mat_rgba[mats[mats >= 0], 3] = 0.0
        yield
    finally:
        model.geom_rgba[:, 3], model.mat_rgba[:, 3] = saved_geom, saved_mat
