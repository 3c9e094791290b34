"""The default renderer's per-view cost at two git revisions, in one process, pose by pose (a ratio).

    .venv/bin/python bench/render_revisions.py --base 0ee5b1a [--views 240] [--repeat 2] [--json PATH]

Extracts ``swarmgen/`` of ``--base`` (``git archive``) into a temporary directory as
the package ``swarmgen_base`` (its module-path strings, such as the backend registry's,
rewritten to that name), imports it beside the working tree's ``swarmgen``, builds the
default scene and MuJoCo renderer (baked shadows, msaa 0, the default condition) with
each, checks that both render the same arrays for one pose, then renders every one of
``--views`` poses of the default flight with both back to back (order alternating,
``--repeat`` passes) and prints the median of the per-view time ratios new / base, the
ratio of median times and the ratio of total times.  Pose-by-pose pairs are what a
loaded machine disturbs least.  Used for "the default's own speed unchanged" of the
conditions work (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import io
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, load_average  # noqa: E402


def extract(base: str, into: Path) -> None:
    """``swarmgen/`` of git revision ``base`` as package ``into/swarmgen_base``."""
    data = subprocess.run(["git", "archive", "--format=tar", base, "swarmgen"], cwd=REPO,
                          capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into)  # our own repository's files
    pkg = into / "swarmgen"
    for f in pkg.rglob("*.py"):
        text = f.read_text()
        new = text.replace('"swarmgen.', '"swarmgen_base.').replace("'swarmgen.", "'swarmgen_base.")
        if new != text:
            f.write_text(new)
    pkg.rename(into / "swarmgen_base")


def default_renderer(pkg: str):
    """(renderer, poses) of package ``pkg`` (``swarmgen`` or ``swarmgen_base``)."""
    import importlib

    config = importlib.import_module(f"{pkg}.config")
    scene_mod = importlib.import_module(f"{pkg}.scene")
    render = importlib.import_module(f"{pkg}.render")
    flight = importlib.import_module(f"{pkg}.flight")
    cfg = config.DatasetConfig()
    scene = scene_mod.build_scene(cfg.scene, config.rng_for(cfg.scene_seed, "scene"))
    plan = flight.plan_flight(cfg.trajectory, config.rng_for(cfg.seed, "flight"))
    return render.make_renderer("mujoco", scene, cfg.trajectory.camera), plan.world_from_camera.reshape(-1, 4, 4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="git revision to compare the working tree with")
    ap.add_argument("--views", type=int, default=240, help="poses spread over the default flight")
    ap.add_argument("--repeat", type=int, default=2, help="passes over the poses")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.views, args.repeat = min(args.views, 120), 1
    rep = Report("render_revisions", argv)
    tmp = tempfile.mkdtemp(prefix="swarmgen-bench-rev-")  # kept until the end: modules import lazily
    try:
        return measure(args, rep, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def measure(args, rep: Report, tmp: str) -> int:
    extract(args.base, Path(tmp))
    sys.path.insert(0, tmp)
    base, poses = default_renderer("swarmgen_base")
    new, poses_new = default_renderer("swarmgen")
    assert np.array_equal(poses, poses_new), "the two revisions plan different flights"
    pick = poses[np.linspace(0, len(poses) - 1, args.views).astype(int)]
    for r in (base, new):
        for T in pick[:3]:
            r.render(T)
    a, b = base.render(pick[len(pick) // 2]), new.render(pick[len(pick) // 2])
    same = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("rgb", "depth", "segmentation", "instance"))
    times = {"base": [], "new": []}
    for k, T in enumerate(np.concatenate([pick] * args.repeat)):
        for name, r in ((("base", base), ("new", new)) if k % 2 == 0 else (("new", new), ("base", base))):
            t = time.perf_counter()
            r.render(T)
            times[name].append(time.perf_counter() - t)
    base.close()
    new.close()
    o, n = np.array(times["base"]), np.array(times["new"])
    rep.print(f"default scene, MuJoCo, baked, msaa 0, default condition; {len(o)} views each, pose by pose "
              f"(order alternating); base {args.base} vs the working tree; load average {load_average()}")
    rep.print(f"same arrays at both revisions: {rep.figure('same_arrays', same)}")
    rep.table(["", "base", "working tree", "new / base"], [
        ["median ms per view", f"{1e3 * np.median(o):.2f}", f"{1e3 * np.median(n):.2f}",
         rep.figure("ratio_of_medians", float(np.median(n) / np.median(o)), ".3f")],
        ["total s", f"{o.sum():.1f}", f"{n.sum():.1f}", rep.figure("ratio_of_sums", float(n.sum() / o.sum()), ".3f")],
        ["median of per-view ratios", "", "", rep.figure("median_ratio", float(statistics.median(n / o)), ".3f")],
    ])
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
