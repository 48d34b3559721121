"""Screen-space refraction: the background seen through a transparent object, bent by Snell's law.

MuJoCo blends a transparent geom over what lies behind it but never bends the light, so a bag's fluid or a
bottle's wall leaves the screen's pattern behind it in place; a real one shifts and magnifies it. This module
moves each transparent pixel's lookup of the background surface (the capture's screen, the test sets' table
or drawer floor: the scene's textured ``screen`` geom) to where the refracted ray meets it, and composites.
It is the realism option ``RealismConfig.refraction`` (``--refraction``), off by default.

Owns the optics (below), the per-pose refraction field (:class:`Refractor`: one film-hidden segmentation pass
on the renderer it is given, everything else from the depth and segmentation the caller has rendered), the
screen's texture map (world point -> texel, read from the compiled mesh) and the compositing of frames. Draws
nothing at random (same seed, same output); never touches the ground truth (segmentation, depth, labels).

Optics. A camera ray with unit direction ``d`` meets the front surface at ``P`` (the front depth,
back-projected), where the unit normal ``n`` faces the camera (``n . d < 0``; from the depth's gradients).
Snell's law ``sin(theta_i) = N sin(theta_t)`` (air, index 1, into a medium of index ``N``) in vector form,
with ``eta = 1 / N`` and ``cos(theta_i) = -n . d``::

    sin^2(theta_t) = eta^2 (1 - cos^2(theta_i))
    t = eta d + (eta cos(theta_i) - cos(theta_t)) n          (unit: the refracted direction)

The background is the plane through ``S0`` with unit normal ``m`` (facing the camera); ``P`` stands
``h = (P - S0) . m`` above it. The object is taken as filled with its medium down to the plane (it rests on
it: no second bend where it touches). The straight ray meets the plane at ``B``, the refracted one at ``Q``::

    B = P + h / (-d . m) d,      Q = P + h / (-t . m) t

For a slab of thickness ``h`` (``n = m``) the straight ray goes ``h tan(theta_i)`` sideways before the plane
and the refracted one ``h tan(theta_t)``, so the pattern seen moves by ``|B - Q| = h (tan(theta_i) -
tan(theta_t))`` towards the foot of ``P``; e.g. 1 cm of PVC (``N = 1.49``) seen at 25 degrees: ``theta_t =
16.5`` degrees, a 1.70 mm shift. In pixels, with focal length ``f`` and ``B`` at depth ``z``, about
``f |B - Q| / z`` (times the foreshortening of the plane): 2.0 px at 320 px (``f = 417``) from 0.35 m straight
above. A curved surface (a pillow's flank) tilts ``n`` and shifts more: the pattern is magnified or shrunk.
The shift is capped at ``h`` (a grazing normal at a silhouette would send the ray past the object's own
bottom).

Medium. The index of the front geom's material (``Look.refractive_index``: 1.33 fluid, 1.49 PVC, 1.57 PET);
a film (a bag's foil) defers to the geom of its own object behind it (the fluid): thin layers with parallel
faces do not change the direction inside the last one (``sin(theta_1) = N_2 sin(theta_2) = N_3
sin(theta_3)``).

Compositing. The renderer is linear in the screen's texture: the clean frame at pixel ``p`` is
``F(p) = F0(p) + G(p) S(B)``, with ``S`` the texture at the screen point ``B`` seen straight through ``p``
and ``G`` the gain by which the screen shows through (the layers' transmission times the screen's light).
Refraction replaces ``S(B)`` by ``S(Q)``::

    F'(p) = F(p) + G(p) (S(Q) - S(B))

``G`` is measured from two frames of the same view whose screens show flat pictures ``S_hi``, ``S_lo``:
``G = (F_hi - F_lo) / (S_hi - S_lo)`` per channel where ``|S_hi - S_lo| >= 64`` of 255, else the channel with
the largest difference (the capture's blue and black frames, rendered anyway; the test sets render a white
and a black one). Where an opaque part lies behind the film (a seal under its port film) ``G`` is 0 and
nothing moves; pixels not on a transparent object are never touched.

Limits: one refraction (a bottle's curved bottom and the air below it do not bend the ray again; its fluid,
hidden behind the wall in the segmentation, refracts as the wall's PET), the screen's light at ``Q`` taken as
at ``B``, the texture sampled bilinearly at full resolution (the GL samples mipmaps where the screen is
minified), and an opaque part the refracted ray would meet is not seen (the texture is).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import cv2
import mujoco
import numpy as np

from . import geometry
from .errors import MonitorgenError
from .render import geom_alpha, intrinsics, world_T_camera

_F32 = np.float32
MIN_CONTRAST = 64.0
"""Texture difference (of 255) between the two flat screens above which a channel measures its own gain."""
MIN_GAIN_CONTRAST = 16.0
"""Below this difference in every channel no gain is measured (the pixel is left as rendered)."""
NORMAL_SIGMA = 1.0
"""Gaussian smoothing of the depth normals, pixels (the pillows' meshes are faceted)."""
_REMAP_WIDTH = 1024
"""Points are sampled as rows of this many (cv2.remap takes maps under 32,767 wide)."""


# ------------------------------------------------------------------------------------------------------
# the screen's texture map
# ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScreenMap:
    """The textured background plane: ``(col, row) = texel @ (x, y, 1)`` for a world point on it (texel
    centres at whole numbers, repeating), the plane's point ``origin`` and unit normal ``normal`` (+z), and
    the textured extent ``centre`` +- ``half_size`` (x, y)."""

    texel: np.ndarray
    origin: np.ndarray
    normal: np.ndarray
    centre: np.ndarray
    half_size: np.ndarray

    def texels(self, points: np.ndarray) -> np.ndarray:
        """Texel coordinates (N x 2 float32, col row) of world points (N x 3) on the plane."""
        return (points[:, :2] @ self.texel[:, :2].T + self.texel[:, 2]).astype(_F32)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Which world points (N x 3) lie within the textured extent."""
        return np.all(np.abs(points[:, :2] - self.centre[:2]) <= self.half_size, axis=1)


def screen_map(model: mujoco.MjModel, screen) -> ScreenMap:
    """The :class:`ScreenMap` of a built scene's ``screen`` (:class:`~monitorgen.scene.builder.Screen`): the
    affine map from the compiled mesh's world vertices to their texture coordinates, fitted exactly (a
    textured plane whose texture is not affine in x, y is refused with one line)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # the screen is static: its pose does not depend on qpos
    g, mesh = screen.geom_id, int(model.geom_dataid[screen.geom_id])
    v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    t0 = int(model.mesh_texcoordadr[mesh])
    if t0 < 0:
        raise MonitorgenError("refraction: the scene's screen mesh has no texture coordinates")
    world = model.mesh_vert[v0: v0 + nv] @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
    corners = world[model.mesh_face[f0: f0 + nf].ravel()]
    uv = model.mesh_texcoord[t0 + model.mesh_facetexcoord[f0: f0 + nf].ravel()].astype(float)
    if np.ptp(corners[:, 2]) > 1e-6:
        raise MonitorgenError("refraction: the scene's screen is not a horizontal plane")
    design = np.column_stack([corners[:, :2], np.ones(len(corners))])
    coef, *_ = np.linalg.lstsq(design, uv, rcond=None)
    if np.abs(design @ coef - uv).max() > 1e-6:
        raise MonitorgenError("refraction: the screen's texture coordinates are not an affine map of its plane")
    h, w = screen.texture_shape[:2]
    texel = (coef * np.array([w, h])).T  # 2 x 3: texcoord (u, v) -> (u W, v H), row 0 at v = 0
    texel[:, 2] -= 0.5  # texel centres at whole numbers
    return ScreenMap(texel, corners[0].copy(), np.array([0.0, 0.0, 1.0]), np.asarray(screen.centre, float),
                     np.asarray(screen.half_size, float))


def index_table(model: mujoco.MjModel, pool: Sequence) -> np.ndarray:
    """Refractive index per geom, indexed by geom id + 1 (1.0 where no object's material): pool slot ``s``'s
    geoms are the builder's ``obj<s>/<name>`` (:func:`monitorgen.scene.builder.add_asset_geoms`)."""
    table = np.ones(model.ngeom + 1)
    for s, asset in enumerate(pool):
        for g in asset.geoms:
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{s}/{g.name}")
            if gid >= 0:
                table[gid + 1] = g.look.refractive_index
    return table


# ------------------------------------------------------------------------------------------------------
# the optics
# ------------------------------------------------------------------------------------------------------


def _norm(a: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis, kept as a length-1 axis."""
    return np.sqrt(np.einsum("...i,...i->...", a, a))[..., None]


def refract_directions(d: np.ndarray, n: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Refracted unit directions (N x 3) of unit rays ``d`` through unit normals ``n`` facing them (N x 3),
    from air into media of refractive ``index`` (N); the vector form of Snell's law in the module doc."""
    eta = (1.0 / index)[:, None]
    cos_i = np.clip(-np.einsum("ij,ij->i", n, d)[:, None], 0.0, 1.0)
    cos_t = np.sqrt(np.maximum(1.0 - eta**2 * (1.0 - cos_i**2), 0.0))
    return eta * d + (eta * cos_i - cos_t) * n


def _tangent(points: np.ndarray, region: np.ndarray, axis: int) -> np.ndarray:
    """Surface tangent along image ``axis`` (H x W x 3): the central difference where both neighbours lie in
    the pixel's region, the one-sided one where one does, 0 where none does (a region's edge is never crossed)."""
    if axis == 0:
        return _tangent(points.transpose(1, 0, 2), region.T, 1).transpose(1, 0, 2)
    same = (region[:, 1:] == region[:, :-1]).astype(points.dtype)
    step = (points[:, 1:] - points[:, :-1]) * same[..., None]
    total = np.zeros_like(points)
    total[:, :-1] += step
    total[:, 1:] += step
    count = np.zeros(region.shape, points.dtype)
    count[:, :-1] += same
    count[:, 1:] += same
    return total / np.maximum(count, 1)[..., None]


def surface_normals(points: np.ndarray, region: np.ndarray, sigma: float = NORMAL_SIGMA) -> np.ndarray:
    """Unit normals (H x W x 3) of the surface ``points`` (H x W x 3, camera frame), facing the camera, from
    its gradients within each ``region`` (H x W ints, e.g. the object slot), smoothed by a Gaussian of
    ``sigma`` pixels within each region >= 0 (a normalised convolution: pixels without a normal do not pull);
    where none can be found, the normal looks straight back along the ray."""
    n = -np.cross(_tangent(points, region, 1), _tangent(points, region, 0))
    length = _norm(n)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0).astype(_F32)
    if sigma > 0:
        n = _smooth_within(n, region, length[..., 0] > 0, sigma)
    ray = -points / np.maximum(_norm(points), 1e-12)
    n = np.where(_norm(n) > 1e-6, n, ray)
    n = n / _norm(n)
    return np.where(np.einsum("...i,...i->...", n, points)[..., None] > 0, -n, n)


def _smooth_within(n: np.ndarray, region: np.ndarray, known: np.ndarray, sigma: float) -> np.ndarray:
    """``n`` (H x W x 3) blurred by a Gaussian of ``sigma`` px within each region >= 0 separately, weighted by
    ``known`` (a normalised convolution on each region's bounding box); pixels of regions < 0 keep theirs."""
    out = n.copy()
    pad = int(np.ceil(3 * sigma))
    h, w = region.shape
    for r in np.unique(region[region >= 0]):
        ys, xs = np.nonzero(region == r)
        y0, y1, x0, x1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, h), max(xs.min() - pad, 0), \
            min(xs.max() + pad + 1, w)
        inside = region[y0:y1, x0:x1] == r
        weight = (inside & known[y0:y1, x0:x1]).astype(_F32)
        num = cv2.GaussianBlur(n[y0:y1, x0:x1] * weight[..., None], (0, 0), sigma)
        den = cv2.GaussianBlur(weight, (0, 0), sigma)
        smooth = num / np.maximum(den, 1e-6)[..., None]
        out[y0:y1, x0:x1][inside] = smooth[inside]
    return out


# ------------------------------------------------------------------------------------------------------
# the per-pose field and the compositing
# ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RefractionField:
    """Where a pose's transparent pixels look: ``rows``, ``cols`` (M) of the refracting pixels, the texel
    coordinates (M x 2, col row) of their straight (``straight``, ``B``) and refracted (``refracted``,
    ``Q``) screen points, and where ``Q`` projects in the image (``pixel``, M x 2, u v)."""

    rows: np.ndarray
    cols: np.ndarray
    straight: np.ndarray
    refracted: np.ndarray
    pixel: np.ndarray

    def summary(self) -> dict[str, Any]:
        """What a record keeps: refracting pixels and their image shift ``|pi(Q) - p|`` (mean, max, px)."""
        if len(self.rows) == 0:
            return {"pixels": 0, "shift_px_mean": 0.0, "shift_px_max": 0.0}
        shift = np.hypot(self.pixel[:, 0] - self.cols, self.pixel[:, 1] - self.rows)
        return {"pixels": int(len(self.rows)), "shift_px_mean": round(float(shift.mean()), 4),
                "shift_px_max": round(float(shift.max()), 4)}


def refraction_field(depth: np.ndarray, front: np.ndarray, behind: np.ndarray, tables: dict[str, np.ndarray],
                     K: np.ndarray, pose: np.ndarray, screen: ScreenMap) -> RefractionField:
    """The field of one view (module doc): ``depth`` (H x W metres, transparent geoms in it), ``front`` and
    ``behind`` (H x W geom ids; the normal and the film-hidden segmentation), ``tables`` per geom id + 1
    (``slot``, ``film``, ``alpha``, ``index``), ``K`` and the camera ``pose`` (world_T_camera, OpenCV)."""
    f, b = front + 1, behind + 1
    slot, film, alpha, index = tables["slot"], tables["film"], tables["alpha"], tables["index"]
    rows, cols = np.nonzero((slot[f] >= 0) & (alpha[f] < 1.0))
    if len(rows) == 0:
        empty = np.zeros((0, 2), _F32)
        return RefractionField(rows, cols, empty, empty, empty)
    # Normals on the objects' bounding box only (a tangent never crosses from an object to the screen).
    objects_rows, objects_cols = np.nonzero(slot[f] >= 0)
    y0, y1, x0, x1 = objects_rows.min(), objects_rows.max() + 1, objects_cols.min(), objects_cols.max() + 1
    vv, uu = np.mgrid[y0:y1, x0:x1].astype(_F32)
    points = geometry.back_project(uu, vv, depth[y0:y1, x0:x1].astype(_F32), K.astype(_F32))
    normals = surface_normals(points, slot[f][y0:y1, x0:x1])[rows - y0, cols - x0].astype(np.float64)
    P = points[rows - y0, cols - x0].astype(np.float64)
    fr, bh = f[rows, cols], b[rows, cols]
    medium = np.where(film[fr] & (slot[bh] == slot[fr]) & (alpha[bh] < 1.0), bh, fr)
    d = P / _norm(P)
    t = refract_directions(d, normals, index[medium])
    R, origin = pose[:3, :3], pose[:3, 3]
    m = screen.normal @ R  # the plane in the camera frame: normal R^T m, point R^T (S0 - o)
    s0 = (screen.origin - origin) @ R
    if np.dot(m, -s0) < 0:
        m = -m
    height = (P - s0) @ m
    dm, tm = d @ m, t @ m
    ok = (height > 1e-6) & (dm < -1e-3) & (tm < -1e-3)
    B = P + (height / -np.where(ok, dm, -1.0))[:, None] * d
    Q = P + (height / -np.where(ok, tm, -1.0))[:, None] * t
    shift = Q - B
    Q = B + shift * np.minimum(1.0, height[:, None] / np.maximum(_norm(shift), 1e-12))  # the cap at h
    Bw, Qw = B @ R.T + origin, Q @ R.T + origin
    ok &= screen.inside(Bw) & screen.inside(Qw)
    pixel, _ = geometry.pinhole(Q[ok], K)
    return RefractionField(rows[ok], cols[ok], screen.texels(Bw[ok]), screen.texels(Qw[ok]),
                           pixel.astype(_F32))


def sample(texture: np.ndarray, texels: np.ndarray) -> np.ndarray:
    """Bilinear samples (M x 3 float32) of a texture (H x W x 3) at texel coordinates (M x 2, col row),
    repeating across its edges as the GL's texture does."""
    m = len(texels)
    if m == 0:
        return np.zeros((0, 3), _F32)
    rows = -(-m // _REMAP_WIDTH)
    grid = np.zeros((rows * _REMAP_WIDTH, 2), _F32)
    grid[:m] = texels
    grid = grid.reshape(rows, _REMAP_WIDTH, 2)
    out = cv2.remap(np.ascontiguousarray(texture), grid[..., 0], grid[..., 1], cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1, 3)[:m].astype(_F32)


def screen_gain(field: RefractionField, hi_frame: np.ndarray, lo_frame: np.ndarray, hi_texture: np.ndarray,
                lo_texture: np.ndarray) -> np.ndarray:
    """``G`` (M x 3) of the field's pixels from two clean frames of the same view whose screens show the
    flat textures ``hi_texture`` and ``lo_texture`` (module doc); 0 where they differ by too little."""
    at = (field.rows, field.cols)
    df = hi_frame[at].astype(_F32) - lo_frame[at].astype(_F32)
    ds = sample(hi_texture, field.straight) - sample(lo_texture, field.straight)
    best = np.argmax(np.abs(ds), axis=1)
    k = np.arange(len(best))
    ds_best = ds[k, best]
    usable = np.abs(ds_best) >= MIN_GAIN_CONTRAST
    g_best = np.where(usable, df[k, best] / np.where(usable, ds_best, 1.0), 0.0)
    own = np.abs(ds) >= MIN_CONTRAST
    gain = np.where(own, df / np.where(own, ds, 1.0), g_best[:, None])
    return np.clip(gain, 0.0, 2.0).astype(_F32)


def refract(frame: np.ndarray, texture: np.ndarray, field: RefractionField, gain: np.ndarray) -> np.ndarray:
    """A clean frame (H x W x 3 uint8) whose screen showed ``texture``, with the field's pixels looking at
    their refracted screen points: ``F + G (S(Q) - S(B))``, rounded; a new array."""
    out = frame.copy()
    if len(field.rows) == 0:
        return out
    at = (field.rows, field.cols)
    moved = frame[at].astype(_F32) + gain * (sample(texture, field.refracted) - sample(texture, field.straight))
    out[at] = np.clip(np.rint(moved), 0, 255).astype(np.uint8)
    return out


class Refractor:
    """The refraction of one built scene (its screen map, once), driven per view through a renderer with
    the :class:`~monitorgen.render.SceneRenderer` passes (``update(data, hide_films=...)``, ``segmentation``).

    :meth:`field` costs one segmentation pass (films hidden; skipped when no film is in front) and leaves the
    renderer updated as ``update(data)``; :meth:`apply` composites every frame of a view whose frames include
    two flat screens (the capture's blue and black); :meth:`refract_view` does all of it for a view of one
    frame (the test sets), rendering the two flat screens itself.
    """

    def __init__(self, scene) -> None:
        self.scene = scene
        self.screen = screen_map(scene.model, scene.screen)

    def field(self, renderer, data: mujoco.MjData, pool: Sequence, depth: np.ndarray,
              front: np.ndarray) -> RefractionField:
        """The field of the view ``renderer`` was updated with: ``depth`` and ``front`` its depth and
        segmentation (already rendered by the caller), ``pool`` the assets in the scene's slots."""
        scene, model = self.scene, self.scene.model
        labels = scene.labels
        tables = {"slot": labels.slot, "film": labels.film, "alpha": geom_alpha(model),
                  "index": index_table(model, pool)}
        if labels.film[front + 1].any():
            renderer.update(data, hide_films=True)
            behind = renderer.segmentation()
        else:
            behind = front
        renderer.update(data)
        size = depth.shape
        K = intrinsics(model, scene.camera_id, *size)
        return refraction_field(depth, front, behind, tables, K, world_T_camera(data, scene.camera_id),
                                self.screen)

    @staticmethod
    def apply(frames: dict[str, np.ndarray], textures: dict[str, np.ndarray], field: RefractionField,
              gain: np.ndarray) -> dict[str, np.ndarray]:
        """Every frame refracted with its own screen texture (same keys)."""
        return {k: refract(frame, textures[k], field, gain) for k, frame in frames.items()}

    def refract_view(self, renderer, data: mujoco.MjData, pool: Sequence, texture: np.ndarray,
                     frame: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """``frame``, the clean render of the view ``renderer`` was updated with (its screen showing
        ``texture``), refracted, and the field's summary. Costs a depth and a segmentation pass, the field's,
        and two RGB renders with a white and a black screen (none without a transparent pixel); the screen
        shows ``texture`` again after."""
        field = self.field(renderer, data, pool, renderer.depth(), renderer.segmentation())
        if len(field.rows):
            flat = [np.full(self.scene.screen.texture_shape, v, np.uint8) for v in (255, 0)]
            lit = []
            for t in flat:
                renderer.set_screen_texture(t)
                lit.append(renderer.rgb())
            renderer.set_screen_texture(texture)
            frame = refract(frame, texture, field, screen_gain(field, lit[0], lit[1], flat[0], flat[1]))
        return frame, field.summary()
