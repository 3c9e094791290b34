"""Render speed of the two backends, MuJoCo and pyrender, side by side.

    .venv/bin/python bench/render_backends.py [--views 200] [--width 224 --height 224]
        [--shadows baked|map|off] [--gl auto|egl|osmesa] [--msaa 4] [--rounds 3]

Default scene and default flight (poses spread evenly over all frames and drones).
For each backend prints views/s of
  view   complete View records (rgb + depth + segmentation + instance), ``render``
  raw    the rasteriser calls only, both passes with read-back:
         MuJoCo  : mjr_setBuffer + mjr_render + mjr_readPixels (mjv_updateScene untimed)
         pyrender: the two pyrender ``Renderer.render`` calls (camera pose untimed)
and the ratio pyrender / mujoco.  Both renderers stay live in one process; the
backends are interleaved in rounds (order alternating) so machine noise hits both
alike, and the medians over rounds are printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from swarmgen.config import CameraConfig, DatasetConfig, rng_for
from swarmgen.flight import plan_flight
from swarmgen.render import make_renderer
from swarmgen.scene import build_scene

BACKENDS = ("mujoco", "pyrender")


def _mujoco_raw(r, T: np.ndarray) -> float:
    """Seconds of MuJoCo's GL calls for one view (mirrors ``MujocoRenderer.draw``)."""
    mj, m, d = r._mj, r.model, r.data
    d.cam_xpos[0] = T[:3, 3]
    d.cam_xmat[0] = (T[:3, :3] @ np.diag([1.0, -1.0, -1.0])).ravel()
    r._gl.make_current()
    mj.mjv_updateScene(m, d, r._opt, None, r._cam, mj.mjtCatBit.mjCAT_ALL, r._scn)
    flags = r._scn.flags
    t = time.perf_counter()
    for seg, ctx, idc, depth in ((0, r._ctx_rgb, r._rgb, None), (1, r._ctx_seg, r._idc, r._depth)):
        flags[mj.mjtRndFlag.mjRND_SEGMENT] = seg
        flags[mj.mjtRndFlag.mjRND_IDCOLOR] = seg
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, ctx)
        mj.mjr_render(r._rect, r._scn, ctx)
        mj.mjr_readPixels(idc, depth, r._rect, ctx)
    return time.perf_counter() - t


def _pyrender_raw(r, T: np.ndarray) -> float:
    """Seconds of the two pyrender ``Renderer.render`` calls for one view."""
    r.set_pose(T)
    t = time.perf_counter()
    r.raw_passes()
    return time.perf_counter() - t


RAW = {"mujoco": _mujoco_raw, "pyrender": _pyrender_raw}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=224)
    ap.add_argument("--height", type=int, default=224)
    ap.add_argument("--views", type=int, default=200)
    ap.add_argument("--shadows", default="baked", choices=("baked", "map", "off"))
    ap.add_argument("--gl", default="auto", choices=("auto", "egl", "osmesa"))
    ap.add_argument("--msaa", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()

    cfg = DatasetConfig()
    camera = CameraConfig(width=args.width, height=args.height, fov=cfg.trajectory.camera.fov,
                          near=cfg.trajectory.camera.near, far=cfg.trajectory.camera.far)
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
        for name in (BACKENDS if k % 2 == 0 else BACKENDS[::-1]):
            r = renderers[name]
            t = time.perf_counter()
            for T in chunk:
                r.render(T)
            rates[name, "view"].append(len(chunk) / (time.perf_counter() - t))
            spent = sum(RAW[name](r, T) for T in chunk)
            rates[name, "raw"].append(len(chunk) / spent)
    for name in ("pyrender", "mujoco"):  # pyrender first: MuJoCo's close frees in the current context
        renderers[name].close()

    med = {key: statistics.median(v) for key, v in rates.items()}
    print(f"scene: {len(scene.parts)} parts, {scene.n_triangles} triangles (built in {t_scene:.1f} s); "
          f"{args.width}x{args.height}; shadows={args.shadows}; msaa={args.msaa}; "
          f"gl={os.environ.get('SWARMGEN_GL')}; {args.views} views in {args.rounds} rounds; "
          f"{os.cpu_count()} CPUs")
    print("setup: " + ", ".join(f"{n} {t_init[n]:.1f} s" for n in BACKENDS))
    print(f"{'':10s}{'view/s':>10s}{'raw/s':>10s}   rounds (view)")
    for name in BACKENDS:
        rounds = " ".join(f"{x:.1f}" for x in rates[name, "view"])
        print(f"{name:10s}{med[name, 'view']:10.1f}{med[name, 'raw']:10.1f}   {rounds}")
    print(f"{'ratio':10s}{med['pyrender', 'view'] / med['mujoco', 'view']:10.2f}"
          f"{med['pyrender', 'raw'] / med['mujoco', 'raw']:10.2f}   (pyrender / mujoco)")


if __name__ == "__main__":
    main()
