"""SwarmDataset throughput beside the raw h5py read rate of the same bytes.

Usage::

    .venv/bin/python bench/loader.py [--data DIR] [--samples 200] [--rounds 3] [--workers 0 1 2]
        [--quick] [--json PATH]

(``--repeat N`` is the same as ``--rounds N``.)

``--data`` defaults to ``data/nh16`` when it exists; otherwise a 16-drone 224 x 224
dataset of ``--frames`` (100) frames is rendered into a temporary directory first
(``swarmgen render`` in a subprocess; deleted at the end).

Measured, for the same fixed list of ``--samples`` frames (a seeded shuffle of the
dataset's frames, cycled if it has fewer; every measurement reads the same frames in
the same order; the loaders get the list as their ``sampler``):

* ``raw``: one process opens the shard files with h5py and reads
  ``rgb``, ``depth`` and ``segmentation`` of each frame (``f[name][local]``: HDF5
  chunk read + filter decode, nothing else);
* ``decode``: the loader's floor: the same arrays decoded by ``swarmgen.data.reader.
  ViewReader`` (compressed chunk bytes -> c-blosc -> a reused buffer), nothing else;
* ``loader``: ``SwarmLoader(SwarmDataset(root, split="all", modalities=("rgb", "depth",
  "segmentation"), transform=chain), batch_size=4, sampler=frames)`` with ``num_workers``
  0, 1, 2 (persistent workers), for the ``float`` chain ``[Normalize, LongLabels,
  RadiusGraph(25), PoseFeatures]`` (normalised float32 images) and the ``uint8`` chain
  ``[RadiusGraph(25), PoseFeatures]`` (stored bytes; normalise on the device); plus
  PyG's own ``DataLoader`` over the same dataset (it re-collates the samples) for
  comparison;
* ``unchecked``: the uint8 loader, 0 workers, with the per-sample invariant checks
  (finite rigid poses, class ids in the table) switched off: their cost;
* ``--step-ms S`` (default 25): the uint8 loaders again with a consumer that sleeps S
  ms per batch, standing in for a training step that waits on a GPU: what workers buy
  when the main process is not free to load.

Round 0 warms the page cache and the workers and is discarded; then ``--rounds``
rounds run every measurement once, in an order rotated each round (interleaved, so
machine noise hits all alike).  The table gives the median samples/s (one sample =
one frame of all drones), images/s (samples x drones), raw/loader = raw rate /
loader rate (1.0 = no overhead over h5py reading the same bytes) and decode/loader =
decode-floor rate / loader rate (1.0 = the loader does nothing but decode chunks).
``--quick`` (what ``make bench`` uses): workers 0 and 2 only.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py  # noqa: E402
import hdf5plugin  # noqa: E402,F401  (blosc filter)
import numpy as np  # noqa: E402
import torch  # noqa: E402

# PyG imports torch._dynamo and triton; loading triton's LLVM after Mesa's llvmpipe
# (a render in this process) segfaults, so import it first (we also render in a
# subprocess).
import torch_geometric.loader  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.append(str(ROOT / "bench"))
from benchlib import Report, add_common_args, rotated  # noqa: E402

from swarmgen.data import SwarmDataset, SwarmLoader  # noqa: E402
from swarmgen.data import transforms as T  # noqa: E402
from swarmgen.data.reader import ViewReader  # noqa: E402
from swarmgen.store import load_manifest  # noqa: E402

MODALITIES = ("rgb", "depth", "segmentation")


def chain(dtype: str) -> T.Compose:
    """The bench's transform chains: ``float`` (normalised images, int64 labels) or ``uint8``."""
    graph = [T.RadiusGraph(25.0), T.PoseFeatures()]
    return T.Compose(([T.Normalize(), T.LongLabels()] if dtype == "float" else []) + graph)


class Unchecked(SwarmDataset):
    """SwarmDataset without the per-sample invariant checks (to price them)."""

    def _check_poses(self, *args) -> None:
        pass

    def _check_classes(self, *args) -> None:
        pass


def ensure_data(args) -> tuple[Path, Path | None]:
    """(dataset dir, temporary dir to delete or None)."""
    if args.data is not None:
        return args.data, None
    default = ROOT / "data" / "nh16"
    if (default / "manifest.json").exists():
        return default, None
    tmp = Path(tempfile.mkdtemp(prefix="swarmgen-bench-loader-"))
    out = tmp / "nh16"
    cmd = [sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--drones", "16",
           "--frames", str(args.frames), "--width", "224", "--height", "224", "--workers", "2", "--no-progress"]
    print(f"rendering {args.frames} frames x 16 drones at 224x224 into {out} ...", flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True)
    print(f"  done in {time.perf_counter() - t0:.0f} s", flush=True)
    return out, tmp


def frame_list(root: Path, samples: int, seed: int = 0) -> list[int]:
    n = load_manifest(root).n_frames
    order = np.random.default_rng(seed).permutation(n)
    return [int(order[i % n]) for i in range(samples)]


class Raw:
    """h5py reads of rgb, depth, segmentation of each frame; files opened once."""

    def __init__(self, root: Path):
        self.root, self.m = root, load_manifest(root)
        self.files: dict[int, h5py.File] = {}

    def run(self, frames: list[int]) -> tuple[int, int]:
        nbytes = 0
        for frame in frames:
            shard, local = divmod(frame, self.m.frames_per_shard)
            if shard not in self.files:
                self.files[shard] = h5py.File(self.root / self.m.shards[shard]["file"], "r")
            nbytes += self.read(shard, local)
        return len(frames), nbytes

    def read(self, shard: int, local: int) -> int:
        f = self.files[shard]
        return sum(f[name][local].nbytes for name in MODALITIES)

    def close(self):
        for f in self.files.values():
            f.close()


class Decode(Raw):
    """ViewReader into one reused buffer per array: chunk fetch + blosc decode only."""

    def __init__(self, root: Path):
        super().__init__(root)
        self.readers: dict[int, dict[str, ViewReader]] = {}
        self.bufs: dict[str, np.ndarray] = {}

    def read(self, shard: int, local: int) -> int:
        if shard not in self.readers:
            f = self.files[shard]
            self.readers[shard] = {name: ViewReader(f[name]) for name in MODALITIES}
            for name in MODALITIES:
                self.bufs.setdefault(name, np.empty(f[name].shape[1:], f[name].dtype))
        for name in MODALITIES:
            self.readers[shard][name].read(local, None, self.bufs[name])
        return sum(self.bufs[name].nbytes for name in MODALITIES)


class Loader:
    def __init__(self, root: Path, frames: list[int], dtype: str, workers: int, batch_size: int,
                 kind: str = "swarm", step_ms: float = 0.0, checks: bool = True):
        self.ds = (SwarmDataset if checks else Unchecked)(root, split="all", modalities=MODALITIES,
                                                          transform=chain(dtype))
        n = load_manifest(root).n_frames
        if len(self.ds) != n:
            raise SystemExit(f"{root}: split='all' has {len(self.ds)} samples, the manifest {n} frames")
        cls = SwarmLoader if kind == "swarm" else torch_geometric.loader.DataLoader
        self.loader = cls(self.ds, batch_size=batch_size, sampler=list(frames), num_workers=workers,
                          persistent_workers=workers > 0)
        self.n_drones = len(self.ds.drones)
        self.step = step_ms / 1000.0

    def run(self, frames) -> tuple[int, int]:
        n = 0
        for batch in self.loader:
            n += batch.num_graphs
            assert batch.rgb.shape[0] == batch.num_graphs * self.n_drones
            assert batch.edge_index.shape[0] == 2
            if self.step:
                time.sleep(self.step)
        return n, 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=None, help="dataset directory (default data/nh16 or render one)")
    ap.add_argument("--frames", type=int, default=100, help="frames to render when no dataset is given")
    ap.add_argument("--samples", type=int, default=200, help="samples per measurement (>= 200 recommended)")
    ap.add_argument("--rounds", "--repeat", type=int, default=3, help="timed interleaved rounds (median reported)")
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--step-ms", type=float, default=25.0, help="simulated training step per batch (0 = skip)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.workers = [w for w in args.workers if w != 1] or [0]
    rep = Report("loader", argv)

    root, tmp = ensure_data(args)
    try:
        m = load_manifest(root)
        frames = frame_list(root, args.samples)
        cfg = m.config
        cam = cfg["trajectory"]["camera"]
        stored = sum(r["bytes"] for r in m.shards.values()) / m.n_frames
        decoded = m.n_drones * cam["height"] * cam["width"] * (3 + 4 + 1)
        rep.print(f"data {root}: {m.n_drones} drones, {cam['width']}x{cam['height']}, {m.n_frames} frames, "
                  f"compression {cfg['render'].get('compression', '?')}; {stored / 1e6:.2f} MB/frame on disk, "
                  f"{decoded / 1e6:.2f} MB/frame of rgb+depth+segmentation decoded")
        rep.print(f"{os.cpu_count()} CPUs, torch {torch.__version__} ({torch.get_num_threads()} threads), "
                  f"{args.samples} samples per measurement, batch {args.batch_size}, "
                  f"1 warm-up + {args.rounds} interleaved rounds")

        runs: dict[tuple, object] = {("raw", "-", "-"): Raw(root), ("decode", "-", "-"): Decode(root)}
        for dtype in ("float", "uint8"):
            for w in args.workers:
                runs[("loader", dtype, w)] = Loader(root, frames, dtype, w, args.batch_size)
        runs[("pyg", "uint8", 0)] = Loader(root, frames, "uint8", 0, args.batch_size, kind="pyg")
        runs[("unchecked", "uint8", 0)] = Loader(root, frames, "uint8", 0, args.batch_size, checks=False)
        if args.step_ms > 0:
            for w in args.workers:
                runs[("step", "uint8", w)] = Loader(root, frames, "uint8", w, args.batch_size,
                                                    step_ms=args.step_ms)
        times: dict[tuple, list[float]] = {k: [] for k in runs}
        keys = list(runs)
        for rnd in range(args.rounds + 1):
            order = rotated(keys, rnd)
            for key in order:
                t0 = time.perf_counter()
                n, _ = runs[key].run(frames)
                dt = time.perf_counter() - t0
                assert n == len(frames), (key, n)
                if rnd > 0:
                    times[key].append(len(frames) / dt)
            print(f"  round {rnd}{' (warm-up)' if rnd == 0 else ''} done", flush=True)
        runs[("raw", "-", "-")].close()
        runs[("decode", "-", "-")].close()

        rate = {k: statistics.median(v) for k, v in times.items()}
        raw, floor = rate[("raw", "-", "-")], rate[("decode", "-", "-")]
        rows = []
        for key in keys:
            what = {"raw": "raw h5py read (rgb+depth+seg), 1 process",
                    "decode": "chunk decode only (ViewReader), 1 process",
                    "loader": "SwarmDataset + SwarmLoader",
                    "pyg": "SwarmDataset + torch_geometric DataLoader",
                    "unchecked": "SwarmLoader without per-sample checks",
                    "step": f"SwarmLoader, consumer busy {args.step_ms:g} ms/batch"}[key[0]]
            name = "_".join(str(k) for k in key if k != "-")
            lo, hi = min(times[key]), max(times[key])
            rows.append([what, key[1], key[2], rep.figure(f"{name}.samples_s", rate[key], ".1f"),
                         rep.figure(f"{name}.images_s", rate[key] * m.n_drones, ".0f"),
                         rep.figure(f"{name}.raw_per", raw / rate[key], ".2f"),
                         rep.figure(f"{name}.decode_per", floor / rate[key], ".2f"),
                         f"{lo:.1f}..{hi:.1f}"])
        rep.print()
        rep.table(["path", "dtype", "workers", "samples/s", "images/s", "raw/loader", "decode/loader",
                   "min..max samples/s"], rows)
        if args.step_ms > 0:
            rep.print(f"\n(busy-consumer rows: the ceiling is {args.batch_size} / {args.step_ms:g} ms = "
                      f"{rep.figure('step_ceiling', args.batch_size / args.step_ms * 1000, '.0f')} samples/s, "
                      "reached only if loading overlaps the step)")
        checks = rate[("unchecked", "uint8", 0)] / rate[("loader", "uint8", 0)] - 1.0
        rep.print(f"per-sample checks (poses, class ids) cost "
                  f"{rep.figure('checks_cost_pct', 100 * checks, '.1f')} % of the uint8 0-worker rate")
        rep.figure("samples", args.samples)
        rep.figure("rounds", args.rounds)
        rep.save(args.json)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
