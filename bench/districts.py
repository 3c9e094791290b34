"""The scene generators side by side: build time, size and render speed of each district.

    .venv/bin/python bench/districts.py [--builds 2] [--views 120] [--size 224] [--rounds 4]
        [--backend mujoco] [--quick] [--json PATH]

Per generator of the scene registry (``neighborhood``, the paper's default, then the
others by name: ``downtown``, ``mixed``, ``rural``), each with its default parameters and
the scene seed of the default dataset:

* build seconds, median of ``--builds`` builds, with the default traffic (``parked``)
  and with ``traffic: moving`` (which adds the road graph's simulation set-up); builds
  alternate between the generators so machine noise hits all alike;
* parts, triangles, vehicles (moving ones in moving mode), atlas and ground texture sizes;
* render speed (views/s of complete View records, ``Renderer.render``; and ``raw``,
  ``Renderer.draw``: both GL passes and read-back, no decoding) over the same poses,
  the default flight's (spread over all frames and drones), scenes built with moving
  traffic; the renderers of all generators live at once and are interleaved in rounds
  (order alternating), medians printed, and the ratio to the neighbourhood.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, alternating, draw_rate, load_average, render_rate  # noqa: E402

from swarmgen.config import CameraConfig, DatasetConfig, rng_for  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.render import make_renderer  # noqa: E402
from swarmgen.scene import build_scene  # noqa: E402
from swarmgen.tools.scene_preview import generator_names  # noqa: E402

# every generator of the scene registry, the paper's default first
GENERATORS = tuple(sorted(generator_names(), key=lambda g: (g != "neighborhood", g)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--builds", type=int, default=2, help="builds per generator and traffic mode (median)")
    ap.add_argument("--views", type=int, default=120)
    ap.add_argument("--size", type=int, default=224, help="image width = height, pixels")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--backend", default="mujoco", choices=("mujoco", "pyrender"))
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.builds, args.views = 1, min(args.views, 60)
    rep = Report("districts", argv)

    cfg = DatasetConfig()
    specs = {g: dataclasses.replace(cfg.scene, generator=g) for g in GENERATORS}
    times = {(g, m): [] for g in GENERATORS for m in ("parked", "moving")}
    scenes = {}
    for k in range(args.builds):
        for g in alternating(GENERATORS, k):
            for mode in ("parked", "moving"):
                t = time.perf_counter()
                s = build_scene(dataclasses.replace(specs[g], traffic=mode), rng_for(cfg.scene_seed, "scene"))
                times[g, mode].append(time.perf_counter() - t)
                if mode == "moving":
                    scenes[g] = s

    c0 = cfg.trajectory.camera
    camera = CameraConfig(width=args.size, height=args.size, fov=c0.fov, near=c0.near, far=c0.far)
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    poses = plan.world_from_camera.reshape(-1, 4, 4)
    pick = poses[np.linspace(0, len(poses) - 1, args.views).astype(int)]
    renderers = {g: make_renderer(args.backend, scenes[g], camera) for g in GENERATORS}
    for r in renderers.values():  # warm-up: shader compilation, texture upload
        for T in pick[:3]:
            r.render(T)
    rates = {(g, kind): [] for g in GENERATORS for kind in ("view", "raw")}
    per = max(1, args.views // args.rounds)
    for k in range(args.rounds):
        chunk = pick[k * per:(k + 1) * per]
        for g in alternating(GENERATORS, k):
            rates[g, "raw"].append(draw_rate(renderers[g], chunk))
            rates[g, "view"].append(render_rate(renderers[g], chunk))
    for g in GENERATORS[::-1]:
        renderers[g].close()

    rep.print(f"scene seed {cfg.scene_seed}; builds: median of {args.builds} per generator and traffic mode; "
              f"render: {args.backend}, {args.size}x{args.size}, baked shadows, {per * args.rounds} views of the "
              f"default flight in {args.rounds} interleaved rounds (median), moving traffic; {os.cpu_count()} CPUs, "
              f"load {load_average()}")
    rep.print()
    rows = []
    base_view = statistics.median(rates["neighborhood", "view"])
    for g in GENERATORS:
        s = scenes[g]
        tr = s.traffic
        view = statistics.median(rates[g, "view"])
        rows.append([g,
                     rep.figure(f"{g}.build_parked_s", statistics.median(times[g, "parked"]), ".1f"),
                     rep.figure(f"{g}.build_moving_s", statistics.median(times[g, "moving"]), ".1f"),
                     rep.figure(f"{g}.parts", len(s.parts)),
                     rep.figure(f"{g}.triangles", s.n_triangles),
                     f"{0 if tr is None else len(tr.part_index)} / {0 if tr is None else int(tr.moving.sum())}",
                     "x".join(str(v) for v in s.textures["atlas"].shape[:2]) + ", "
                     + "x".join(str(v) for v in s.textures["ground"].shape[:2]),
                     rep.figure(f"{g}.raw", statistics.median(rates[g, "raw"]), ".1f"),
                     rep.figure(f"{g}.view", view, ".1f"),
                     rep.figure(f"{g}.view_ratio", view / base_view, ".2f")])
    rep.table(["generator", "build s (parked)", "build s (moving)", "parts", "triangles",
               "vehicles / moving", "atlas, ground px", "raw views/s", "View views/s", "View vs neighborhood"], rows)
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
