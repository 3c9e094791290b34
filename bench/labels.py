"""Cost of the detection labels against the render of the same frames.

    .venv/bin/python bench/labels.py [--frames 20] [--start 100] [--traffic moving] [--generator NAME]
        [--quick] [--json PATH]

Default scene (seed 0; ``--generator`` another district) with ``--traffic`` (default ``moving``: every frame also poses
the driving vehicles), default flight (16 drones, 224 x 224), MuJoCo backend.  For
``--frames`` consecutive frames from ``--start`` (a shard's stretch of flight), each
frame is first rendered (16 ``Renderer.render`` View records, timed), then its labels
are computed from those views exactly as the render job's truths do
(``swarmgen.pipeline.labels``: ``segmentation_fine``, ``boxes``, ``bev``, each timed),
so every ratio compares times taken side by side on the same frame.  The per-scene
tables (face lookup, plane table, vehicle meshes, BEV rasteriser) are built once
before the timing and reported apart; the BEV's static tiles fill as the window moves
(that cost is inside the per-frame times).  Printed: per truth the median ms per frame
and its median ratio to the frame's render time, and the all-labels ratio (median and
total over total).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, load_average  # noqa: E402

from swarmgen.config import DatasetConfig, rng_for  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.pipeline import labels  # noqa: E402
from swarmgen.pipeline.render import vehicle_table  # noqa: E402
from swarmgen.pipeline.truths import TruthContext, planes_of  # noqa: E402
from swarmgen.render import make_renderer  # noqa: E402
from swarmgen.render.gl import configure  # noqa: E402
from swarmgen.scene import build_scene  # noqa: E402

TRUTHS = (("segmentation_fine", labels.fine_segmentation), ("boxes", labels.vehicle_boxes),
          ("bev", labels.bev_maps))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=20, help="consecutive frames measured")
    ap.add_argument("--start", type=int, default=100, help="first frame of the stretch")
    ap.add_argument("--traffic", default="moving", help="traffic mode of the default scene")
    ap.add_argument("--generator", default=None, help="scene generator (default: the default scene's)")
    ap.add_argument("--gl", default="auto")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.frames = min(args.frames, 8)
    rep = Report("labels", argv)
    configure(args.gl)
    base = DatasetConfig()
    scene_cfg = dataclasses.replace(base.scene, traffic=args.traffic)
    if args.generator:
        scene_cfg = dataclasses.replace(scene_cfg, generator=args.generator)
    cfg = dataclasses.replace(base, scene=scene_cfg)
    traj = cfg.trajectory
    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))
    frames = slice(args.start, args.start + args.frames)
    plan = plan_flight(traj, rng_for(cfg.seed, "flight"), frames=frames)
    if scene.traffic is not None:
        scene.traffic.states(plan.times)  # the simulation up to these times: once per scene, not per frame
    renderer = make_renderer(cfg.render.backend, scene, traj.camera, cfg.render.shadows, args.gl, cfg.render.msaa)
    for T in plan.world_from_camera[0, :3]:  # warm up
        renderer.render(T, time=float(plan.times[0]))

    # the per-scene tables, built once per process and scene (not per frame)
    t = time.perf_counter()
    from swarmgen.config.labels import label_config
    from swarmgen.render.truth.bev import BevRasteriser
    from swarmgen.render.truth.boxes import VehicleMeshes
    from swarmgen.render.truth.fine import FineLookup

    lc = label_config(cfg)
    labels.scene_tables(scene, "fine", lambda: FineLookup(scene))
    labels.scene_tables(scene, "vehicles", lambda: VehicleMeshes(scene))
    labels.scene_tables(scene, ("bev", lc.bev_cell), lambda: BevRasteriser(scene, lc.bev_cell))
    planes_of(scene)
    setup = time.perf_counter() - t

    N, H, W = traj.drones, traj.camera.height, traj.camera.width
    veh = vehicle_table(scene, plan.times)
    render_s, cost = [], {name: [] for name, _ in TRUTHS}
    for f in range(args.frames):
        tm = float(plan.times[f])
        t = time.perf_counter()
        views = [renderer.render(T, time=tm) for T in plan.world_from_camera[f]]
        render_s.append(time.perf_counter() - t)
        one = None if veh is None else {k: (v[f:f + 1] if v.ndim and k in ("position", "heading", "velocity")
                                            else v) for k, v in veh.items()}
        ctx = TruthContext(cfg, scene, args.start + f, args.start + f + 1, plan.times[f:f + 1],
                           plan.world_from_camera[f:f + 1], plan.K,
                           np.stack([v.depth for v in views])[None], np.stack([v.segmentation for v in views])[None],
                           np.stack([v.instance for v in views])[None], one, render_frame=None)
        for name, fn in TRUTHS:
            t = time.perf_counter()
            fn(ctx)
            cost[name].append(time.perf_counter() - t)
    renderer.close()

    render_s = np.array(render_s)
    total = sum(np.array(c) for c in cost.values())
    V = 0 if veh is None else len(veh["instance_id"])
    rep.print(f"{cfg.scene.generator} scene (seed 0, traffic {args.traffic}, {V} vehicles), {N} drones at {W}x{H}, frames "
              f"{args.start}..{args.start + args.frames - 1}, BEV {lc.bev_extent[0]:g} x {lc.bev_extent[1]:g} m at "
              f"{lc.bev_cell:g} m; load average {load_average()}")
    rep.print(f"per-scene tables (once per process): {rep.figure('setup_s', setup, '.2f')} s")
    rows = [["render (16 View records)", rep.figure("render_ms", 1000 * statistics.median(render_s), ".1f"), "1"]]
    for name, _ in TRUTHS:
        c = np.array(cost[name])
        rows.append([name, rep.figure(f"{name}_ms", 1000 * statistics.median(c), ".1f"),
                     rep.figure(f"{name}_ratio", statistics.median(c / render_s), ".3f")])
    rows.append(["all labels", rep.figure("labels_ms", 1000 * statistics.median(total), ".1f"),
                 rep.figure("labels_ratio", statistics.median(total / render_s), ".3f")])
    rep.table(["per 16-drone frame", "median ms", "median of per-frame ratios to the render"], rows)
    rep.print(f"all labels / render, total over total: {rep.figure('labels_ratio_total', total.sum() / render_s.sum(), '.3f')}"
              f"; worst frame: {rep.figure('labels_ratio_max', float((total / render_s).max()), '.3f')}")
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
