"""Run every benchmark of ``bench/``, print one summary table, record the figures.

    .venv/bin/python bench/run_all.py [--full] [--only NAME ...] [--out bench/results/latest.json]
    make bench                                       # the same, default sizes

Runs each script in a child process, one after the other (never two at once: they
would time each other), with ``--json`` so that every figure it prints is also
recorded.  The default sizes (each script's ``--quick``; they are printed in the
commands below and in the results file) finish in about 10-15 minutes on a 2-core
machine; ``--full`` uses each script's own defaults (the paper's 22,400-view dataset
and 134,400 corrupted views, swarms up to 1024 drones; ~25 GB on disk, much longer).

First ``bench/dataset.py`` renders and corrupts a 16-drone dataset into a temporary
directory; ``storage``, ``chunking``, ``corrupt`` and ``loader`` read it; it is
deleted at the end.  The results file holds the date, the machine (CPU model,
cores, memory, OpenGL renderer, library versions, git commit, load average before
and after), every script's command, wall time, figures and printed lines, and the
summary table; ``bench/make_doc.py`` writes docs/benchmarks.md from it (and
``tests/bench`` checks that the doc is that output).  The results file is only
written when every benchmark succeeded.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.append(str(BENCH))
from benchlib import load_average  # noqa: E402

# (name, script, arguments in the default run, arguments with --full); {data} is the
# dataset bench/dataset.py wrote, {shard} its first shard
BENCHMARKS = [
    ("dataset", "dataset.py", ["--quick", "--out", "{data}"], ["--out", "{data}"]),
    ("render", "render.py", ["--quick"], []),
    ("render_revisions", "render_revisions.py", ["--base", "0ee5b1a", "--quick"], ["--base", "0ee5b1a"]),
    ("render_profile", "render_profile.py", ["--quick"], []),
    # whole render jobs against 45e33f7: a view decoded into a new View, copied, the scene updated per view
    ("job_revisions", "job_revisions.py", ["--base", "45e33f7", "--frames", "200", "--repeat", "1"],
     ["--base", "45e33f7"]),
    ("truths", "truths.py", ["--frames", "25", "--rounds", "2"], ["--frames", "50", "--rounds", "3"]),
    ("labels", "labels.py", [], ["--frames", "50"]),
    ("districts", "districts.py", [], []),
    ("terrain", "terrain.py", ["--quick"], []),
    ("flight", "flight.py", ["--quick"], ["--full"]),
    ("render_backends", "render_backends.py", ["--quick"], []),
    ("render_accuracy", "render_accuracy.py", ["--quick"], []),
    ("storage", "storage.py", ["{shard}", "--frames", "10"], ["{shard}", "--frames", "10"]),
    ("chunking", "chunking.py", ["{shard}"], ["{shard}"]),
    ("corrupt", "corrupt.py", ["--data", "{data}"], ["--data", "{data}"]),
    ("loader", "loader.py", ["--data", "{data}", "--quick"], ["--data", "{data}"]),
    # the loader's batch path against c6daa72, the last commit before it became a reader + transforms
    ("loader_revisions", "loader_revisions.py", ["{data}", "--base", "c6daa72", "--quick"],
     ["{data}", "--base", "c6daa72"]),
    ("depth_resize", "depth_resize.py", ["--quick"], []),
    ("fusion", "fusion.py", ["--quick"], []),
    ("campaign", "campaign.py", [], []),
]

# the summary table: (benchmark, figure key, what it is)
SUMMARY = [
    ("dataset", "render.rate", "swarmgen render, 16 drones, 2 workers: views/s (whole command)"),
    ("dataset", "corrupt.rate", "swarmgen corrupt mb,mb+sn x 1,3,5, 2 workers: views/s"),
    ("render", "baked_msaa0.raw", "raw rasteriser (Renderer.draw), defaults: views/s"),
    ("render", "baked_msaa0.view", "View records, defaults: views/s"),
    ("render", "job1.raw_per_job", "raw / render job with 1 worker"),
    ("render", "speedup.paired_raw", "raw rate, optimisations (culling) on / off, paired per view"),
    ("render", "baked_msaa4.raw_vs_first", "raw rate with msaa 4 / msaa 0"),
    ("render_revisions", "median_ratio", "default renderer per-view time, now / before conditions + traffic"),
    ("job_revisions", "w1.speedup", "swarmgen render (200 frames, 1 worker): time at 45e33f7 / now"),
    ("job_revisions", "w2.speedup", "swarmgen render (200 frames, 2 workers): time at 45e33f7 / now"),
    ("truths", "all.cost_vs_default", "render job with --modalities all / default, per view"),
    ("labels", "labels_ratio", "detection labels of a 16-drone frame / its render (median)"),
    ("districts", "downtown.view_ratio", "downtown / neighborhood View rate"),
    ("terrain", "slowest_wall_s", "slowest scene build of every generator, flat or on terrain (s)"),
    ("flight", "sim_vs_render_pct", "whole 16-drone quadrotor flight: simulation / render time (%)"),
    ("render_backends", "ratio.raw", "pyrender / MuJoCo, raw rate"),
    ("render_accuracy", "mujoco.depth_median_err_mm", "MuJoCo depth vs ray cast, median error (mm)"),
    ("render_accuracy", "pyrender.depth_median_err_mm", "pyrender depth vs ray cast, median error (mm)"),
    ("render_accuracy", "mujoco.class_agree_pct", "MuJoCo class ids = ray cast (% of hit pixels)"),
    ("storage", "blosc.ratio", "blosc compression ratio (uncompressed / stored)"),
    ("storage", "blosc.read_mbs", "blosc read MB/s"),
    ("chunking", "one_speedup", "one drone per frame: frame-chunk time / view-chunk time"),
    ("corrupt", "mb.3.ratio", "motion blur level 3: imagecorruptions time / swarmgen time"),
    ("corrupt", "mb+sn.3.ratio", "mb+sn level 3: imagecorruptions time / swarmgen time"),
    ("loader", "loader_uint8_0.samples_s", "SwarmLoader uint8, 0 workers: samples/s"),
    ("loader", "loader_uint8_0.raw_per", "raw h5py rate / SwarmLoader uint8 rate"),
    ("loader", "loader_uint8_0.decode_per", "decode floor rate / SwarmLoader uint8 rate"),
    ("loader_revisions", "uint8.ratio", "loader batch time, reader + transforms / before (uint8)"),
    ("depth_resize", "x3.nearest.absrel", "resized depth (nearest, from 3x) AbsRel vs a native render"),
    ("fusion", "256.ca_per_gat", "256 drones: cross-attention / graph attention time"),
    ("campaign", "ray_per_local", "campaign: Ray / local executor views/s"),
]


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def gl_renderer() -> str:
    """The OpenGL renderer and version string swarmgen's default platform gives (child process)."""
    code = ("from swarmgen.render.gl import configure; p = configure('auto'); import mujoco; "
            "c = mujoco.GLContext(16, 16); c.make_current(); from OpenGL import GL; "
            "print(p.upper() + ': ' + GL.glGetString(GL.GL_RENDERER).decode() + ', OpenGL ' "
            "+ GL.glGetString(GL.GL_VERSION).decode()); c.free()")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    return out.stdout.strip().splitlines()[-1] if out.returncode == 0 and out.stdout.strip() else "no OpenGL"


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in _read("/proc/cpuinfo").splitlines()
                if line.startswith("model name")), platform.processor() or platform.machine())
    mem = next((int(line.split()[1]) * 1024 for line in _read("/proc/meminfo").splitlines()
                if line.startswith("MemTotal")), 0)
    versions = {}
    for mod in ("numpy", "mujoco", "pyrender", "h5py", "trimesh", "torch", "torch_geometric", "ray"):
        out = subprocess.run([sys.executable, "-c", f"import {mod}; print({mod}.__version__)"],
                             capture_output=True, text=True, cwd=ROOT)
        versions[mod] = out.stdout.strip() or "not installed"
    git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True)
    gpu = shutil.which("nvidia-smi")
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gb": round(mem / 2**30, 1),
            "gl": gl_renderer(), "gpu": "present (nvidia-smi found)" if gpu else "none",
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version(),
            "versions": versions,
            "git": git.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")}


def summary_table(results: dict) -> str:
    m = results["machine"]
    lines = [f"make bench, {results['date']} ({results['mode']} sizes, {results['total_seconds'] / 60:.1f} min): "
             f"{m['cpu']}, {m['cores']} cores, {m['memory_gb']} GiB, {m['gl']}, GPU: {m['gpu']}; "
             f"load average before {results['load_before']}, after {results['load_after']}",
             "",
             "| benchmark | figure | value |",
             "|---|---|---|"]
    for bench, key, what in SUMMARY:
        fig = results["benchmarks"].get(bench, {}).get("figures", {}).get(key)
        lines.append(f"| {bench} | {what} | {fig['text'] if fig else 'not run'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", action="store_true", help="each script's full default sizes (long; ~25 GB)")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME",
                    help=f"run these only (dataset is added when needed): {', '.join(b[0] for b in BENCHMARKS)}")
    ap.add_argument("--out", type=Path, default=None,
                    help="results file (default bench/results/latest.json; full.json with --full; "
                         "partial.json with --only)")
    ap.add_argument("--tmp", type=Path, default=None, help="where the temporary dataset goes")
    args = ap.parse_args(argv)
    names = [b[0] for b in BENCHMARKS]
    todo = names if args.only is None else [n for n in names if n in args.only]
    unknown = sorted(set(args.only or []) - set(names))
    if unknown:
        print(f"--only: unknown benchmark {unknown[0]!r}; valid: {', '.join(names)}", file=sys.stderr)
        return 2
    if args.out is None:
        args.out = BENCH / "results" / ("partial.json" if args.only else "full.json" if args.full else "latest.json")
    needs_data = {"storage", "chunking", "corrupt", "loader"}
    if needs_data & set(todo) and "dataset" not in todo:
        todo.insert(0, "dataset")

    date = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    results = {"date": date, "mode": "full" if args.full else "default", "load_before": load_average(),
               "machine": machine(), "benchmarks": {}}
    print(f"{date}: {results['machine']['cpu']}, {results['machine']['cores']} cores, "
          f"{results['machine']['memory_gb']} GiB, {results['machine']['gl']}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # kill: stop the child, delete the dataset
    work = Path(tempfile.mkdtemp(prefix="swarmgen-bench-", dir=args.tmp))
    failed = []
    t_all = time.perf_counter()
    try:
        subs = {"data": str(work / "data"), "shard": str(work / "data" / "shard-00000.h5")}
        for name, script, quick, full in BENCHMARKS:
            if name not in todo:
                continue
            extra = [a.format(**subs) for a in (full if args.full else quick)]
            out_json = work / f"{name}.json"
            cmd = [sys.executable, str(BENCH / script), *extra, "--json", str(out_json)]
            shown = " ".join(["bench/" + script] + [a.replace(str(work), "$TMP") for a in extra])
            print(f"\n=== {name}: {shown}", flush=True)
            t = time.perf_counter()
            rc = subprocess.run(cmd, cwd=ROOT).returncode
            seconds = time.perf_counter() - t
            if rc != 0 or not out_json.exists():
                print(f"=== {name}: FAILED (exit status {rc})", flush=True)
                failed.append(name)
                continue
            rec = json.loads(out_json.read_text())
            rec.update(command=shown, seconds=round(seconds, 1))
            results["benchmarks"][name] = rec
            print(f"=== {name}: {seconds:.0f} s", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    results["total_seconds"] = round(time.perf_counter() - t_all, 1)
    results["load_after"] = load_average()
    results["summary"] = summary_table(results)
    print("\n" + results["summary"])
    if failed:
        print(f"\nfailed: {', '.join(failed)}; {args.out} not written", file=sys.stderr)
        return 1
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    os.replace(tmp, args.out)
    print(f"\nresults: {args.out} (docs/benchmarks.md: .venv/bin/python bench/make_doc.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
