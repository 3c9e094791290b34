"""Which rule keeps resized depth honest: area averaging vs nearest vs min of valid.

    .venv/bin/python bench/depth_resize.py [--drones 8] [--frames 12] [--size 96]

Renders one flight natively at SIZE x SIZE and at 2x and 3x that size (same seed,
scene and poses), resizes the large depth maps down to SIZE with each rule, and
compares them with the native render, which is the truth at SIZE (the rasteriser
samples each pixel's centre):

- median |d / d_native - 1| over pixels valid in both,
- % of those pixels more than 10 % off (depths no surface at that pixel has: the
  averages across occlusion edges),
- % of pixels whose validity (sky or not) disagrees with the native render,
- AbsRel (mean |d / d_native - 1|): what a model predicting the native depth exactly
  would score against the resized target,
- % of valid resized pixels whose depth is no depth (within 5 %) of any source pixel
  of their footprint that has the pixel's resized class (segmentation resized by
  nearest, as the loader does): a depth and a label describing different points.

``area`` is the rule the loader used before (validity-weighted area average, computed
here); ``nearest`` and ``min`` are swarmgen.data.transforms.Resize's ``depth=`` rules.
With 3x the output pixel centre is a source pixel centre, so nearest can be exact; with
2x it falls between four source pixels.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args  # noqa: E402

from swarmgen.config import (  # noqa: E402
    CameraConfig,
    DatasetConfig,
    RenderConfig,
    TrajectoryConfig,
)
from swarmgen.store import load_manifest, read_shard  # noqa: E402


def render(out: Path, size: int, drones: int, frames: int) -> dict:
    from swarmgen.pipeline.render import render_dataset

    traj = TrajectoryConfig(drones=drones, frames=frames, camera=CameraConfig(width=size, height=size))
    cfg = DatasetConfig(seed=0, trajectory=traj, render=RenderConfig(frames_per_shard=frames))
    render_dataset(cfg, out, progress=False)
    m = load_manifest(out)
    s = read_shard(out / m.shards[0]["file"])
    return {"depth": s.depth.reshape(-1, size, size), "seg": s.segmentation.reshape(-1, size, size)}


def area(depth: np.ndarray, n: int) -> np.ndarray:
    """The old loader's rule: average of the valid depths, valid if most of the pixel was."""
    out = np.empty((len(depth), n, n), np.float32)
    for i, d in enumerate(depth):
        valid = (d > 0).astype(np.float32)
        num = cv2.resize(d * valid, (n, n), interpolation=cv2.INTER_AREA)
        den = cv2.resize(valid, (n, n), interpolation=cv2.INTER_AREA)
        out[i] = np.where(den > 0.5, num / np.maximum(den, 1e-6), 0)
    return out


def rules(depth: np.ndarray, n: int) -> dict[str, np.ndarray]:
    import torch

    from swarmgen.data import SwarmData
    from swarmgen.data import transforms as T

    out = {"area": area(depth, n)}
    for rule in ("nearest", "min"):
        d = torch.from_numpy(depth[:, None].copy())
        data = SwarmData(num_nodes=len(depth), depth=d, depth_valid=d > 0)
        out[rule] = T.Resize((n, n), depth=rule)(data).depth[:, 0].numpy()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=8)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--size", type=int, default=96)
    add_common_args(ap)
    a = ap.parse_args()
    if a.quick:
        a.drones, a.frames = min(a.drones, 6), min(a.frames, 8)
    rep = Report("depth_resize")
    n = a.size
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        native = render(Path(tmp) / "native", n, a.drones, a.frames)
        big = {f: render(Path(tmp) / f"x{f}", f * n, a.drones, a.frames) for f in (2, 3)}
    truth = native["depth"]
    rep.print(f"depth resize rules vs a native {n}x{n} render ({a.drones} drones x {a.frames} frames, "
              f"{truth.size} pixels per rule; rendered in {time.perf_counter() - t0:.0f} s)")
    rep.print()
    rows = []
    for f, b in big.items():
        src = f"{f * n}x{f * n}"
        idx = np.minimum(np.floor((np.arange(n) + 0.5) * f).astype(int), f * n - 1)  # nearest-exact
        seg = b["seg"][:, idx][:, :, idx]
        # footprints: (V, n, n, f*f) source depths and classes of each output pixel
        V = len(truth)
        fd = b["depth"].reshape(V, n, f, n, f).transpose(0, 1, 3, 2, 4).reshape(V, n, n, f * f)
        fs = b["seg"].reshape(V, n, f, n, f).transpose(0, 1, 3, 2, 4).reshape(V, n, n, f * f)
        for rule, d in rules(b["depth"], n).items():
            both = (d > 0) & (truth > 0)
            rel = np.abs(d[both] / truth[both] - 1)
            off = np.zeros_like(both)
            off[both] = rel > 0.10
            same = (np.abs(fd / np.maximum(d[..., None], 1e-6) - 1) < 0.05) & (fs == seg[..., None]) & (fd > 0)
            valid = d > 0
            mismatch = valid & ~same.any(-1)
            key = f"x{f}.{rule}"
            rows.append([src, rule, rep.figure(f"{key}.median_rel", float(np.median(rel)), ".5f"),
                         rep.figure(f"{key}.absrel", float(rel.mean()), ".4f"),
                         rep.figure(f"{key}.off10_pct", float(100 * off[both].mean()), ".2f") + " %",
                         rep.figure(f"{key}.validity_pct", float(100 * ((d > 0) != (truth > 0)).mean()), ".2f") + " %",
                         rep.figure(f"{key}.mismatch_pct", float(100 * mismatch.sum() / max(valid.sum(), 1)), ".2f") + " %"])
    rep.table(["resized from", "rule", "median rel err", "AbsRel", "> 10 % off", "validity differs",
               "depth/label mismatch"], rows)
    rep.save(a.json)


if __name__ == "__main__":
    main()
