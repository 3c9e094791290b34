"""Cost and storage of the optional truths (``swarmgen render --modalities``) against the default.

    .venv/bin/python bench/truths.py [--frames 25] [--drones 16] [--rounds 2] [--quick] [--json PATH]

Default scene and flight (seed 0), 224 x 224, MuJoCo, 1 worker, one shard of
``--frames`` frames (a shard's first and last frame render their neighbour frame for
the flow, 2 extra frames per shard: 8 % at 25 frames, 4 % at the default 50).  Each
round runs ``render_dataset`` with the default modalities and with ``all`` (order
alternating), then once each truth alone; all in this
process, with the scene built before the timing and one warm-up job with ``all``
(per-scene tables of the truths, e.g. the face planes and the BEV tiles, are built
once per process, as a campaign worker builds them once).  Cost = job seconds / the default
job's seconds of the same round (median over rounds).  Storage per view: the
compressed bytes (blosc, as written) of each dataset in the shard divided by its
views, read back with h5py.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, alternating  # noqa: E402

from swarmgen.config import DatasetConfig, RenderConfig  # noqa: E402
from swarmgen.config.render import TRUTH_MODALITIES  # noqa: E402
from swarmgen.pipeline.render import close_renderers, job_scene, render_dataset  # noqa: E402
from swarmgen.render.gl import configure  # noqa: E402


def job(cfg, modalities) -> tuple[float, dict[str, int]]:
    import h5py
    import hdf5plugin  # noqa: F401

    c = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, modalities=modalities))
    with tempfile.TemporaryDirectory(prefix="swarmgen-bench-truths-") as tmp:
        t = time.perf_counter()
        render_dataset(c, tmp, progress=False)
        seconds = time.perf_counter() - t
        sizes = {}
        for shard in sorted(Path(tmp).glob("shard-*.h5")):
            with h5py.File(shard) as f:
                for name, ds in f.items():
                    if isinstance(ds, h5py.Dataset):
                        sizes[name] = sizes.get(name, 0) + ds.id.get_storage_size()
    return seconds, sizes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--drones", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=2)
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.frames, args.rounds = min(args.frames, 10), 1
    rep = Report("truths", argv)
    configure("auto")
    base = DatasetConfig()
    cfg = dataclasses.replace(base, trajectory=dataclasses.replace(base.trajectory, frames=args.frames,
                                                                     drones=args.drones),
                              render=dataclasses.replace(RenderConfig(), frames_per_shard=args.frames))
    job_scene(cfg)  # built once, outside the timing (as a campaign worker reuses it)
    job(cfg, ("all",))  # warm-up: renderer, shaders, traffic cache, the truths' per-scene tables
    default_mods, all_mods = RenderConfig().modalities, ("all",)
    times: dict[str, list[float]] = {"default": [], "all": [], **{m: [] for m in TRUTH_MODALITIES}}
    ratios: dict[str, list[float]] = {k: [] for k in times if k != "default"}
    sizes = {}
    for k in range(args.rounds):
        run = {}
        for name in alternating(["default", "all"], k):
            run[name], s = job(cfg, default_mods if name == "default" else all_mods)
            sizes.update(s)
        for m in TRUTH_MODALITIES:
            run[m], _ = job(cfg, (m,))
        for name, sec in run.items():
            times[name].append(sec)
            if name != "default":
                ratios[name].append(sec / run["default"])
    close_renderers()
    views = args.frames * args.drones
    rep.print(f"render_dataset, default scene, {args.drones} drones x {args.frames} frames "
              f"({rep.figure('views', views)} views) at "
              f"{cfg.trajectory.camera.width}x{cfg.trajectory.camera.height}, 1 worker, one shard; "
              f"{args.rounds} round(s), medians")
    rows = [["default (rgb, depth, segmentation, instance)",
             rep.figure("default.seconds", statistics.median(times["default"]), ".1f"),
             rep.figure("default.views_per_second", views / statistics.median(times["default"]), ".1f"), "1.00"]]
    for name in list(TRUTH_MODALITIES) + ["all"]:
        sec = statistics.median(times[name])
        rows.append([f"+ {name}" if name != "all" else "all",
                     rep.figure(f"{name}.seconds", sec, ".1f"),
                     rep.figure(f"{name}.views_per_second", views / sec, ".1f"),
                     rep.figure(f"{name}.cost_vs_default", statistics.median(ratios[name]), ".2f")])
    rep.table(["modalities", "job seconds", "views/s", "cost / default (same round)"], rows)
    rep.print()
    order = ["rgb", "depth", "segmentation", "instance", "normals", "flow_forward", "flow_backward",
             "flow_valid", "covisibility", "overlap"]
    srows = [[name, rep.figure(f"storage.{name}", sizes[name] / views / 1e3, ".1f")] for name in order if name in sizes]
    rep.table(["dataset", "kB per view (blosc, as stored)"], srows)
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
