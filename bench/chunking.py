"""HDF5 chunk shape for image arrays: one frame of all drones vs one view per chunk.

    .venv/bin/python bench/chunking.py data/nh16/shard-00000.h5 [--rounds 3] [--json PATH]

Re-writes rgb, depth and segmentation of a real shard (blosc lz4, byte shuffle, as
swarmgen writes) with chunks (1, N, H, W[, 3]) (one frame of all drones) and
(1, 1, H, W[, 3]) (one view, swarmgen's layout) and times, interleaved over
``--rounds`` rounds (layouts and read modes in turn; median): reading whole frames
(``f[name][i]``, what a loader of all drones does) and reading one drone per frame
(``f[name][i, 3]``, a drone subset), through h5py, plus the file sizes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import h5py
import hdf5plugin

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args  # noqa: E402

NAMES = ("rgb", "depth", "segmentation")


def write(path: Path, arrays: dict, per_view: bool) -> None:
    with h5py.File(path, "w") as f:
        for k, a in arrays.items():
            chunks = (1, 1) + a.shape[2:] if per_view else (1,) + a.shape[1:]
            f.create_dataset(k, data=a, chunks=chunks, **hdf5plugin.Blosc(cname="lz4", clevel=5,
                                                                            shuffle=hdf5plugin.Blosc.SHUFFLE))


def read(path: Path, one_drone: bool) -> float:
    t = time.perf_counter()
    with h5py.File(path, "r") as f:
        n = f["rgb"].shape[0]
        for i in range(n):
            for k in NAMES:
                f[k][i, 3] if one_drone else f[k][i]
    return (time.perf_counter() - t) / n * 1000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("shard")
    ap.add_argument("--rounds", type=int, default=3)
    add_common_args(ap)
    args = ap.parse_args(argv)
    rep = Report("chunking", argv)
    with h5py.File(args.shard, "r") as f:
        arrays = {k: f[k][()] for k in NAMES}
    layouts = {"frame": "one frame (1, N, H, W[, 3])", "view": "one view (1, 1, H, W[, 3])"}
    with tempfile.TemporaryDirectory(prefix="swarmgen-bench-chunking-") as tmp:
        paths = {name: Path(tmp) / f"{name}.h5" for name in layouts}
        for name, p in paths.items():
            write(p, arrays, name == "view")
        res = {(name, mode): [] for name in paths for mode in (False, True)}
        for k in range(args.rounds):
            for name in (list(paths) if k % 2 == 0 else list(paths)[::-1]):
                for mode in (False, True):
                    res[(name, mode)].append(read(paths[name], mode))
        size = {name: p.stat().st_size for name, p in paths.items()}
    med = {key: statistics.median(v) for key, v in res.items()}
    F, N = arrays["rgb"].shape[:2]
    rep.print(f"{args.shard}: {F} frames x {N} drones, {arrays['rgb'].shape[2]}x{arrays['rgb'].shape[3]}; "
              f"rgb + depth + segmentation; {args.rounds} interleaved rounds (median)")
    rows = []
    for name, what in layouts.items():
        rows.append([what, rep.figure(f"{name}.mb", size[name] / 1e6, ".1f"),
                     rep.figure(f"{name}.ms_all", med[(name, False)], ".2f"),
                     rep.figure(f"{name}.ms_one", med[(name, True)], ".2f")])
    rep.table(["chunks", "MB", "ms per frame, all drones", "ms per frame, one drone"], rows)
    rep.print()
    all_ = rep.figure("all_speedup", med[("frame", False)] / med[("view", False)], ".2f")
    one = rep.figure("one_speedup", med[("frame", True)] / med[("view", True)], ".2f")
    rep.print(f"read time, frame chunks / view chunks: {all_} (all drones), {one} (one drone); "
              f"size of view chunks {rep.figure('size_change_pct', 100 * (size['view'] / size['frame'] - 1), '+.1f')} %")
    rep.figure("frames", F)
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
