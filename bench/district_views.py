"""Pictures of the scene generators for docs/districts.md: per generator a top-down map
(RGB and semantic classes side by side) and a strip of three oblique views pitched 35°
down from 55 m or 30 m above the tallest roof, whichever is higher.

    .venv/bin/python bench/district_views.py [--out docs/img] [--seed 0] [--generators downtown rural]

Writes ``district-<generator>-map.png`` and ``district-<generator>-oblique.png``.
Rendered with the MuJoCo backend (baked shadows), the scene built by the registry
from ``SceneConfig(generator=...)`` with ``traffic: moving`` (vehicles at t = 0).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _labels_rgb(scene, seg: np.ndarray) -> np.ndarray:
    lut = np.zeros((256, 3), np.uint8)
    for c in scene.classes:
        lut[c.id] = c.color
    return lut[seg]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generators", nargs="+", default=["downtown", "rural", "neighborhood"])
    ap.add_argument("--size", type=int, default=640, help="pixels per side of the map")
    a = ap.parse_args(argv)

    from PIL import Image

    from swarmgen.config import CameraConfig, SceneConfig, rng_for
    from swarmgen.flight import camera_rotation, world_from_camera
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for gen in a.generators:
        # no haze: the map camera is ~1.4 km up
        scene = build_scene(SceneConfig(generator=gen, traffic="moving", visibility="inf"), rng_for(a.seed, "scene"))
        lo, hi = scene.bounds
        half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
        # top-down: a narrow camera far above the centre, looking straight down (north up)
        fov = 60.0
        height = half / np.tan(np.radians(fov / 2)) + hi[2]
        cam = CameraConfig(width=a.size, height=a.size, fov=fov, near=5.0, far=4 * height)
        r = make_renderer("mujoco", scene, cam)
        try:
            T = world_from_camera([0.0, 0.0, height], camera_rotation(90.0, -90.0, 0.0))
            v = r.render(T)
        finally:
            r.close()
        Image.fromarray(np.concatenate([v.rgb, _labels_rgb(scene, v.segmentation)], axis=1)).save(
            out / f"district-{gen}-map.png")
        cam = CameraConfig(width=400, height=300, fov=80.0)
        r = make_renderer("mujoco", scene, cam)
        try:
            shots = []
            z = max(55.0, float(hi[2]) + 30.0)  # above the tallest roof
            for k, (x, y, yaw) in enumerate(((-60.0, -60.0, 45.0), (60.0, -40.0, 135.0), (0.0, 80.0, -90.0))):
                T = world_from_camera([x, y, z], camera_rotation(yaw, -35.0, 0.0))
                shots.append(r.render(T).rgb)
        finally:
            r.close()
        Image.fromarray(np.concatenate(shots, axis=1)).save(out / f"district-{gen}-oblique.png")
        print(f"{gen}: {len(scene.parts)} parts, {scene.n_triangles} triangles -> {out}/district-{gen}-*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
