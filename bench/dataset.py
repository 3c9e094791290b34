"""Whole commands: `swarmgen render` of a 16-drone dataset, then `swarmgen corrupt` of it.

    .venv/bin/python bench/dataset.py [--frames 1400] [--drones 16] [--workers 2]
        [--out DIR] [--no-corrupt] [--quick] [--json PATH]

Runs, each in a child process as a user would (defaults otherwise: MuJoCo, baked
shadows, msaa 0, blosc, 50 frames per shard, 224 x 224):

    swarmgen render --drones D --frames F --workers W --out DIR --no-progress
    swarmgen corrupt DIR --types mb,mb+sn --workers W --no-progress   (intensities 1,3,5)

and prints for each: views, files, wall time (the child's whole life: imports, GL
start, scene builds, writes), views/s, bytes on disk, and the peak resident memory
of the largest process (``ru_maxrss`` of the child and its waited-for descendants,
what ``/usr/bin/time -v`` reports).  ``--frames 1400`` is the paper's dataset
(22,400 views); ``--quick`` renders 200 frames (3,200 views) and prints the rate
extrapolated to 22,400 views.  ``--out`` keeps the dataset (other benchmarks read
it); without it a temporary directory is used and deleted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER_VIEWS = 16 * 1400


def swarmgen_cmd() -> list[str]:
    exe = Path(sys.executable).parent / "swarmgen"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "swarmgen.cli.main"]


def timed_child(cmd: list[str]) -> tuple[float, float]:
    """(wall seconds, peak RSS GB of the largest process) of ``cmd``; raises on failure."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=ROOT)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit status {p.returncode}")
    return wall, ru.ru_maxrss * 1024 / 1e9


def disk_bytes(paths) -> int:
    return sum(p.stat().st_size for p in paths if p.is_file())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=1400)
    ap.add_argument("--drones", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="keep the dataset here (must not exist)")
    ap.add_argument("--no-corrupt", action="store_true", help="skip the corrupt command")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.frames = min(args.frames, 200)
    rep = Report("dataset", argv)
    if args.out is not None and args.out.exists():
        raise SystemExit(f"--out {args.out}: already exists; give a new directory")
    tmp = None
    if args.out is None:
        tmp = Path(tempfile.mkdtemp(prefix="swarmgen-bench-dataset-"))
        out = tmp / "data"
    else:
        out = args.out
    try:
        cmd = swarmgen_cmd() + ["render", "--drones", str(args.drones), "--frames", str(args.frames),
                                "--workers", str(args.workers), "--out", str(out), "--no-progress"]
        rep.print("$ " + " ".join(["swarmgen"] + cmd[len(swarmgen_cmd()):]))
        wall, rss = timed_child(cmd)
        shards = sorted(out.glob("shard-*.h5"))
        views = args.drones * args.frames
        rows = [["render", rep.figure("render.views", views, ","), rep.figure("render.files", len(shards)),
                 rep.figure("render.seconds", wall, ".0f"), rep.figure("render.rate", views / wall, ".1f"),
                 rep.figure("render.gb", disk_bytes(shards) / 1e9, ".2f"), rep.figure("render.rss_gb", rss, ".2f")]]
        if not args.no_corrupt:
            cmd = swarmgen_cmd() + ["corrupt", str(out), "--types", "mb,mb+sn", "--workers", str(args.workers),
                                    "--no-progress"]
            rep.print("$ " + " ".join(["swarmgen"] + cmd[len(swarmgen_cmd()):]))
            wall_c, rss_c = timed_child(cmd)
            files = sorted((out / "variants").rglob("*.h5"))
            cviews = views * 2 * 3  # mb, mb+sn x intensities 1, 3, 5
            rows.append(["corrupt (mb, mb+sn x 1, 3, 5)", rep.figure("corrupt.views", cviews, ","),
                         rep.figure("corrupt.files", len(files)), rep.figure("corrupt.seconds", wall_c, ".0f"),
                         rep.figure("corrupt.rate", cviews / wall_c, ".0f"),
                         rep.figure("corrupt.gb", disk_bytes(files) / 1e9, ".2f"),
                         rep.figure("corrupt.rss_gb", rss_c, ".2f")])
        rep.print()
        rep.table(["command", "views", "files", "wall s", "views/s", "GB on disk", "peak RSS GB"], rows)
        if views != PAPER_VIEWS:
            rep.print()
            rep.print(f"at these rates the paper's {PAPER_VIEWS:,} views would take "
                      f"{rep.figure('render.paper_minutes', PAPER_VIEWS / (views / wall) / 60, '.1f')} min to render"
                      + ("" if args.no_corrupt else
                         f" and {rep.figure('corrupt.paper_minutes', PAPER_VIEWS * 6 / (cviews / wall_c) / 60, '.1f')}"
                         " min to corrupt")
                      + " (extrapolated: fixed start-up costs are spread over fewer views here)")
        rep.figure("frames", args.frames)
        rep.figure("workers", args.workers)
        rep.save(args.json)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
