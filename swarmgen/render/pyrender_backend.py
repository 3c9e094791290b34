"""pyrender backend: the scene as three merged meshes, rendered offscreen by pyrender.

pyrender does Python work per node and per primitive, so the ~1500 scene parts are
merged: one textured mesh per scene texture ("atlas", "ground") for colour and one
id mesh for labels, each a single node.  Each view takes two passes through one
pyrender ``Renderer`` bound to one GL context (EGL or OSMesa, whichever
:func:`swarmgen.render.gl.configure` chose):

1. RGB: the textured meshes, flat-shaded (one normal per face), lit by a directional
   sun and ambient light, drawn into pyrender's multisampled framebuffer (``msaa``
   samples, default 4) and resolved by a blit (anti-aliased colour);
2. ids: the id mesh (per-vertex colour = part index + 1 in 24-bit RGB) drawn with
   ``RenderFlags.FLAT`` (no lighting, no textures) straight into the single-sample
   framebuffer, reading colour and depth together, so ids are never blended at
   borders and depth is sampled at the pixel centre; :func:`.decode.decode_ids`
   turns the colours back into part indices (unknown codes: nothing hit).

Faces are wound counter-clockwise seen from outside (the scene convention), so back
faces are culled in both passes (nearly halves the shading work; same pixels).
Depth is read from the 24-bit buffer of pass 2 and converted to metres:
z = 2 n f / (f + n - (2 d - 1) (f - n)); cleared pixels (d = 1) and z >= far are 0.

Patches to pyrender 0.1.45 (subclasses, nothing in pyrender is modified):

* pyrender renders offscreen only through ``OffscreenRenderer``, which on OSMesa skips
  framebuffers entirely (no MSAA) and on EGL always draws into the multisampled
  framebuffer, so depth and ids come from a resolved sample off the pixel centre.
  ``_Renderer`` always renders into pyrender's own framebuffer pair (both platforms
  support FBOs) and, for the id pass, draws into the single-sample one directly; it
  also re-allocates the multisampled buffers when ``msaa`` is not pyrender's fixed 4
  (clamped to the driver's ``GL_MAX_SAMPLES``), fits the sun's shadow map to the
  map's bounds (pyrender's spans every mesh, here a 6 km fields plane) and draws it
  once (pyrender redraws it every view; sun and scene are static), and its
  ``__del__`` does nothing (pyrender's frees GL objects in whatever context happens
  to be current).
* pyrender keys its shader cache by ``OpenGL.contextdata.getContext()``; on OSMesa
  PyOpenGL returns a new pointer object per call, so the cache never hits and every
  draw compiles and leaks a program (~3.7 MB per draw measured here).
  ``_ProgramCache`` drops the context from the key (one cache belongs to one
  renderer, which owns one context).
* EGL (``_EGLPlatform``): ``delete_context`` never calls ``eglTerminate`` (the display
  is shared with other contexts in the process, MuJoCo's, and terminating it would
  break them), and ``make_current`` re-binds the OpenGL API first (MuJoCo's
  ``GLContext`` calls ``eglReleaseThread``, which resets it to OpenGL ES).

Import shims (:func:`_import_pyrender`): ``np.infty`` (removed in NumPy 2, used by
pyrender at run time) is restored; networkx 2.2 (pyrender's scene graph) needs
``collections.Mapping`` & co., ``fractions.gcd`` and NumPy's removed type aliases
at import time only, so those are added for the import and removed afterwards.
"""

from __future__ import annotations

import functools
import os
import sys

import numpy as np

from ..config import CameraConfig
from ..scene import Scene
from .atmosphere import atmosphere_for
from .decode import decode_ids, focal_length, id_colors
from .gl import configure, preload_bundled_llvm
from .view import View, make_view

#: the sky is cleared to the condition's horizon colour, the middle of MuJoCo's
#: gradient skybox (``ConditionSpec.sky_horizon``; clear_noon: 0.70, 0.80, 0.925)
#: light scale fitted (least squares, 62 views of the default scene) so pyrender's
#: gamma-encoded output matches MuJoCo's on average; see :func:`sun_lighting`
LIGHT_GAIN = 0.875


def _import_pyrender():
    """Import pyrender under NumPy 2 / Python >= 3.10 (see the module docstring)."""
    if "pyrender" in sys.modules:
        return sys.modules["pyrender"]
    if "infty" not in np.__dict__:
        np.infty = np.inf  # pyrender.mesh uses it when computing bounds
    import collections
    import collections.abc
    import fractions
    import math

    shims = [(collections, name, getattr(collections.abc, name))
             for name in collections.abc.__all__]
    shims.append((fractions, "gcd", math.gcd))
    shims += [(np, name, value) for name, value in
              {"int": int, "float": float, "bool": bool, "object": object, "str": str,
               "complex": complex, "float_": np.float64, "complex_": np.complex128,
               "unicode_": np.str_, "string_": np.bytes_}.items()]
    if "networkx" not in sys.modules:
        # an earlier failed `import networkx` (trimesh tries it) leaves its submodules
        # behind; a fresh import would then miss attributes like `networkx.utils`
        for name in [m for m in sys.modules if m.startswith("networkx.")]:
            del sys.modules[name]
    added = [(mod, name) for mod, name, _ in shims if name not in vars(mod)]
    for mod, name, value in shims:
        if (mod, name) in added:
            setattr(mod, name, value)
    try:
        import pyrender
    finally:
        for mod, name in added:
            delattr(mod, name)
    return pyrender


def sun_lighting(condition, sun_direction: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """pyrender (ambient RGB, sun colour RGB, sun intensity) matching MuJoCo's brightness.

    MuJoCo shades in sRGB: out = tex * (ambient + intensity * n.l).  pyrender's PBR
    shader (metallic 0, roughness 1) works in linear light and gamma-encodes:
    out = (lin(tex) * (A + I * 0.96^2 / pi * n.l)) ^ (1 / 2.2) ~ tex * (...)^(1/2.2).
    Matching at n.l = 0 and at upward-facing ground (n.l = sun z) gives A and I; the
    gamma curve is concave, so mid n.l (walls, tree sides) and dark texels (the sRGB
    curve's linear toe) come out brighter, which :data:`LIGHT_GAIN` evens out.
    Coloured light (the condition's sun and ambient colours) is matched per channel;
    the sun's intensity is its brightest channel's, its colour the channels relative to it.
    """
    nl = max(float(sun_direction[2]), 0.05)
    k = 0.96 * 0.96 / np.pi
    amb, sun = [], []
    for c in range(3):
        a_c = condition.ambient * condition.ambient_color[c]
        i_c = condition.sun_intensity * condition.sun_color[c]
        ambient = a_c ** 2.2
        target = min(a_c + i_c * nl, 1.0) ** 2.2
        amb.append(LIGHT_GAIN * ambient)
        sun.append(LIGHT_GAIN * max(target - ambient, 0.0) / (k * nl))
    peak = max(sun)
    color = np.array(sun) / peak if peak > 0 else np.ones(3)
    return np.array(amb), color, peak


def _look_along(z_axis: np.ndarray) -> np.ndarray:
    """(4, 4) pose whose +z axis is ``z_axis`` (a directional light shines along -z)."""
    z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return pose


def _merge(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, uv) of ``parts`` concatenated into one mesh."""
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    vertices = np.concatenate([p.vertices for p in parts])
    faces = np.concatenate([p.faces.astype(np.int64) + o for p, o in zip(parts, offsets)])
    uv = np.concatenate([p.uv for p in parts]).astype(np.float64)
    return vertices, faces, uv


def build_pyrender_scene(scene: Scene, camera: CameraConfig, shadows: str = "baked"):
    """``(pyrender.Scene, camera node, colour meshes, id mesh)`` for ``scene``.

    Moving vehicles (``scene.moving_parts``) are left out of the merged meshes: each
    gets a colour node ``moving_rgb_{i}`` and an id node ``moving_ids_{i}`` (part
    index i), whose pose :meth:`PyrenderRenderer.pose_traffic` sets per frame; their
    colour meshes are in the returned list too."""
    import trimesh

    pyrender = _import_pyrender()
    ambient, sun_color, intensity = sun_lighting(scene.condition, scene.sun_direction)
    prs = pyrender.Scene(bg_color=[*scene.condition.sky_horizon, 1.0], ambient_light=ambient)

    moving = set(int(i) for i in scene.moving_parts)
    color_meshes, materials = [], {}
    for name in scene.textures:
        parts = [p for i, p in enumerate(scene.parts) if p.texture == name and i not in moving]
        if not parts:
            continue
        vertices, faces, uv = _merge(parts)
        tm = trimesh.Trimesh(vertices, faces, process=False,
                             visual=trimesh.visual.TextureVisuals(uv=uv))
        image = np.ascontiguousarray(scene.texture(name, shadows))
        material = pyrender.MetallicRoughnessMaterial(
            name=name, baseColorTexture=pyrender.Texture(source=image, source_channels="RGB"),
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0,
            alphaMode="OPAQUE", doubleSided=False)
        materials[name] = material
        mesh = pyrender.Mesh.from_trimesh(tm, material=material, smooth=False)
        mesh.name = name
        prs.add(mesh, name=name)
        color_meshes.append(mesh)

    # id mesh: every vertex of part i carries colour i + 1; no normals (never lit)
    colors = id_colors([len(p.vertices) for p in scene.parts])
    if moving:
        start = np.cumsum([0] + [len(p.vertices) for p in scene.parts])
        id_material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], alphaMode="OPAQUE", doubleSided=False)
        for i in sorted(moving):
            p = scene.parts[i]
            tm = trimesh.Trimesh(p.vertices, p.faces, process=False,
                                 visual=trimesh.visual.TextureVisuals(uv=p.uv.astype(np.float64)))
            mesh = pyrender.Mesh.from_trimesh(tm, material=materials[p.texture], smooth=False)
            prs.add(mesh, name=f"moving_rgb_{i}")
            color_meshes.append(mesh)
            prim = pyrender.Primitive(positions=p.vertices.astype(np.float32), indices=p.faces.astype(np.uint32),
                                      color_0=colors[start[i]:start[i + 1]], mode=pyrender.GLTF.TRIANGLES,
                                      material=id_material)
            prs.add(pyrender.Mesh([prim], name=f"moving_ids_{i}", is_visible=False), name=f"moving_ids_{i}")
        static = [i for i in range(len(scene.parts)) if i not in moving]
        colors = np.concatenate([colors[start[i]:start[i + 1]] for i in static])
        vertices, faces, _ = _merge([scene.parts[i] for i in static])
    else:
        vertices, faces, _ = _merge(scene.parts)
    primitive = pyrender.Primitive(
        positions=vertices.astype(np.float32), indices=faces.astype(np.uint32),
        color_0=colors, mode=pyrender.GLTF.TRIANGLES,
        material=pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], alphaMode="OPAQUE", doubleSided=False))
    id_mesh = pyrender.Mesh([primitive], name="ids", is_visible=False)
    prs.add(id_mesh, name="ids")

    sun = pyrender.DirectionalLight(color=sun_color, intensity=intensity)
    prs.add(sun, pose=_look_along(scene.sun_direction), name="sun")
    c = camera
    f = focal_length(c)
    # pyrender's principal point is in pixel units with pixel centres at i + 0.5
    # (top-left origin after its row flip); OpenCV's cx = (W - 1) / 2 is W / 2 there
    cam = pyrender.IntrinsicsCamera(fx=f, fy=f, cx=c.width / 2.0, cy=c.height / 2.0,
                                    znear=c.near, zfar=c.far)
    cam_node = prs.add(cam, name="cam")
    return prs, cam_node, color_meshes, id_mesh


def _make_platform(width: int, height: int):
    """A pyrender platform (GL context) for ``PYOPENGL_PLATFORM`` = egl | osmesa."""
    name = os.environ.get("PYOPENGL_PLATFORM")
    if name == "egl":
        from OpenGL import EGL
        from pyrender.platforms import egl

        class _EGLPlatform(egl.EGLPlatform):
            def make_current(self):
                # the client API is bound per thread, and others rebind it (MuJoCo's
                # GLContext calls eglReleaseThread, which resets it to OpenGL ES)
                EGL.eglBindAPI(EGL.EGL_OPENGL_API)
                super().make_current()

            def delete_context(self):
                # destroy our context only: pyrender's eglTerminate would end every
                # context on the display, which is shared with MuJoCo's
                if self._egl_context is not None:
                    if EGL.eglGetCurrentContext() == self._egl_context:
                        EGL.eglMakeCurrent(self._egl_display, EGL.EGL_NO_SURFACE,
                                           EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
                    EGL.eglDestroyContext(self._egl_display, self._egl_context)
                self._egl_context = None

        device = egl.get_device_by_index(int(os.environ.get("EGL_DEVICE_ID", "0")))
        platform = _EGLPlatform(width, height, device=device)
    elif name == "osmesa":
        from pyrender.platforms.osmesa import OSMesaPlatform
        platform = OSMesaPlatform(width, height)
    else:
        raise RuntimeError(f"pyrender backend: PYOPENGL_PLATFORM must be egl or osmesa, got {name!r}")
    platform.init_context()
    platform.make_current()
    return platform


@functools.lru_cache(maxsize=None)
def _renderer_classes():
    """The patched pyrender classes (defined lazily: pyrender imports OpenGL)."""
    pyrender = _import_pyrender()
    from OpenGL import GL
    from pyrender.shader_program import ShaderProgram, ShaderProgramCache

    class _ProgramCache(ShaderProgramCache):
        """pyrender's cache without the GL context in the key (see module doc)."""

        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None,
                        defines=None):
            defines = defines or {}
            files = [f for f in (vertex_shader, fragment_shader, geometry_shader) if f]
            key = tuple(sorted([(os.path.basename(f), 1) for f in files] + list(defines.items())))
            program = self._program_cache.get(key)
            if program is None:
                vs, fs, gs = (os.path.join(self.shader_dir, f) if f else None
                              for f in (vertex_shader, fragment_shader, geometry_shader))
                program = self._program_cache[key] = ShaderProgram(
                    vertex_shader=vs, fragment_shader=fs, geometry_shader=gs, defines=defines)
            return program

    class _Renderer(pyrender.Renderer):
        """pyrender's renderer, always offscreen, with ``samples``-x MSAA (<= 1: none).

        ``single_sample`` draws the next pass into the single-sample framebuffer
        instead of the multisampled one; ``render`` then returns raw GL rows
        (bottom-first): colour (H, W, 3) uint8 and, for single-sample passes, window
        depth (H, W) float32 (else None)."""

        single_sample = False
        shadow_box = None  # (centre (3,), radius): what the sun's shadow map covers

        def __del__(self):
            # pyrender's __del__ frees GL objects in whatever context is current then
            # (possibly another renderer's); ours go with our context in close()
            pass

        def __init__(self, width, height, samples=4):
            super().__init__(width, height)
            self.samples = int(samples)
            self._program_cache = _ProgramCache()
            self._shadow_maps_drawn = set()

        def _configure_main_framebuffer(self):
            fresh = self._main_fb is None
            super()._configure_main_framebuffer()
            if fresh:  # the driver's limit (4 on llvmpipe)
                self.samples = min(self.samples, int(GL.glGetIntegerv(GL.GL_MAX_SAMPLES)))
            if fresh and self.samples > 1 and self.samples != 4:
                # pyrender hard-codes 4 samples: re-allocate the multisampled buffers
                w, h = self._main_fb_dims
                for rb, fmt in ((self._main_cb_ms, GL.GL_RGBA),
                                (self._main_db_ms, GL.GL_DEPTH_COMPONENT24)):
                    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
                    GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, self.samples, fmt, w, h)

        def _shadow_mapping_pass(self, scene, light_node, flags):
            # the sun and the scene are static: draw the shadow map once and keep it
            if light_node not in self._shadow_maps_drawn:
                super()._shadow_mapping_pass(scene, light_node, flags)
                self._shadow_maps_drawn.add(light_node)

        def _get_light_cam_matrices(self, scene, light_node, flags):
            # pyrender fits the sun's shadow camera to the bounding box of all meshes,
            # here including the 6 km fields plane (4 m shadow texels); fit it to
            # ``shadow_box`` (the map) instead
            if self.shadow_box is None or not isinstance(light_node.light,
                                                         pyrender.DirectionalLight):
                return super()._get_light_cam_matrices(scene, light_node, flags)
            centre, radius = self.shadow_box
            pose = scene.get_pose(light_node).copy()
            pose[:3, 3] = centre + pose[:3, 2] * radius  # light shines along -z
            P = light_node.light._get_shadow_camera(radius).get_projection_matrix()
            return np.linalg.inv(pose), P

        def _configure_forward_pass_viewport(self, flags):
            # makes both framebuffers, binds the multisampled one for drawing
            super()._configure_forward_pass_viewport(flags)
            if self.single_sample:
                GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)

        def _read_main_framebuffer(self, scene, flags):
            w, h = self._main_fb_dims
            if not self.single_sample:  # resolve the multisampled colour
                GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
                GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
                GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
            GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
            color = np.frombuffer(GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE),
                                  np.uint8).reshape(h, w, 3)
            if not self.single_sample:
                return color, None
            depth = np.frombuffer(GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT),
                                  np.float32).reshape(h, w)
            return color, depth

    return _Renderer


class PyrenderRenderer:
    """Renders :class:`View` records of one scene with ``pyrender`` (see module doc).

    ``culling`` is accepted for the common interface and changes nothing: the static
    scene is three merged meshes that span the map (one draw each), so no view lies
    outside any of them, and a view costs the same with or without it."""

    def __init__(self, scene: Scene, camera: CameraConfig, shadows: str = "baked", msaa: int = 0,
                 culling: bool = True):
        preload_bundled_llvm()  # before GL loads Mesa's LLVM (see swarmgen.render.gl)
        if os.environ.get("PYOPENGL_PLATFORM") not in ("egl", "osmesa"):
            configure("auto")
        pyrender = _import_pyrender()
        self.camera = camera
        self.culling = bool(culling)
        self.scene, self._cam_node, self._color_meshes, self._id_mesh = build_pyrender_scene(
            scene, camera, shadows)
        self._platform = _make_platform(camera.width, camera.height)
        self._renderer = _renderer_classes()(camera.width, camera.height, msaa)
        lo, hi = np.asarray(scene.bounds, float)
        self._renderer.shadow_box = ((lo + hi) / 2, 0.525 * float(np.linalg.norm(hi - lo)))
        flags = pyrender.RenderFlags
        cast = shadows == "map" and scene.condition.sun_shadows
        self._rgb_flags = flags.OFFSCREEN | (flags.SHADOWS_DIRECTIONAL if cast else 0)
        self._sky = [*scene.condition.sky_horizon, 1.0]
        self._atmosphere = atmosphere_for(scene.condition, camera)  # None in clear air
        self._id_flags = flags.OFFSCREEN | flags.FLAT
        self._gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV -> OpenGL camera axes
        self._class_of_part = np.array([p.class_id for p in scene.parts], np.uint8)
        self._instance_of_part = np.array([p.instance_id for p in scene.parts], np.uint16)
        self._part_of_code = np.arange(-1, len(scene.parts))  # code = part index + 1 (id_colors)
        self._rgb = self._idc = self._dz = None
        # moving vehicles: (colour node, id node) per moving part, posed per frame
        self._traffic = scene.traffic if len(scene.moving_parts) else None
        self._moving_nodes = []
        if self._traffic is not None:
            by_name = {n.name: n for n in self.scene.nodes}
            self._moving_nodes = [(by_name[f"moving_rgb_{i}"], by_name[f"moving_ids_{i}"])
                                  for i in scene.moving_parts]
        self._posed_at = None

    def set_pose(self, world_from_camera: np.ndarray) -> None:
        self.scene.set_pose(self._cam_node, np.asarray(world_from_camera, float) @ self._gl_from_cv)

    def raw_passes(self) -> None:
        """The two ``pyrender.Renderer.render`` calls for the current pose (GL work and
        read-back only); ``bench/render_backends.py`` times them as the raw rasteriser."""
        prs, r = self.scene, self._renderer
        self._platform.make_current()  # cheap; keeps several live renderers safe
        for m in self._color_meshes:
            m.is_visible = True
        self._id_mesh.is_visible = False
        for _, node in self._moving_nodes:
            node.mesh.is_visible = False
        prs.bg_color = self._sky
        r.single_sample = r.samples <= 1
        self._rgb, _ = r.render(prs, self._rgb_flags)
        for m in self._color_meshes:
            m.is_visible = False
        self._id_mesh.is_visible = True
        for _, node in self._moving_nodes:
            node.mesh.is_visible = True
        prs.bg_color = [0.0, 0.0, 0.0, 1.0]  # id 0 = nothing hit
        r.single_sample = True
        self._idc, self._dz = r.render(prs, self._id_flags)

    def pose_traffic(self, time: float) -> None:
        """Move the moving vehicles' nodes to their poses at ``time`` seconds."""
        if self._traffic is None or self._posed_at == time:
            return
        for (rgb, ids), D in zip(self._moving_nodes, self._traffic.deltas([time])[0]):
            self.scene.set_pose(rgb, D)
            self.scene.set_pose(ids, D)
        self._renderer._shadow_maps_drawn.clear()  # the shadow map shows the vehicles: redraw
        self._posed_at = time

    def draw(self, world_from_camera: np.ndarray, time: float = 0.0) -> None:
        """The GL work of one view (pose, both passes and read-back), without decoding;
        ``time`` (seconds) poses the moving vehicles."""
        self.set_pose(world_from_camera)
        self.pose_traffic(time)
        self.raw_passes()

    def render(self, world_from_camera: np.ndarray, time: float = 0.0) -> View:
        self.draw(world_from_camera, time)
        return self._decode()

    def _decode(self) -> View:
        c = self.camera
        dz = self._dz[::-1]  # GL rows are bottom-first
        part = np.where(dz < 1.0, decode_ids(self._idc[::-1], self._part_of_code), -1)
        ndc = 2.0 * dz.astype(np.float64) - 1.0
        depth = 2.0 * c.near * c.far / (c.far + c.near - ndc * (c.far - c.near))
        return make_view(self._rgb[::-1].copy(), part, depth, c.far, self._instance_of_part, self._class_of_part,
                         atmosphere=self._atmosphere)

    def close(self) -> None:
        if self._renderer is None:
            return
        self._platform.make_current()
        self._renderer.delete()
        self._platform.delete_context()
        self._renderer = self._platform = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
