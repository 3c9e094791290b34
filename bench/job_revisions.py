"""Whole render jobs at two git revisions, run alternately, and the data they write compared.

    .venv/bin/python bench/job_revisions.py --base 45e33f7 [--frames 200] [--workers 1 2]
        [--repeat 2] [--quick] [--json PATH]

Extracts ``swarmgen/`` of ``--base`` (``git archive``) into a temporary directory and
runs ``swarmgen render --frames F --workers W`` (the default config otherwise: the
paper's scene, flight, camera and renderer) once with that package and once with the
working tree's, in fresh processes, alternating which goes first, ``--repeat`` times
per worker count.  Each run's rate is the command's own figure (views / seconds of
``render_dataset``: scene builds, rendering, shard writing); the speed-up is the median
over the runs of (base seconds / new seconds) of the pair run back to back, which a
shared machine's load disturbs less than rates taken minutes apart.  The paper's
22,400 views are priced at each revision's median rate.  The first pair's datasets
are compared array by array (every dataset of every shard file): a faster job must
write the same data.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (registers the blosc filter the shards use)

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, load_average  # noqa: E402

PAPER_VIEWS = 16 * 1400
_RATE = re.compile(r"(\d+) views in (\d+) shards rendered in ([0-9.]+) s")


def extract(base: str, into: Path) -> None:
    """``swarmgen/`` of git revision ``base`` under ``into`` (an importable package)."""
    data = subprocess.run(["git", "archive", "--format=tar", base, "swarmgen"], cwd=REPO,
                          capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")


def run_job(pythonpath: Path, out: Path, frames: int, workers: int) -> tuple[int, float, float]:
    """(views, render_dataset seconds, wall seconds of the whole command)."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--frames",
                        str(frames), "--workers", str(workers), "--no-progress"], env=env, cwd=pythonpath,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    m = _RATE.search(p.stdout + p.stderr)
    if p.returncode or not m:
        raise SystemExit(f"bench/job_revisions.py: swarmgen render failed under {pythonpath}:\n{p.stdout}{p.stderr}")
    return int(m.group(1)), float(m.group(3)), wall


def same_data(a: Path, b: Path) -> tuple[bool, int]:
    """(every dataset of every shard equal, number of arrays compared)."""
    fa, fb = sorted(a.glob("shard-*.h5")), sorted(b.glob("shard-*.h5"))
    if [f.name for f in fa] != [f.name for f in fb] or not fa:
        return False, 0
    n = 0
    for x, y in zip(fa, fb):
        with h5py.File(x, "r") as hx, h5py.File(y, "r") as hy:
            names = []
            hx.visititems(lambda k, v: names.append(k) if isinstance(v, h5py.Dataset) else None)  # noqa: B023
            other = []
            hy.visititems(lambda k, v: other.append(k) if isinstance(v, h5py.Dataset) else None)  # noqa: B023
            if sorted(names) != sorted(other):
                return False, n
            for k in names:
                u, v = hx[k][()], hy[k][()]
                if u.dtype != v.dtype or u.shape != v.shape or u.tobytes() != v.tobytes():
                    return False, n
                n += 1
    return True, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="45e33f7", help="git revision to compare the working tree with")
    ap.add_argument("--frames", type=int, default=200, help="frames per job (16 drones each)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2, help="pairs of runs per worker count")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.frames, args.repeat = min(args.frames, 100), 1
    rep = Report("job_revisions", argv)
    load0 = load_average()
    base_rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    runs = {(w, r): [] for w in args.workers for r in ("base", "new")}
    ratios = {w: [] for w in args.workers}
    checked = None
    with tempfile.TemporaryDirectory(prefix="swarmgen-bench-jobrev-") as tmp:
        tmp = Path(tmp)
        extract(args.base, tmp / "base")
        paths = {"base": tmp / "base", "new": REPO}
        for w in args.workers:
            for k in range(args.repeat):
                order = ("base", "new") if (k + len(ratios[w])) % 2 == 0 else ("new", "base")
                secs = {}
                for rev in order:
                    out = tmp / f"out-{rev}"
                    shutil.rmtree(out, ignore_errors=True)
                    views, s, wall = run_job(paths[rev], out, args.frames, w)
                    runs[w, rev].append((views, s, wall))
                    secs[rev] = s
                ratios[w].append(secs["base"] / secs["new"])
                if checked is None:
                    checked = same_data(tmp / "out-base", tmp / "out-new")
    load1 = load_average()
    rep.print(f"swarmgen render --frames {args.frames} (16 drones, default config) at {args.base} ({base_rev}) "
              f"and the working tree, {args.repeat} pair(s) per worker count, order alternating; "
              f"load average {load0} -> {load1}")
    rows = []
    for w in args.workers:
        rate = {r: statistics.median(v / s for v, s, _ in runs[w, r]) for r in ("base", "new")}
        rows.append([w, rep.figure(f"w{w}.views", runs[w, "new"][0][0], ","),
                     rep.figure(f"w{w}.base_rate", rate["base"], ".1f"), rep.figure(f"w{w}.new_rate", rate["new"], ".1f"),
                     rep.figure(f"w{w}.speedup", statistics.median(ratios[w]), ".2f"),
                     " / ".join(f"{x:.2f}" for x in ratios[w]),
                     rep.figure(f"w{w}.paper_base_s", PAPER_VIEWS / rate["base"], ".0f"),
                     rep.figure(f"w{w}.paper_new_s", PAPER_VIEWS / rate["new"], ".0f")])
    rep.table(["workers", "views per job", f"{base_rev} views/s", "working tree views/s",
               "speed-up (median of pairs)", "per pair", f"paper's 22,400 views at {base_rev}, s",
               "at the working tree, s"], rows)
    ok, n = checked
    rep.print(f"first pair's datasets: {rep.figure('arrays_compared', n, ',')} arrays compared, "
              f"{'all identical' if ok else 'DIFFERENT'}")
    rep.save(args.json)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
