"""MuJoCo backend: the scene compiled to an MjSpec model, rendered offscreen.

One geom per scene part (in :func:`draw_order`), all static in the world body,
collisions off.  Each view takes two passes sharing one
``mjv_updateScene``:

1. RGB through a multisampled context (anti-aliased colour);
2. segmentation (``mjRND_SEGMENT | mjRND_IDCOLOR``: flat colour = scene-geom index)
   through a context with multisampling OFF, reading colour and depth together, so
   ids are never blended at borders and depth is sampled at the pixel centre;
   :func:`.decode.decode_ids` maps colours to parts (unknown codes: nothing hit).

Culling (``culling=True``, the default): after ``mjv_updateScene`` the scene's geom
records (``mjvScene.geoms``, a C array) are compacted to the geoms whose world
bounding box can reach the view's frustum (:mod:`.culling`; with a shadow map, the
box swept along the sun's rays), keeping their order, so both passes draw fewer
geoms and the same pixels: every array of a View is bit-identical with culling off
(tests/render/test_culling.py).  Each record keeps its ``segid`` (its index in the
full scene), so the id colours, and the table that decodes them, do not change.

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
from .atmosphere import atmosphere_for
from .culling import gl_frustum_planes, moved_boxes, part_boxes, visible
from .decode import decode_ids, focal_length
from .gl import preload_bundled_llvm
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
    if shadows == "map":
        vis.map.shadowclip = shadow_clip(scene)  # also a multiple of the extent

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

    cast = shadows == "map" and cond.sun_shadows
    ambient = [cond.ambient * c for c in cond.ambient_color]
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             pos=(scene.sun_direction * 500).tolist(),
                             dir=(-scene.sun_direction).tolist(),
                             castshadow=cast,
                             diffuse=[cond.sun_intensity * c for c in cond.sun_color],
                             ambient=[0.0, 0.0, 0.0] if cast else ambient,
                             specular=[0, 0, 0])
    if cast:
        # MuJoCo's shadow pass masks the whole contribution of a shadow-casting light,
        # its ambient term included (shadows came out black); the ambient goes on a
        # light of its own that casts none, so in shadow the ambient term remains, as
        # in the baked shadows (scene.lighting.GroundBake.shadowed).
        spec.worldbody.add_light(name="ambient", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                                 pos=(scene.sun_direction * 500).tolist(),
                                 dir=(-scene.sun_direction).tolist(), castshadow=False,
                                 diffuse=[0, 0, 0], ambient=ambient, specular=[0, 0, 0])
    vfov = 2 * np.degrees(np.arctan(camera.height / 2 / focal_length(camera)))
    spec.worldbody.add_camera(name="cam", fovy=vfov)
    return spec.compile()


def shadow_clip(scene: Scene) -> float:
    """Half-size (m) of the sun's shadow map that covers the whole map.

    MuJoCo draws a directional light's shadow map as an orthographic square of
    half-size ``stat.extent * map.shadowclip`` around the light's axis, which passes
    through the world origin here (the light sits at ``500 * sun_direction`` and points
    back along it).  It must hold every point of the map's box (``scene.bounds``; the
    far-field plane beyond it is left out: too big to shadow at any useful resolution)
    seen along the sun's rays: the largest distance of the box's corners from that
    axis, plus 1 m.  (With the old default, shadowclip 1 at extent 1, the map covered
    2 x 2 m around the origin: no shadow anywhere else.)  The 4096^2 map then has
    texels of ~2 * 311 m / 4096 = 15 cm on the default 440 m map.
    """
    (x0, y0, z0), (x1, y1, z1) = np.asarray(scene.bounds, float)
    corners = np.array(np.meshgrid([x0, x1], [y0, y1], [z0, z1], indexing="ij")).reshape(3, -1).T
    u = np.asarray(scene.sun_direction, float)
    u = u / np.linalg.norm(u)
    off_axis = corners - np.outer(corners @ u, u)
    return float(np.linalg.norm(off_axis, axis=1).max()) + 1.0


def draw_order(scene: Scene) -> np.ndarray:
    """Part indices from the highest top to the lowest.

    Geoms are drawn in model order.  Drawing tall objects first and the stacked ground
    layers from the top down lets early depth testing reject hidden ground fragments
    before they are textured (llvmpipe spends most of an RGB pass texturing).
    """
    top = np.array([p.vertices[:, 2].max() for p in scene.parts])
    return np.argsort(-top, kind="stable")


def geom_records(scn) -> np.ndarray | None:
    """A writable (maxgeom, stride) uint8 view of ``scn.geoms``' C array (``mjvGeom``
    records), or None when its layout is not the one this code checks.

    The bindings give no pointer to the array, but each ``MjvGeom`` wrapper's array
    fields are views into it: the stride is the distance between two records' ``size``
    fields, and ``size`` follows the ten ints of ``mjvGeom`` (type, dataid, objtype,
    objid, category, matid, texid, texuniform, texcoord, segid; mjvisualize.h).  The
    layout is verified against the wrappers' fields for every geom of the scene (call
    after ``mjv_updateScene``); the view lives as long as ``scn``.
    """
    import ctypes

    n = scn.ngeom
    if n < 2 or scn.maxgeom < 2:
        return None
    addr = [g.size.__array_interface__["data"][0] for g in (scn.geoms[0], scn.geoms[1])]
    stride, base = addr[1] - addr[0], addr[0] - 40
    if stride < 40 + 4 * (3 + 3 + 9):
        return None
    rec = np.ctypeslib.as_array((ctypes.c_uint8 * (scn.maxgeom * stride)).from_address(base))
    rec = rec.reshape(scn.maxgeom, stride)
    ints, floats = rec[:n, :40].view(np.int32), rec[:n, 40:100].view(np.float32)
    for i in range(n):
        g = scn.geoms[i]
        if (tuple(ints[i, [0, 1, 2, 3, 4, 5, 8, 9]]) != (g.type, g.dataid, g.objtype, g.objid, g.category,
                                                         g.matid, g.texcoord, g.segid)
                or not np.array_equal(floats[i, 3:6], g.pos) or not np.array_equal(floats[i, 6:15], g.mat.ravel())):
            return None
    return rec


class MujocoRenderer:
    """Renders :class:`View` records of one scene with ``mujoco`` (see module doc).

    ``culling`` (default True) draws only the geoms that can appear in the view (same
    arrays); :attr:`drawn` is the number of geoms the last view drew (both passes)."""

    def __init__(self, scene: Scene, camera: CameraConfig, shadows: str = "baked", msaa: int = 0,
                 culling: bool = True):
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
        self._code_tables = None  # (class, instance, hit) per id code (see _decode_into)
        self._code4 = np.zeros((h, w, 4), np.uint8)  # id colours + a zero byte: a uint32 code per pixel
        self._miss = np.empty((h, w), bool)
        self._far = np.empty((h, w), bool)
        self._atmosphere = atmosphere_for(scene.condition, camera)  # None in clear air
        # moving vehicles: their geoms' world poses at t = 0 (MuJoCo re-centres mesh
        # geoms, so a part's motion is composed with the compiled geom pose)
        self._traffic = scene.traffic if len(scene.moving_parts) else None
        if self._traffic is not None:
            geom_of_part = np.argsort(order)
            self._moving_geoms = geom_of_part[scene.moving_parts]
            self._xpos0 = self.data.geom_xpos[self._moving_geoms].copy()  # (M, 3)
            self._xmat0 = self.data.geom_xmat[self._moving_geoms].reshape(-1, 3, 3).copy()
        self.culling = bool(culling)
        self.drawn = m.ngeom
        self._records = None  # geom_records(self._scn), found on the first view
        self._full = None  # with culling: the frame's full geom records (see draw)
        self._full_time = None  # ... and the time they were posed at
        self._full_buf = None  # memory for _full, reused frame after frame
        self._scene_geoms = None  # (non-geom records, objids, model geom per record or -1)
        # model geom g's world box (float64, from the vertices GL draws); moving
        # vehicles' boxes at t = 0, moved with them per view
        self._box_c, self._box_h = part_boxes([scene.parts[i].vertices for i in order])
        self._boxes_posed = (self._box_c, self._box_h)
        self._light = self._light_axis = None
        self._light_pad = 0.0
        if shadows == "map" and scene.condition.sun_shadows:
            # a box's shadow can fall into the view: sweep it along the sun's rays;
            # MuJoCo's shadow map is an orthographic square of half-size shadowClip
            # around the ray through the light's position: only boxes reaching that
            # square's circumscribed cylinder cast; margin 4 texels + 5 cm
            clip = float(self._ctx_rgb.shadowClip)
            texel = 2.0 * clip / max(self._ctx_rgb.shadowSize, 1)
            self._light = -np.asarray(scene.sun_direction, float)
            self._light_axis = (self.data.light_xpos[0].copy(), np.sqrt(2.0) * clip)
            self._light_pad = 4 * texel + 0.05

    def _scene_lut(self) -> np.ndarray:
        """Id code (``segid`` + 1, where ``mjv_updateScene`` sets segid = the geom's
        index in the full scene; 0 = background) -> part index, -1 for the background
        and non-part geoms.  Built from the full scene (before culling); the scene is
        static, so its geoms and their segids are the same every frame."""
        mj = self._mj
        scn = self._scn
        segid = [scn.geoms[i].segid for i in range(scn.ngeom)]
        lut = np.full(max(max(segid, default=-1), scn.ngeom - 1) + 2, -1, np.int64)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mj.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                lut[g.segid + 1] = g.objid
        return lut

    def _cull(self) -> None:
        """Compact ``scn.geoms`` (just filled by ``mjv_updateScene``) to the geoms whose
        boxes can reach the frustum of the camera GL will draw with; order kept."""
        mj, scn = self._mj, self._scn
        n = scn.ngeom
        if self._records is None:
            self._records = geom_records(scn)
            if self._records is None:
                import warnings

                warnings.warn("mujoco: unexpected mjvGeom layout in this MuJoCo version; culling is off "
                              "(views are the same, drawn more slowly)", RuntimeWarning, stacklevel=3)
                self.culling = False
                return
        rec = self._records
        full = self._full if self._full is not None else rec[:n]  # the frame's full records
        cam = mj.mjv_averageCamera(scn.camera[0], scn.camera[1])
        if cam.orthographic or getattr(cam, "projection", 0) or np.any(getattr(cam, "distortion", 0)):
            rec[:n] = full
            return  # only plain perspective frustums are culled (not used by swarmgen)
        half = cam.frustum_width or 0.5 * self.camera.width / self.camera.height * (cam.frustum_top - cam.frustum_bottom)
        planes = gl_frustum_planes(cam.pos, cam.forward, cam.up, cam.frustum_center - half,
                                   cam.frustum_center + half, cam.frustum_bottom, cam.frustum_top,
                                   cam.frustum_near, cam.frustum_far)
        objid = full[:, :16].view(np.int32)[:, 3]  # type, dataid, objtype, objid
        if self._scene_geoms is None or len(self._scene_geoms[1]) != n or not np.array_equal(self._scene_geoms[1], objid):
            # the full scene's records (the same every view): which are model geoms
            objtype = full[:, :16].view(np.int32)[:, 2]
            is_geom = (objtype == int(mj.mjtObj.mjOBJ_GEOM)) & (objid >= 0) & (objid < len(self._box_c))
            self._scene_geoms = (np.flatnonzero(~is_geom), objid.copy(), np.where(is_geom, objid, -1))
        other, _, geom = self._scene_geoms
        vis = visible(planes, *self._boxes_posed, light=self._light,
                      light_axis=self._light_axis, light_pad=self._light_pad)
        keep = np.flatnonzero(vis[geom] & (geom >= 0))
        if len(other):
            keep = np.union1d(keep, other)
        if full is self._full:  # a separate copy: gather straight into the records
            np.take(full, keep, axis=0, out=rec[:len(keep)])
        else:
            rec[:len(keep)] = full[keep]
        scn.ngeom = len(keep)

    def render(self, world_from_camera: np.ndarray, time: float = 0.0) -> View:
        c = self.camera
        h, w = c.height, c.width
        out = (np.empty((h, w, 3), np.uint8), np.empty((h, w), np.float32), np.empty((h, w), np.uint8),
               np.empty((h, w), np.uint16))
        self.render_into(world_from_camera, time, *out)
        return View(*out)

    def render_into(self, world_from_camera: np.ndarray, time: float, rgb: np.ndarray, depth: np.ndarray,
                    segmentation: np.ndarray, instance: np.ndarray) -> None:
        """:meth:`render` into caller-owned arrays (:func:`.view.render_into`): the render
        job decodes each view straight into its shard's arrays, no View allocated."""
        self.draw(world_from_camera, time)
        self._decode_into(rgb, depth, segmentation, instance)

    def pose_traffic(self, time: float) -> None:
        """Move the moving vehicles' geoms to their poses at ``time`` seconds."""
        D = self._traffic.deltas([time])[0]  # (M, 4, 4)
        R = D[:, :3, :3]
        self.data.geom_xmat[self._moving_geoms] = (R @ self._xmat0).reshape(-1, 9)
        self.data.geom_xpos[self._moving_geoms] = np.einsum("mij,mj->mi", R, self._xpos0) + D[:, :3, 3]
        c, h = self._box_c.copy(), self._box_h.copy()
        g = self._moving_geoms
        c[g], h[g] = moved_boxes(self._box_c[g], self._box_h[g], D)
        self._boxes_posed = (c, h)

    def draw(self, world_from_camera: np.ndarray, time: float = 0.0) -> None:
        """The GL work of one view (both passes and read-back), without decoding;
        ``bench/render.py`` times it as the raw rasteriser cost.  ``time`` (seconds)
        poses the moving vehicles.

        Both passes are submitted before either is read back: each context has its own
        framebuffer, so Mesa rasterises the RGB pass in its threads while this thread
        submits the id pass (the same pixels as drawing and reading them in turn)."""
        self._update(world_from_camera, time)
        self._cull_view(time)
        self._submit("rgb")
        self._submit("seg")
        self._read("rgb")
        self._read("seg")

    def _update(self, world_from_camera: np.ndarray, time: float) -> None:
        """Pose the camera (and, once per frame time, the scene's geoms) for one view."""
        mj, m, d = self._mj, self.model, self.data
        # with culling, the scene's geoms are updated once per frame (time): the frame's
        # full records are kept and each view restores its culled subset from them after
        # moving only the camera (mjv_updateCamera, the camera part of mjv_updateScene;
        # the geoms and lights do not depend on the camera: build_model turns the
        # headlight, the one camera-bound light, off)
        same_frame = (self.culling and self._full is not None and self._full_time == time
                      and self._records is not None)
        if self._traffic is not None and not same_frame:
            self.pose_traffic(time)
        R = np.asarray(world_from_camera, float)[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # CV -> GL axes
        d.cam_xpos[0] = world_from_camera[:3, 3]
        d.cam_xmat[0] = R.ravel()
        self._gl.make_current()  # cheap (~10 us); keeps several live renderers safe
        if same_frame:
            self._scn.ngeom = len(self._full)
            mj.mjv_updateCamera(m, d, self._cam, self._scn)
        else:
            mj.mjv_updateScene(m, d, self._opt, None, self._cam, mj.mjtCatBit.mjCAT_ALL, self._scn)
            self._full = None
        if self._lut is None:
            self._lut = self._scene_lut()

    def _cull_view(self, time: float) -> None:
        """With :attr:`culling`, keep the full geom records of the frame at ``time`` (on
        its first view) and compact the scene to this view's; sets :attr:`drawn`."""
        if self.culling:
            if self._full is None and self._records is not None:
                n = self._scn.ngeom
                if self._full_buf is None or len(self._full_buf) < n:
                    self._full_buf = np.empty((n,) + self._records.shape[1:], np.uint8)
                self._full = self._full_buf[:n]
                np.copyto(self._full, self._records[:n])
                self._full_time = time
            self._cull()
        self.drawn = self._scn.ngeom

    def _submit(self, name: str) -> None:
        """Issue the draw calls of pass ``name`` ("rgb" or "seg", the id + depth pass)."""
        mj = self._mj
        seg = name == "seg"
        flags = self._scn.flags
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = seg
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = seg
        ctx = self._ctx_seg if seg else self._ctx_rgb
        # each context has its own offscreen framebuffer; bind it before drawing
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        mj.mjr_render(self._rect, self._scn, ctx)

    def _read(self, name: str) -> None:
        """Read pass ``name``'s pixels back (waits for its rasterisation)."""
        mj = self._mj
        ctx = self._ctx_seg if name == "seg" else self._ctx_rgb
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        if name == "seg":
            mj.mjr_readPixels(self._idc, self._depth, self._rect, ctx)
        else:
            mj.mjr_readPixels(self._rgb, None, self._rect, ctx)

    def _decode(self) -> View:
        """The last drawn view decoded the plain way (:func:`.decode.decode_ids`, then
        :func:`.view.make_view`): the reference that :meth:`_decode_into` equals
        (tests/render/test_decode_into.py)."""
        c = self.camera
        part = decode_ids(self._idc[::-1], self._lut)  # GL rows are bottom-first
        dz = self._depth[::-1]
        depth = c.near * c.far / (dz * (c.far - c.near) + c.near)
        return make_view(self._rgb[::-1].copy(), part, depth, c.far, self._instance_of_part, self._class_of_part,
                         atmosphere=self._atmosphere)

    def _decode_into(self, rgb: np.ndarray, depth: np.ndarray, seg: np.ndarray, inst: np.ndarray) -> None:
        """Decode the last drawn view into the given arrays, the values of :meth:`_decode`
        computed without temporaries: one table lookup per pixel (id code -> class,
        instance, hit; codes past the table clamp onto its final miss entry, as in
        decode_ids), depth in metres by the same float32 operations in place, and the
        misses (no part, or at the far plane) zeroed in all three.  Fresh temporaries of
        a view's size are what made decoding slow (each is new memory the kernel must
        fault in; ~4x the arithmetic here)."""
        c = self.camera
        if self._code_tables is None:
            part = np.append(np.asarray(self._lut, np.int64), -1)
            hit = part >= 0
            idx = np.where(hit, part, 0)
            self._code_tables = (np.where(hit, self._class_of_part[idx], 0).astype(np.uint8),
                                 np.where(hit, self._instance_of_part[idx], 0).astype(np.uint16), hit)
        cls, ins, hit = self._code_tables
        self._code4[..., :3] = self._idc
        code = self._code4.view(np.uint32)[..., 0]  # R | G << 8 | B << 16 (little-endian)
        if not np.little_endian:  # the view is native-endian: B | G << 8 | R << 16 ... there
            code = code.byteswap()
        np.minimum(code, len(hit) - 1, out=code)
        code = code[::-1]  # GL rows are bottom-first
        # z = near * far / (d * (far - near) + near): the same ufuncs and operands as _decode
        np.multiply(self._depth[::-1], c.far - c.near, out=depth)
        np.add(depth, c.near, out=depth)
        np.true_divide(c.near * c.far, depth, out=depth)
        miss, far = self._miss, self._far
        np.take(hit, code, out=miss)
        np.logical_not(miss, out=miss)
        np.greater_equal(depth, c.far * 0.9999, out=far)
        np.logical_or(miss, far, out=miss)
        np.take(cls, code, out=seg)
        np.take(ins, code, out=inst)
        np.copyto(seg, 0, where=miss)
        np.copyto(inst, 0, where=miss)
        np.copyto(depth, 0.0, where=miss)
        rgb[...] = self._rgb[::-1]
        if self._atmosphere is not None:
            rgb[...] = self._atmosphere(rgb, depth)

    def close(self) -> None:
        self._gl.make_current()  # free our GL objects in our context, not another backend's
        for ctx in (self._ctx_rgb, self._ctx_seg):
            ctx.free()
        self._gl.free()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
