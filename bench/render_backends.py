"""Render speed of the two backends, MuJoCo and pyrender, side by side.

    .venv/bin/python bench/render_backends.py [--views 200] [--size 224]
        [--shadows baked|map|off] [--gl auto|egl|osmesa] [--msaa 0] [--rounds 5]
        [--quick] [--json PATH]

Defaults are the product's (``RenderConfig()``: baked shadows, msaa 0, gl auto),
default scene and flight (poses spread evenly over all frames and drones).  For each
backend prints views/s of

* ``raw``  ``Renderer.draw`` per view: camera pose, both GL passes and their
  read-back, no decoding (``benchlib.draw_rate``: the same definition as
  ``bench/render.py``);
* ``view`` complete View records (rgb + depth + segmentation + instance), ``render``;

and the ratios pyrender / MuJoCo.  Both renderers stay live in one process; the
backends are interleaved in rounds (order alternating) so machine noise hits both
alike, and the medians over rounds are printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, alternating, draw_rate, render_rate  # noqa: E402

from swarmgen.config import CameraConfig, DatasetConfig, RenderConfig, rng_for  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.render import make_renderer  # noqa: E402
from swarmgen.scene import build_scene  # noqa: E402

BACKENDS = ("mujoco", "pyrender")


def main(argv=None) -> int:
    default = RenderConfig()
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=224, help="image width = height, pixels")
    ap.add_argument("--views", type=int, default=200)
    ap.add_argument("--shadows", default=default.shadows, choices=("baked", "map", "off"))
    ap.add_argument("--gl", default=default.gl, choices=("auto", "egl", "osmesa"))
    ap.add_argument("--msaa", type=int, default=default.msaa)
    ap.add_argument("--rounds", type=int, default=5)
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.views = min(args.views, 120)
    rep = Report("render_backends", argv)

    cfg = DatasetConfig()
    c0 = cfg.trajectory.camera
    camera = CameraConfig(width=args.size, height=args.size, fov=c0.fov, near=c0.near, far=c0.far)
    t = time.perf_counter()
    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))
    t_scene = time.perf_counter() - t
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    poses = plan.world_from_camera.reshape(-1, 4, 4)
    pick = poses[np.linspace(0, len(poses) - 1, args.views).astype(int)]

    renderers, t_init = {}, {}
    for name in BACKENDS:
        t = time.perf_counter()
        renderers[name] = make_renderer(name, scene, camera, args.shadows, args.gl, args.msaa)
        t_init[name] = time.perf_counter() - t
    for r in renderers.values():  # warm-up: shader compilation, texture upload
        for T in pick[:3]:
            r.render(T)

    rates = {(name, kind): [] for name in BACKENDS for kind in ("view", "raw")}
    per = max(1, args.views // args.rounds)
    for k in range(args.rounds):
        chunk = pick[k * per:(k + 1) * per]
        for name in alternating(BACKENDS, k):
            rates[name, "raw"].append(draw_rate(renderers[name], chunk))
            rates[name, "view"].append(render_rate(renderers[name], chunk))
    for name in ("pyrender", "mujoco"):  # pyrender first: MuJoCo's close frees in the current context
        renderers[name].close()

    med = {key: statistics.median(v) for key, v in rates.items()}
    rep.print(f"scene: {len(scene.parts)} parts, {scene.n_triangles} triangles (built in {t_scene:.1f} s); "
              f"{args.size}x{args.size}; shadows={args.shadows}; msaa={args.msaa}; "
              f"gl={os.environ.get('SWARMGEN_GL')}; {per * args.rounds} views in {args.rounds} interleaved "
              f"rounds (median); {os.cpu_count()} CPUs")
    rep.print("renderer setup: " + ", ".join(f"{n} {t_init[n]:.1f} s" for n in BACKENDS))
    rep.print()
    rows = []
    for name in BACKENDS:
        rows.append([name, rep.figure(f"{name}.raw", med[name, "raw"], ".1f"),
                     rep.figure(f"{name}.view", med[name, "view"], ".1f"),
                     " / ".join(f"{x:.1f}" for x in rates[name, "view"])])
    rows.append(["pyrender / mujoco",
                 rep.figure("ratio.raw", med["pyrender", "raw"] / med["mujoco", "raw"], ".2f"),
                 rep.figure("ratio.view", med["pyrender", "view"] / med["mujoco", "view"], ".2f"), ""])
    rep.table(["backend", "raw views/s", "View views/s", "View views/s per round"], rows)
    rep.figure("views", per * args.rounds)
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
