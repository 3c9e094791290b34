"""Compare shard compressions on a real shard: size, write and read throughput.

Usage::

    .venv/bin/python bench/storage.py data/demo/shard-00000.h5 [--frames 10] [--rounds 3]
        [--tmp DIR] [--json PATH]

Re-encodes the shard's arrays (its first ``--frames`` frames; default all) with each compression (none, lzf, gzip, blosc) into a
temporary directory and prints, per compression, the median over ``--rounds``
interleaved rounds (the order rotates each round) of:

* bytes on disk and ratio (bytes of ``none`` / bytes: higher is smaller);
* write MB/s: uncompressed bytes / time of :func:`write_shard` (includes fsync + rename);
* read MB/s and ms/frame: uncompressed bytes / time to open the shard and read all
  modalities frame by frame through :class:`ShardReader`, as a data loader would.

Reads come from the page cache (just written), so they measure decode cost, not disk.
Needs only ``swarmgen.store`` (and numpy, h5py, hdf5plugin).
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
from benchlib import Report, add_common_args, rotated  # noqa: E402

from swarmgen.store import COMPRESSIONS, ShardReader, read_shard, write_shard  # noqa: E402
from swarmgen.store.shard import SCHEMA  # noqa: E402


def bench_one(data, path: Path, compression: str) -> dict:
    t0 = time.perf_counter()
    write_shard(path, data, compression)
    t_write = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ShardReader(path) as r:
        frames = [r.read(frames=[i]) for i in range(r.n_frames)]
    t_read = time.perf_counter() - t0
    return {"bytes": path.stat().st_size, "write": t_write, "read": t_read, "frames": frames}


def check_equal(data, frames, compression: str) -> None:
    for name in SCHEMA:
        ref = getattr(data, name)
        got = frames[0].intrinsics if name == "intrinsics" else [getattr(f, name)[0] for f in frames]
        if name != "intrinsics":
            ok = all(g.tobytes() == ref[i].tobytes() for i, g in enumerate(got))
        else:
            ok = got.tobytes() == ref.tobytes()
        if not ok:
            raise SystemExit(f"{compression}: {name} did not round-trip bit for bit")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("shard", type=Path, help="a swarmgen shard (.h5)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved repetitions (median reported)")
    ap.add_argument("--tmp", type=Path, default=None, help="directory for the re-encoded files")
    ap.add_argument("--frames", type=int, default=None, help="use the shard's first N frames (default all)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    rep = Report("storage", argv)

    data = read_shard(args.shard, frames=None if args.frames is None else slice(0, args.frames))
    start = int(data.attrs["frame_start"])
    data = dataclasses.replace(data, attrs={**data.attrs, "frame_stop": start + data.n_frames})
    raw = data.nbytes
    F, N = data.n_frames, data.n_drones
    H, W = data.image_size
    rep.print(f"{args.shard}: {rep.figure('frames', F)} frames x {N} drones x {H}x{W}, all modalities, "
              f"{rep.figure('raw_mb', raw / 1e6, '.1f')} MB uncompressed, {args.rounds} interleaved rounds (median); "
              "reads from the page cache")
    results: dict[str, list[dict]] = {c: [] for c in COMPRESSIONS}
    with tempfile.TemporaryDirectory(dir=args.tmp, prefix="swarmgen-bench-") as tmp:
        for rnd in range(args.rounds):
            for comp in rotated(list(COMPRESSIONS), rnd):
                res = bench_one(data, Path(tmp) / f"{comp}.h5", comp)
                if rnd == 0:
                    check_equal(data, res.pop("frames"), comp)
                res.pop("frames", None)
                results[comp].append(res)

    med = {c: {k: statistics.median(r[k] for r in rs) for k in ("bytes", "write", "read")} for c, rs in results.items()}
    base = med["none"]["bytes"]
    rows = []
    for c, m in med.items():
        rows.append([c, rep.figure(f"{c}.bytes", int(m["bytes"]), ","),
                     rep.figure(f"{c}.ratio", base / m["bytes"], ".2f"),
                     rep.figure(f"{c}.write_mbs", raw / m["write"] / 1e6, ".0f"),
                     rep.figure(f"{c}.read_mbs", raw / m["read"] / 1e6, ".0f"),
                     rep.figure(f"{c}.ms_frame", m["read"] / F * 1e3, ".1f")])
    rep.table(["compression", "bytes", "ratio", "write MB/s", "read MB/s", f"ms per {N}-drone frame"], rows)
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
