"""MuJoCo backend: the scene compiled to an MjSpec model, rendered offscreen.

One geom per scene part (in :func:`draw_order`), all static in the world body,
collisions off.  Each view takes two passes sharing one
``mjv_updateScene``:

1. RGB through a multisampled context (anti-aliased colour);
2. segmentation (``mjRND_SEGMENT | mjRND_IDCOLOR``: flat colour = scene-geom index)
   through a context with multisampling OFF, reading colour and depth together, so
   ids are never blended at borders and depth is sampled at the pixel centre;
   :func:`.decode.decode_ids` maps colours to parts (unknown codes: nothing hit).

Depth is read with ``mjDEPTH_ZEROFAR`` (reversed z: near -> 1, far -> 0) and converted
to metres: z = near * far / (d * (far - near) + near).  MuJoCo's offscreen depth buffer
is 32-bit float (``GL_FRAMEBUFFER_ATTACHMENT_COMPONENT_TYPE`` = ``GL_FLOAT``, 32 bits,
queried on both contexts here), and the read-back values are not on a 2^-24 grid, so
reversed z is rasterised, not just remapped on read: float steps shrink with d, so the
depth step is ~2^-24 * z (0.01 mm at 200 m) at every distance.  (pyrender's buffer is
24-bit fixed point, where reversed z would gain nothing: steps of z^2 / (near * 2^24),
5 mm at 200 m with near = 0.5 m; see :mod:`.pyrender_backend`.)
"""

from __future__ import annotations

import numpy as np

from ..config import CameraConfig
from ..scene import Scene
from .decode import decode_ids, focal_length
from .gl import preload_bundled_llvm
from .atmosphere import atmosphere_for
from .view import View, make_view


def _flip_uv(uv: np.ndarray) -> np.ndarray:
    # MuJoCo stores texture rows top-first but samples texcoord v downwards from row 0
    return np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)


def build_model(scene: Scene, camera: CameraConfig, shadows: str = "baked", msaa: int = 0):
    """Compile ``scene`` into an ``MjModel`` with one fixed camera named ``cam``."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = "swarmgen_scene"
    vis = spec.visual
    vis.headlight.active = 0
    vis.quality.shadowsize = 4096 if shadows == "map" else 0
    vis.quality.offsamples = msaa
    vis.global_.offwidth = camera.width
    vis.global_.offheight = camera.height
    vis.map.znear = camera.near
    vis.map.zfar = camera.far
    spec.stat.extent = 1.0  # znear/zfar are multiples of the extent: make them metres
    spec.stat.center = [0, 0, 0]

    for name in scene.textures:
        img = np.ascontiguousarray(scene.texture(name, shadows))
        tex = spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=img.shape[1], height=img.shape[0], nchannel=3)
        tex.data = img.tobytes()
        mat = spec.add_material(name=name, specular=0.0, shininess=0.0, reflectance=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    cond = scene.condition  # sun, ambient and sky of the scene's condition
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=list(cond.sky_top), rgb2=list(cond.sky_bottom), width=256, height=256)

    for i in draw_order(scene):
        part = scene.parts[i]
        mesh = spec.add_mesh(name=f"m{i}")
        mesh.uservert = part.vertices.astype(np.float32).ravel()
        mesh.userface = part.faces.astype(np.int32).ravel()
        mesh.usertexcoord = _flip_uv(part.uv).astype(np.float32).ravel()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        spec.worldbody.add_geom(name=f"g{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"m{i}",
                                material=part.texture, contype=0, conaffinity=0, group=0)

    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             pos=(scene.sun_direction * 500).tolist(),
                             dir=(-scene.sun_direction).tolist(),
                             castshadow=shadows == "map" and cond.sun_shadows,
                             diffuse=[cond.sun_intensity * c for c in cond.sun_color],
                             ambient=[cond.ambient * c for c in cond.ambient_color],
                             specular=[0, 0, 0])
    vfov = 2 * np.degrees(np.arctan(camera.height / 2 / focal_length(camera)))
    spec.worldbody.add_camera(name="cam", fovy=vfov)
    return spec.compile()


def draw_order(scene: Scene) -> np.ndarray:
    """Part indices from the highest top to the lowest.

    Geoms are drawn in model order.  Drawing tall objects first and the stacked ground
    layers from the top down lets early depth testing reject hidden ground fragments
    before they are textured (llvmpipe spends most of an RGB pass texturing).
    """
    top = np.array([p.vertices[:, 2].max() for p in scene.parts])
    return np.argsort(-top, kind="stable")


class MujocoRenderer:
    """Renders :class:`View` records of one scene with ``mujoco`` (see module doc)."""

    def __init__(self, scene: Scene, camera: CameraConfig, shadows: str = "baked", msaa: int = 0):
        preload_bundled_llvm()  # before GL loads Mesa's LLVM (see swarmgen.render.gl)
        import mujoco

        self._mj = mujoco
        self.camera = camera
        self.model = m = build_model(scene, camera, shadows, msaa)
        self.data = mujoco.MjData(m)
        mujoco.mj_forward(m, self.data)  # needed before update_scene (else black)
        self._gl = mujoco.GLContext(camera.width, camera.height)
        self._gl.make_current()
        self._ctx_rgb = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        m.vis.quality.offsamples = 0
        self._ctx_seg = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        self._ctx_seg.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        for ctx in (self._ctx_rgb, self._ctx_seg):
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        self._scn = mujoco.MjvScene(m, maxgeom=m.ngeom + 100)
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = 0
        self._rect = mujoco.MjrRect(0, 0, camera.width, camera.height)
        h, w = camera.height, camera.width
        self._rgb = np.empty((h, w, 3), np.uint8)
        self._idc = np.empty((h, w, 3), np.uint8)
        self._depth = np.empty((h, w), np.float32)
        order = draw_order(scene)  # model geom g is part order[g]
        self._class_of_part = np.array([scene.parts[i].class_id for i in order], np.uint8)
        self._instance_of_part = np.array([scene.parts[i].instance_id for i in order], np.uint16)
        self._lut = None
        self._atmosphere = atmosphere_for(scene.condition, camera)  # None in clear air
        # moving vehicles: their geoms' world poses at t = 0 (MuJoCo re-centres mesh
        # geoms, so a part's motion is composed with the compiled geom pose)
        self._traffic = scene.traffic if len(scene.moving_parts) else None
        if self._traffic is not None:
            geom_of_part = np.argsort(order)
            self._moving_geoms = geom_of_part[scene.moving_parts]
            self._xpos0 = self.data.geom_xpos[self._moving_geoms].copy()  # (M, 3)
            self._xmat0 = self.data.geom_xmat[self._moving_geoms].reshape(-1, 3, 3).copy()

    def _scene_lut(self) -> np.ndarray:
        """Id code (scene-geom index + 1; 0 = background) -> part index, -1 for the
        background and non-part geoms; the scene is static, so the order of
        ``scn.geoms`` is the same every frame."""
        mj = self._mj
        scn = self._scn
        lut = np.full(scn.ngeom + 1, -1, np.int64)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mj.mjtObj.mjOBJ_GEOM:
                lut[i + 1] = g.objid
        return lut

    def render(self, world_from_camera: np.ndarray, time: float = 0.0) -> View:
        self.draw(world_from_camera, time)
        return self._decode()

    def pose_traffic(self, time: float) -> None:
        """Move the moving vehicles' geoms to their poses at ``time`` seconds."""
        D = self._traffic.deltas([time])[0]  # (M, 4, 4)
        R = D[:, :3, :3]
        self.data.geom_xmat[self._moving_geoms] = (R @ self._xmat0).reshape(-1, 9)
        self.data.geom_xpos[self._moving_geoms] = np.einsum("mij,mj->mi", R, self._xpos0) + D[:, :3, 3]

    def draw(self, world_from_camera: np.ndarray, time: float = 0.0) -> None:
        """The GL work of one view (both passes and read-back), without decoding;
        ``bench/render.py`` times it as the raw rasteriser cost.  ``time`` (seconds)
        poses the moving vehicles."""
        mj, m, d = self._mj, self.model, self.data
        if self._traffic is not None:
            self.pose_traffic(time)
        R = np.asarray(world_from_camera, float)[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # CV -> GL axes
        d.cam_xpos[0] = world_from_camera[:3, 3]
        d.cam_xmat[0] = R.ravel()
        self._gl.make_current()  # cheap (~10 us); keeps several live renderers safe
        mj.mjv_updateScene(m, d, self._opt, None, self._cam, mj.mjtCatBit.mjCAT_ALL, self._scn)
        if self._lut is None or len(self._lut) != self._scn.ngeom + 1:
            self._lut = self._scene_lut()
        flags = self._scn.flags
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = 0
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = 0
        # each context has its own offscreen framebuffer; bind it before drawing
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx_rgb)
        mj.mjr_render(self._rect, self._scn, self._ctx_rgb)
        mj.mjr_readPixels(self._rgb, None, self._rect, self._ctx_rgb)
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = 1
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx_seg)
        mj.mjr_render(self._rect, self._scn, self._ctx_seg)
        mj.mjr_readPixels(self._idc, self._depth, self._rect, self._ctx_seg)

    def _decode(self) -> View:
        c = self.camera
        part = decode_ids(self._idc[::-1], self._lut)  # GL rows are bottom-first
        dz = self._depth[::-1]
        depth = c.near * c.far / (dz * (c.far - c.near) + c.near)
        return make_view(self._rgb[::-1].copy(), part, depth, c.far, self._instance_of_part, self._class_of_part,
                         atmosphere=self._atmosphere)

    def close(self) -> None:
        self._gl.make_current()  # free our GL objects in our context, not another backend's
        for ctx in (self._ctx_rgb, self._ctx_seg):
            ctx.free()
        self._gl.free()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
