"""Sun geometry and shadows baked into the ground texture.

The scene and the sun are static, so the shadows that objects cast on the ground
are computed once per scene: every object triangle is projected along the sun
direction onto the ground plane and the projections are rasterised (OpenCV) into a
shadow mask.  This is exact for shadows on the ground layer (most of what a
down-looking camera sees) and costs nothing per frame; shadows that objects cast on
other objects are left to the renderer's shadow map (``--shadows map``).

The sun is the scene's condition's (:class:`~swarmgen.config.ConditionSpec`): a
:class:`GroundBake` keeps the unlit ground paint and the shadow casters, so
:func:`relight` re-bakes the same geometry under another condition without building
the scene again (the result is the same as building it under that condition).  A
condition whose sun casts no hard shadows (``sun_shadows: false``, overcast) bakes none.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from .textures import GroundMap


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector from the scene towards the sun; azimuth clockwise from north (+y)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def ground_shadow_mask(triangles: np.ndarray, sun_dir: np.ndarray, ground: GroundMap,
                       plane_z: float = 0.1, terrain=None) -> np.ndarray:
    """Fraction of sun blocked at each ground texel.

    triangles : (T, 3, 3) float64 world corners of every shadow-casting triangle
    sun_dir   : (3,) unit vector towards the sun (z > 0)
    terrain   : None (the ground is the plane z = plane_z) or a
                :class:`~swarmgen.scene.terrain.Terrain`: corners are then projected
                onto the surface z = h(x, y) + plane_z (h sampled every metre and
                interpolated; fixed-point iteration on the distance along -sun, which
                converges where slope * cot(sun elevation) < 1)
    Returns (H, W) float32 in [0, 1] (1 = full shadow), slightly blurred (penumbra).
    """
    t = (triangles[..., 2] - plane_z) / sun_dir[2]  # distance along -sun to the plane
    if terrain is not None:
        if hasattr(terrain, "sampled"):
            terrain = terrain.sampled(1.0)  # millimetres off, and fast at every caster corner
        z = triangles[..., 2]
        t = (z - plane_z - terrain.height(triangles[..., :2])) / sun_dir[2]
        for _ in range(4):
            xy = triangles[..., :2] - t[..., None] * sun_dir[:2]
            t = np.maximum((z - plane_z - terrain.height(xy)) / sun_dir[2], 0.0)
    xy = triangles[..., :2] - t[..., None] * sun_dir[:2]
    px = np.round(ground.to_px(xy) * 16).astype(np.int32)  # 4 fractional bits
    mask = np.zeros(ground.shape, np.uint8)
    # one call per triangle: cv2.fillPoly over many polygons uses an even-odd rule,
    # which would cancel overlapping triangles
    for tri in px:
        cv2.fillConvexPoly(mask, tri, 255, lineType=cv2.LINE_8, shift=4)
    soft = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), sigmaX=0.8)
    return np.clip(soft, 0, 1)


@dataclasses.dataclass(frozen=True, eq=False)
class GroundBake:
    """What baking needs, kept so a scene can be relit (see the module doc).

    ground  : the painted ground map (unlit, float RGB 0..255; never modified here)
    casters : (T, 3, 3) float64 world corners of every triangle that casts a baked shadow
    terrain : the ground's height field (scene.terrain.Terrain) or None when flat
    """

    ground: GroundMap
    casters: np.ndarray
    terrain: object = None

    def shadowed(self, condition) -> np.ndarray:
        """(H, W, 3) uint8 ground texture with the shadows of ``condition``'s sun.

        In shadow only the ambient term remains, per colour channel c:
        factor_c = 1 - shadow * direct_c / (direct_c + ambient_c), with
        direct_c = sun_intensity * sun_color_c * sun_z and ambient_c = ambient * ambient_color_c.
        """
        img = self.ground.img
        if not condition.sun_shadows or condition.sun_intensity == 0:
            return np.clip(img, 0, 255).astype(np.uint8)
        sun = sun_direction(condition.sun_azimuth, condition.sun_elevation)
        shadow = ground_shadow_mask(self.casters, sun, self.ground, terrain=self.terrain)
        lit = condition.sun_intensity * np.asarray(condition.sun_color, float) * sun[2]
        ambient = condition.ambient * np.asarray(condition.ambient_color, float)
        ratio = lit / (lit + ambient)
        # one float64 scalar per channel, as the grey (single-factor) bake computed it
        factor = np.stack([1.0 - shadow * ratio[c] for c in range(3)], axis=-1)
        return np.clip(img * factor.astype(np.float32), 0, 255).astype(np.uint8)


def relight(scene, condition):
    """``scene`` (a :class:`~swarmgen.scene.Scene`) under ``condition``: the same parts
    and albedo textures, the condition's sun direction and re-baked ground shadows."""
    if scene.condition == condition:
        return scene
    if scene.bake is None:
        raise ValueError("relight: this scene keeps no GroundBake; build it under the condition instead")
    return dataclasses.replace(scene, condition=condition,
                               sun_direction=sun_direction(condition.sun_azimuth, condition.sun_elevation),
                               shadowed_textures={"ground": scene.bake.shadowed(condition)})
