"""HDF5 chunk shape for image arrays: one frame of all drones vs one view per chunk.

    .venv/bin/python bench/chunking.py data/nh16/shard-00000.h5

Re-writes rgb, depth and segmentation of a real shard (blosc, as swarmgen writes)
with chunks (1, N, H, W[, 3]) and (1, 1, H, W[, 3]) and times, interleaved over 3
rounds (median): reading whole frames (what SwarmDataset does) and reading one
drone per frame (a drone subset), plus the file size.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import h5py
import hdf5plugin
import numpy as np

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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("shard")
    args = ap.parse_args()
    with h5py.File(args.shard, "r") as f:
        arrays = {k: f[k][()] for k in NAMES}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"frame (1,N,H,W)": Path(tmp) / "frame.h5", "view (1,1,H,W)": Path(tmp) / "view.h5"}
        write(paths["frame (1,N,H,W)"], arrays, False)
        write(paths["view (1,1,H,W)"], arrays, True)
        res = {(name, mode): [] for name in paths for mode in (False, True)}
        for _ in range(3):
            for name, p in paths.items():
                for mode in (False, True):
                    res[(name, mode)].append(read(p, mode))
        print(f"{args.shard}: {arrays['rgb'].shape[0]} frames x {arrays['rgb'].shape[1]} drones")
        print(f"{'chunks':18s} {'MB':>7s} {'ms/frame (all drones)':>22s} {'ms/frame (1 drone)':>19s}")
        for name, p in paths.items():
            print(f"{name:18s} {p.stat().st_size / 1e6:7.1f} {statistics.median(res[(name, False)]):22.2f} "
                  f"{statistics.median(res[(name, True)]):19.2f}")


if __name__ == "__main__":
    main()
