"""Scene build time and size of every generator flat and on terrain (and of each street
network of the neighbourhood, and scenes/hilly.yaml), side by side in one run.

    .venv/bin/python bench/terrain.py [--rounds 3] [--seed 0] [--quick] [--json PATH]

Variants, each with moving traffic and its generator's default parameters:

* ``<generator>``: flat (relief 0, the paper's setup for the neighbourhood), for every
  generator of the scene registry;
* ``<generator>_terrain``: the same on the terrain block of scenes/hilly.yaml (24 m of
  relief, hills of 110 m), for every generator that takes terrain
  (``config.scene.TERRAIN_GENERATORS``);
* ``neighborhood_<streets>`` and ``neighborhood_<streets>_terrain``: each street network
  of the neighbourhood other than the grid (``config.scene.STREETS``), flat and on terrain;
* ``hilly``: scenes/hilly.yaml itself (terrain and building variety).

Interleaved rounds (every variant once per round, the order rotating); prints the
median wall and CPU seconds of a build, the ratio of the wall time to the same
generator flat, and parts / triangles / largest part / ground range / atlas size.
Figures ``<variant>.wall_s``, ``.cpu_s``, ``.ratio``, ``.parts``, ``.triangles``,
``.largest_part`` for every variant, and ``slowest`` (its name), ``slowest_wall_s``,
``slowest_cpu_s`` (``--quick``: one round).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "bench"))
from benchlib import Report, add_common_args, load_average, rotated  # noqa: E402


def variants() -> dict:
    """Variant name -> (generator it is compared with, SceneConfig)."""
    from swarmgen.config import SceneConfig, load_yaml
    from swarmgen.config import scene as scene_cfg
    from swarmgen.tools.scene_preview import generator_names

    hilly = load_yaml(SceneConfig, ROOT / "scenes" / "hilly.yaml")
    gens = sorted(generator_names(), key=lambda g: (g != "neighborhood", g))  # the default first
    out = {}
    for g in gens:
        flat = SceneConfig(generator=g, traffic="moving")
        out[g] = (g, flat)
        if g in scene_cfg.TERRAIN_GENERATORS:
            out[f"{g}_terrain"] = (g, replace(flat, terrain=hilly.terrain))
    base = out["neighborhood"][1]
    for s in getattr(scene_cfg, "STREETS", ()):
        if s != "grid":
            net = replace(base, neighborhood=replace(base.neighborhood, streets=s))
            out[f"neighborhood_{s}"] = ("neighborhood", net)
            out[f"neighborhood_{s}_terrain"] = ("neighborhood", replace(net, terrain=hilly.terrain))
    out["hilly"] = ("neighborhood", hilly)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    add_common_args(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.rounds = 1
    rep = Report("terrain", argv)

    from swarmgen.config import rng_for
    from swarmgen.scene import build_scene
    from swarmgen.scene.terrain import scene_ground

    cfgs = variants()
    names = list(cfgs)
    wall = {k: [] for k in names}
    cpu = {k: [] for k in names}
    scenes = {}
    for r in range(a.rounds):
        for k in rotated(names, r):
            t0, c0 = time.perf_counter(), time.process_time()
            scenes[k] = build_scene(cfgs[k][1], rng_for(a.seed, "scene"))
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
            if r < a.rounds - 1:
                scenes[k] = None  # keep one scene of each variant in memory at most
    rep.print(f"scene seed {a.seed}; moving traffic; build: median of {a.rounds} interleaved rounds; "
              f"{os.cpu_count()} CPUs, load {load_average()}")
    rep.print()
    rows = []
    for k in names:
        s, g = scenes[k], cfgs[k][0]
        w = statistics.median(wall[k])
        h = scene_ground(s)
        lo, hi = s.bounds
        grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 101), np.linspace(lo[1], hi[1], 101)), -1)
        ground = h.height(grid)
        rows.append([k,
                     rep.figure(f"{k}.wall_s", w, ".2f"),
                     rep.figure(f"{k}.cpu_s", statistics.median(cpu[k]), ".2f"),
                     rep.figure(f"{k}.ratio", w / statistics.median(wall[g]), ".2f"),
                     rep.figure(f"{k}.parts", len(s.parts)),
                     rep.figure(f"{k}.triangles", s.n_triangles),
                     rep.figure(f"{k}.largest_part", max(len(p.faces) for p in s.parts)),
                     f"{ground.min():.1f} .. {ground.max():.1f}",
                     " x ".join(map(str, s.textures["atlas"].shape[:2]))])
    rep.table(["variant", "wall s", "CPU s", "wall / flat", "parts", "triangles", "largest part", "ground m",
               "atlas texels"], rows)
    rep.print()
    rep.print("(wall / flat: the variant's median wall time over that of its generator flat; terrain: "
              "scenes/hilly.yaml's block)")
    slow = max(names, key=lambda k: statistics.median(wall[k]))
    rep.print(f"slowest build: {rep.figure('slowest', slow)}, "
              f"{rep.figure('slowest_wall_s', statistics.median(wall[slow]), '.2f')} s wall, "
              f"{rep.figure('slowest_cpu_s', statistics.median(cpu[slow]), '.2f')} s CPU (goal: at most 10 s)")
    rep.save(a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
