"""Pictures of a scene without a dataset: a top-down map and four oblique views
(``swarmgen scene preview``), RGB and class colours, and the height field when the
map lies on terrain.

* **Map**: the renderer (MuJoCo by default) with a narrow camera (:data:`MAP_FOV`
  degrees) far above the centre of the scene's bounds, looking straight down, north up
  (image right = east), framed so the whole of ``scene.bounds`` fits.  It is a
  perspective view, but from ~7 map radii up: a roof h metres high at distance r from the
  centre leans out by h * r / height (a 90 m tower at the middle of the edge of
  downtown's 440 m map by ~15 m, an 8 m house at the suburb's by ~1.5 m).  The map is rendered in clear air (the
  condition's visibility set to infinity: its haze would hide the ground from that
  height); sun, shadows and colours are the condition's.
* **Oblique views**: four cameras at the map's four sides (half-way from the centre
  to the edge), each looking towards the centre and pitched :data:`OBLIQUE_PITCH`
  degrees down, :data:`OBLIQUE_ALTITUDE` metres above the ground under it (above
  the height field on terrain) and at least :data:`ROOF_CLEARANCE` above every part
  within :data:`ROOF_RADIUS` of it (so a camera in downtown is not inside a tower),
  under the scene's own condition (with its haze).  A 2 x 2 grid: from the south,
  east, north and west, labelled.
* **Classes**: the same views' semantic ids in the scene's class colours
  (``scene.class_table()``, :func:`.palette.colorize_segmentation`), with a legend of
  the classes shown.
* **Height** (terrain only): the height field over the map, viridis from low to high,
  white contours every :data:`CONTOUR_STEP` metres.

Vehicles stand where they are at ``time`` (moving traffic is posed by the renderer).
Everything is rendered and encoded before the first file is written; each file
appears under its final name only when complete.
"""

from __future__ import annotations

import dataclasses
import os
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import CameraConfig, ConfigError, SceneConfig, rng_for
from ..flight import camera_rotation, world_from_camera
from ..render import make_renderer
from ..scene import build_scene
from ..scene.registry import names
from ..store.atomic import atomic_write
from .palette import colorize_segmentation

MAP_FOV = 20.0            # degrees, horizontal = vertical (square map)
OBLIQUE_ALTITUDE = 50.0   # metres above the ground under the camera
OBLIQUE_PITCH = -55.0     # degrees (negative: looking down)
OBLIQUE_FOV = 80.0        # degrees, horizontal
ROOF_RADIUS = 40.0        # metres: parts this close (plan view) to an oblique camera ...
ROOF_CLEARANCE = 10.0     # ... stay this many metres below it
CONTOUR_STEP = 2.0        # metres between the height map's contour lines
#: the four oblique cameras: (label, unit direction from the centre to the camera (x, y), yaw in degrees)
SIDES = (("from south", (0.0, -1.0), 90.0), ("from east", (1.0, 0.0), 180.0),
         ("from north", (0.0, 1.0), -90.0), ("from west", (-1.0, 0.0), 0.0))


def generator_names() -> list[str]:
    """The scene registry's generator names, sorted."""
    return names()


def preview_config(cfg: SceneConfig, generator: str | None = None, relief: float | None = None) -> SceneConfig:
    """``cfg`` with ``generator`` and ``terrain.relief`` (metres) replaced where given;
    :class:`ConfigError` (one line, the valid names) for a generator the registry lacks,
    or a relief the generator does not take."""
    names = generator_names()
    if generator is not None:
        if generator not in names:
            raise ConfigError(f"--generator: unknown scene generator {generator!r}; valid: {', '.join(names)}")
        cfg = dataclasses.replace(cfg, generator=generator)
    if cfg.generator not in names:
        raise ConfigError(f"generator: unknown scene generator {cfg.generator!r}; valid: {', '.join(names)}")
    if relief is not None:
        try:
            cfg = dataclasses.replace(cfg, terrain=dataclasses.replace(cfg.terrain, relief=float(relief)))
        except ConfigError as e:
            raise ConfigError(f"--relief {relief:g}: {e}") from None
    return cfg


def map_pose(scene, size: int, fov: float = MAP_FOV) -> tuple[CameraConfig, np.ndarray]:
    """The top-down camera: (CameraConfig size x size pixels, world_from_camera (4, 4)):
    straight down over the centre of ``scene.bounds``, north up, high enough that the
    square cone of ``fov`` degrees holds the bounds' whole x, y extent at the top of the
    scene (so at every height below it)."""
    lo, hi = np.asarray(scene.bounds, np.float64)
    centre = 0.5 * (lo[:2] + hi[:2])
    half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
    height = float(hi[2]) + half / np.tan(np.radians(fov / 2))
    z_top = height - float(lo[2])
    cam = CameraConfig(width=size, height=size, fov=fov, near=max(1.0, 0.5 * (height - float(hi[2]))),
                       far=2.0 * z_top + 10.0)
    T = world_from_camera([centre[0], centre[1], height], camera_rotation(90.0, -90.0, 0.0))
    return cam, T


def part_tops(scene, time: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per part: plan-view box lo (P, 2), hi (P, 2) and top z (P,), metres (vehicles at ``time``)."""
    verts = scene.part_vertices(time)
    lo = np.array([v[:, :2].min(0) for v in verts])
    hi = np.array([v[:, :2].max(0) for v in verts])
    top = np.array([v[:, 2].max() for v in verts])
    return lo, hi, top


def oblique_poses(scene, altitude: float = OBLIQUE_ALTITUDE, pitch: float = OBLIQUE_PITCH,
                  time: float = 0.0) -> tuple[list[str], np.ndarray]:
    """The four oblique cameras (:data:`SIDES`): labels and world_from_camera (4, 4, 4).

    Camera k sits at centre + 0.5 * half-extent * direction_k, z = max(h(x, y) +
    ``altitude``, top of the parts within :data:`ROOF_RADIUS` (plan view) +
    :data:`ROOF_CLEARANCE`), with h the scene's ground (0 on a flat map); yaw towards
    the centre, ``pitch`` degrees (negative = down), no roll."""
    from ..scene.terrain import scene_ground

    lo, hi = np.asarray(scene.bounds, np.float64)
    centre = 0.5 * (lo[:2] + hi[:2])
    half = 0.5 * float(min(hi[0] - lo[0], hi[1] - lo[1]))
    ground = scene_ground(scene)
    plo, phi, top = part_tops(scene, time)
    labels, poses = [], []
    for label, direction, yaw in SIDES:
        xy = centre + 0.5 * half * np.asarray(direction)
        gap = np.maximum(np.maximum(plo - xy, xy - phi), 0.0)  # plan distance to each part's box, per axis
        near = np.hypot(gap[:, 0], gap[:, 1]) <= ROOF_RADIUS
        z = float(ground.height(xy)) + altitude
        if near.any():
            z = max(z, float(top[near].max()) + ROOF_CLEARANCE)
        labels.append(label)
        poses.append(world_from_camera([xy[0], xy[1], z], camera_rotation(yaw, pitch, 0.0)))
    return labels, np.stack(poses)


def _label(img: np.ndarray, text: str) -> None:
    """Write ``text`` into the top-left corner of ``img`` (H, W, 3) uint8, in place."""
    import cv2

    scale = max(0.35, img.shape[1] / 640)
    org = (6, int(6 + 14 * scale))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


def legend(classes: list[dict], present, width: int) -> np.ndarray:
    """A strip (h, ``width``, 3) uint8 on white: a swatch and the name of every class
    whose id is in ``present``, wrapped over as many rows as needed."""
    import cv2

    font, scale, th = cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1
    row_h, pad = 16, 6
    items = [c for c in classes if int(c["id"]) in set(int(i) for i in present)]
    rows, x, cur = [], pad, []
    for c in items:
        w = 14 + cv2.getTextSize(c["name"], font, scale, th)[0][0] + 12
        if cur and x + w > width - pad:
            rows.append(cur)
            cur, x = [], pad
        cur.append((x, c))
        x += w
    if cur:
        rows.append(cur)
    strip = np.full((max(1, len(rows)) * row_h + pad, width, 3), 255, np.uint8)
    for r, row in enumerate(rows):
        y = pad + r * row_h
        for x, c in row:
            strip[y:y + 10, x:x + 10] = c["color"]
            strip[y:y + 10, x] = strip[y:y + 10, x + 9] = strip[y, x:x + 10] = strip[y + 9, x:x + 10] = 0
            cv2.putText(strip, c["name"], (x + 14, y + 9), font, scale, (0, 0, 0), th, cv2.LINE_AA)
    return strip


def height_map(terrain, size: int, step: float = CONTOUR_STEP) -> tuple[np.ndarray, float, float]:
    """(size, size, 3) uint8 picture of ``terrain.height`` over ``terrain.bounds`` (north up):
    viridis from the lowest to the highest ground, white where a ``step``-metre contour
    is crossed; and the lowest and highest height, metres."""
    import cv2

    x0, y0, x1, y1 = (float(v) for v in terrain.bounds)
    g = np.stack(np.meshgrid(np.linspace(x0, x1, size), np.linspace(y1, y0, size)), -1)
    h = terrain.height(g)
    u = np.round((h - h.min()) / max(float(np.ptp(h)), 1e-9) * 255).astype(np.uint8)
    img = cv2.applyColorMap(u, cv2.COLORMAP_VIRIDIS)[..., ::-1].copy()
    level = np.floor(h / step)
    img[(level != np.roll(level, 1, 0)) | (level != np.roll(level, 1, 1))] = 255
    return img, float(h.min()), float(h.max())


@dataclass(frozen=True, eq=False)
class ScenePreview:
    """What :func:`render_preview` made.

    images : name -> (H, W, 3) uint8, in writing order: ``map``, ``map-classes``,
             ``oblique``, ``oblique-classes`` and, on terrain, ``height``
    map_view : the top-down :class:`~swarmgen.render.View` (size x size); map_pose its
             (CameraConfig, world_from_camera (4, 4))
    oblique_views : the four oblique Views, in :data:`SIDES` order; oblique_poses (4, 4, 4)
    ground_range : (lowest, highest) ground height over the map, metres ((0, 0) when flat)
    """

    images: dict[str, np.ndarray]
    map_view: object
    map_pose: tuple
    oblique_views: list
    oblique_poses: np.ndarray
    ground_range: tuple[float, float] = (0.0, 0.0)
    paths: dict[str, Path] = field(default_factory=dict)


def render_preview(scene, size: int = 512, view_size: tuple[int, int] = (320, 240), backend: str = "mujoco",
                   time: float = 0.0) -> ScenePreview:
    """Render the pictures of a built ``scene``: the map ``size`` x ``size`` pixels, each
    oblique view ``view_size`` (width, height) pixels (the grid twice that), vehicles at
    ``time`` seconds."""
    from ..scene.terrain import FLAT, scene_ground
    classes = scene.class_table()
    cam, T_map = map_pose(scene, size)
    clear = dataclasses.replace(scene, condition=dataclasses.replace(scene.condition, visibility="inf"))
    r = make_renderer(backend, clear, cam)
    try:
        top = r.render(T_map, time)
    finally:
        r.close()
    labels, poses = oblique_poses(scene, time=time)
    w, h = view_size
    r = make_renderer(backend, scene, CameraConfig(width=w, height=h, fov=OBLIQUE_FOV, near=0.5, far=2000.0))
    try:
        views = [r.render(T, time) for T in poses]
    finally:
        r.close()

    def grid(tiles):
        tiles = [t.copy() for t in tiles]
        for t, text in zip(tiles, labels):
            _label(t, text)
        return np.concatenate([np.concatenate(tiles[:2], 1), np.concatenate(tiles[2:], 1)], 0)

    seg_all = np.concatenate([top.segmentation.ravel()] + [v.segmentation.ravel() for v in views])
    present = np.unique(seg_all)
    map_classes = colorize_segmentation(top.segmentation, classes)
    obl_classes = grid([colorize_segmentation(v.segmentation, classes) for v in views])
    images = {
        "map": top.rgb,
        "map-classes": np.concatenate([map_classes, legend(classes, np.unique(top.segmentation), size)], 0),
        "oblique": grid([v.rgb for v in views]),
        "oblique-classes": np.concatenate([obl_classes, legend(classes, present, obl_classes.shape[1])], 0),
    }
    ground = scene_ground(scene)
    rng = (0.0, 0.0)
    if ground is not FLAT and hasattr(ground, "bounds"):
        images["height"], lo, hi = height_map(ground, size)
        rng = (lo, hi)
    return ScenePreview(images, top, (cam, T_map), views, poses, rng)


def encode_png(img: np.ndarray, colors: int | None = None) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image (zlib level 9); with ``colors`` (2..256) a
    palette PNG of that many colours (median cut, no dithering: about a third of the
    size for rendered views, exact for images with fewer colours, like the class maps)."""
    import io

    from PIL import Image

    im = Image.fromarray(np.ascontiguousarray(img))
    if colors is not None:
        im = im.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    buf = io.BytesIO()
    im.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def default_name(cfg: SceneConfig, seed: int, scene_file: str | os.PathLike | None = None,
                 relief: float | None = None) -> str:
    """File name stem: ``<generator>[-<scene file stem>][-relief<R>]-s<seed>`` (the file's
    stem left out when it is the generator's name; ``-relief<R>`` when a ``relief``
    replaced the spec's, as ``scene preview --relief`` does)."""
    parts = [cfg.generator]
    if scene_file is not None and Path(scene_file).stem != cfg.generator:
        parts.append(Path(scene_file).stem)
    if relief is not None:
        parts.append(f"relief{relief:g}")
    return "-".join(parts + [f"s{seed}"])


@dataclass(frozen=True)
class PreviewSummary:
    """One ``scene preview`` run: the files written (name -> path) and the scene's figures."""

    generator: str
    seed: int
    parts: int
    triangles: int
    build_s: float
    paths: dict[str, Path]
    ground_range: tuple[float, float] = (0.0, 0.0)

    def text(self) -> str:
        """The one-line summary: generator, seed, parts, triangles, build seconds."""
        lo, hi = self.ground_range
        relief = f", ground {lo:.1f}..{hi:.1f} m" if hi > lo else ""
        return (f"{self.generator}: seed {self.seed}, {self.parts} parts, {self.triangles} triangles, "
                f"built in {self.build_s:.1f} s{relief}")


def scene_preview(cfg: SceneConfig, seed: int, out: str | os.PathLike, name: str | None = None,
                  size: int = 512, view_size: tuple[int, int] = (320, 240), backend: str = "mujoco",
                  time: float = 0.0, colors: int | None = None) -> PreviewSummary:
    """Build the scene of ``cfg`` from ``rng_for(seed, "scene")`` (the scene of a dataset
    with that seed), render :func:`render_preview` and write ``<out>/<name>-<image>.png``
    for every image (``name`` defaults to :func:`default_name`; ``colors``: palette PNGs,
    :func:`encode_png`)."""
    if colors is not None and not 2 <= colors <= 256:
        raise ConfigError(f"colors: a palette has 2..256 colours, got {colors}")
    t0 = _time.perf_counter()
    scene = build_scene(cfg, rng_for(seed, "scene"))
    build_s = _time.perf_counter() - t0
    pv = render_preview(scene, size, view_size, backend, time)
    blobs = {k: encode_png(v, colors) for k, v in pv.images.items()}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stem = name or default_name(cfg, seed)
    paths = {}
    for k, data in blobs.items():
        paths[k] = out / f"{stem}-{k}.png"
        with atomic_write(paths[k], fsync=False) as tmp:
            Path(tmp).write_bytes(data)
    return PreviewSummary(cfg.generator, seed, len(scene.parts), scene.n_triangles, build_s, paths, pv.ground_range)
