"""Pictures of the hilly suburb (scenes/hilly.yaml) for docs/terrain.md: a top-down map
(RGB and semantic classes side by side), a shaded height map of the terrain, and a
strip of three oblique views, MuJoCo backend with baked shadows.

    .venv/bin/python bench/terrain_views.py [--out docs/img] [--seed 0]

Writes ``terrain-hilly-map.png``, ``terrain-hilly-height.png`` and
``terrain-hilly-oblique.png``.  The map view reuses bench/district_views.py's class
colouring; oblique cameras are placed 40 m above the ground under them.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from district_views import _labels_rgb  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=640, help="pixels per side of the map")
    a = ap.parse_args(argv)

    import cv2
    from PIL import Image

    from swarmgen.config import CameraConfig, SceneConfig, rng_for
    from swarmgen.config.base import load_yaml
    from swarmgen.flight import camera_rotation, world_from_camera
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene
    from swarmgen.scene.terrain import scene_terrain

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = replace(load_yaml(SceneConfig, ROOT / "scenes" / "hilly.yaml"), visibility="inf")
    scene = build_scene(cfg, rng_for(a.seed, "scene"))
    W, H = cfg.neighborhood.size
    terrain = scene_terrain(cfg.terrain, (-W / 2, -H / 2, W / 2, H / 2), rng_for(a.seed, "scene"))
    lo, hi = scene.bounds
    half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
    fov = 60.0
    height = half / np.tan(np.radians(fov / 2)) + hi[2]
    # top-down: orthographic-like narrow camera far above, north up
    cam = CameraConfig(width=a.size, height=a.size, fov=fov, near=5.0, far=4 * height)
    r = make_renderer("mujoco", scene, cam)
    try:
        v = r.render(world_from_camera([0.0, 0.0, height], camera_rotation(90.0, -90.0, 0.0)))
    finally:
        r.close()
    Image.fromarray(np.concatenate([v.rgb, _labels_rgb(scene, v.segmentation)], axis=1)).save(
        out / "terrain-hilly-map.png")
    # the height field itself: colour by height, 2 m contour lines
    n = a.size // 2
    g = np.stack(np.meshgrid(np.linspace(-W / 2, W / 2, n), np.linspace(H / 2, -H / 2, n)), -1)
    h = terrain.height(g)
    u = ((h - h.min()) / max(np.ptp(h), 1e-9) * 255).astype(np.uint8)
    img = cv2.applyColorMap(u, cv2.COLORMAP_VIRIDIS)[..., ::-1].copy()
    level = np.floor(h / 2.0)
    img[(level != np.roll(level, 1, 0)) | (level != np.roll(level, 1, 1))] = 255
    Image.fromarray(img).save(out / "terrain-hilly-height.png")
    cam = CameraConfig(width=400, height=300, fov=80.0)
    r = make_renderer("mujoco", scene, cam)
    try:
        shots = []
        for x, y, yaw, pitch in ((-70.0, -70.0, 45.0, -30.0), (70.0, -40.0, 135.0, -35.0), (0.0, 90.0, -90.0, -25.0)):
            z = float(terrain.height(np.array([x, y]))) + 40.0
            shots.append(r.render(world_from_camera([x, y, z], camera_rotation(yaw, pitch, 0.0))).rgb)
    finally:
        r.close()
    Image.fromarray(np.concatenate(shots, axis=1)).save(out / "terrain-hilly-oblique.png")
    print(f"hilly: {len(scene.parts)} parts, {scene.n_triangles} triangles, ground {h.min():.1f}..{h.max():.1f} m "
          f"-> {out}/terrain-hilly-*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
