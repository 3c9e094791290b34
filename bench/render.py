"""Render speed: whole pipeline vs renderer vs raw rasteriser, side by side.

    .venv/bin/python bench/render.py [--views 320] [--frames 40] [--workers 2]

Prints views/s at 224x224 on the default scene (all three modalities) for
  raw     the GL calls only (both passes + read-back), MuJoCo backend
  view    complete View records (raw + id/depth decoding)
  job-1   `render_dataset` with 1 worker, shards written (scene build included)
  job-N   the same with N workers
and the ratios raw/view and raw/job-1 (pipeline overhead; 1.0 = none).  Raw and view
are interleaved in rounds so machine noise hits both alike.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time

import numpy as np

from swarmgen.config import DatasetConfig, RenderConfig, rng_for
from swarmgen.flight import plan_flight
from swarmgen.pipeline.render import _scene, render_dataset
from swarmgen.render import make_renderer


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=320)
    ap.add_argument("--frames", type=int, default=40, help="frames of the job benchmark (16 drones)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--shadows", default="baked")
    ap.add_argument("--gl", default="auto")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--msaa", type=int, default=0)
    args = ap.parse_args()

    cfg = DatasetConfig(render=RenderConfig(shadows=args.shadows, gl=args.gl, msaa=args.msaa))
    scene = _scene(cfg)
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    poses = plan.world_from_camera.reshape(-1, 4, 4)
    pick = np.linspace(0, len(poses) - 1, args.views).astype(int)
    r = make_renderer("mujoco", scene, cfg.trajectory.camera, args.shadows, args.gl, args.msaa)
    r.render(poses[0])
    rates = {"raw": [], "view": []}
    per = max(1, args.views // args.rounds)
    for k in range(args.rounds):
        chunk = pick[k * per:(k + 1) * per]
        for name, fn in (("raw", r.draw), ("view", r.render)):
            t = time.perf_counter()
            for i in chunk:
                fn(poses[i])
            rates[name].append(len(chunk) / (time.perf_counter() - t))
    r.close()
    raw, view = statistics.median(rates["raw"]), statistics.median(rates["view"])

    import os
    platform = os.environ.get("SWARMGEN_GL")
    job = {}
    for w in (1, args.workers):
        jcfg = dataclasses.replace(cfg, trajectory=dataclasses.replace(cfg.trajectory, frames=args.frames),
                                   render=dataclasses.replace(cfg.render, frames_per_shard=max(1, args.frames // 4)))
        with tempfile.TemporaryDirectory() as tmp:
            s = render_dataset(jcfg, tmp, workers=w, progress=False)
            job[w] = s.views_per_second
    print(f"scene: {len(scene.parts)} parts, {scene.n_triangles} triangles; 224x224; shadows={args.shadows}; "
          f"gl={platform}; msaa={args.msaa}")
    print(f"raw rasteriser      {raw:7.1f} views/s")
    print(f"View records        {view:7.1f} views/s   (raw/view = {raw / view:.2f})")
    print(f"job, 1 worker       {job[1]:7.1f} views/s   (raw/job = {raw / job[1]:.2f}, scene build included)")
    print(f"job, {args.workers} workers      {job[args.workers]:7.1f} views/s")
    full = 16 * 1400 / job[args.workers]
    print(f"=> 16 x 1400 dataset at {args.workers} workers: ~{full / 60:.1f} min")


if __name__ == "__main__":
    main()
