"""Scene build time and size of the neighbourhood: flat (the paper's), on terrain, and
on terrain with building variety (scenes/hilly.yaml), side by side.

    .venv/bin/python bench/terrain.py [--rounds 3] [--seed 0]

Interleaved rounds (flat, terrain, hilly, flat, ...) on the default 440 m map with
moving traffic; prints the median wall and CPU seconds per variant and the ratio to
flat, and parts / triangles / largest part / atlas size of each.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def variants():
    from swarmgen.config import SceneConfig
    from swarmgen.config.base import load_yaml

    hilly = load_yaml(SceneConfig, ROOT / "scenes" / "hilly.yaml")
    flat = SceneConfig(traffic="moving")
    return {"flat": flat, "terrain": replace(flat, terrain=hilly.terrain), "hilly.yaml": hilly}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    from swarmgen.config import rng_for
    from swarmgen.scene import build_scene

    cfgs = variants()
    wall = {k: [] for k in cfgs}
    cpu = {k: [] for k in cfgs}
    scenes = {}
    for _ in range(a.rounds):
        for k, cfg in cfgs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            scenes[k] = build_scene(cfg, rng_for(a.seed, "scene"))
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    base = np.median(wall["flat"])
    print(f"{'variant':12s} {'wall s':>7s} {'cpu s':>7s} {'ratio':>6s} {'parts':>6s} {'triangles':>10s} "
          f"{'max/part':>8s} {'relief m':>8s} {'atlas px':>11s}")
    for k, s in scenes.items():
        w = np.median(wall[k])
        print(f"{k:12s} {w:7.2f} {np.median(cpu[k]):7.2f} {w / base:6.2f} {len(s.parts):6d} {s.n_triangles:10d} "
              f"{max(len(p.faces) for p in s.parts):8d} {np.ptp(s.bounds[:, 2]):8.1f} "
              f"{'x'.join(map(str, s.textures['atlas'].shape[:2])):>11s}")
    print(f"({a.rounds} interleaved rounds, seed {a.seed}, median; 440 m map, moving traffic)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
