"""The loader's batch path at two git revisions, interleaved in one run (a ratio).

    .venv/bin/python bench/loader_revisions.py DATASET --base c6daa72 [--rounds 5] [--batches 12]

Checks out ``--base`` into a temporary git worktree, then alternates rounds of the same
measurement between that tree and the working tree (each round a fresh process, so
both pay the same warm-up): ``SwarmDataset(DATASET, split="all", ...)`` with the same
work at each revision (its keyword arguments where the revision has them, else the
equivalent transform chain), ``__getitems__`` of batches of 4 frames in a fixed
order, collated into a PyG ``Batch`` as ``SwarmLoader`` does, ``num_workers=0``.  Prints seconds per batch (median of rounds) per mode and
the ratio new / base.  Used for the reader + transforms refactor (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args  # noqa: E402

# run inside each tree: prints {mode: seconds per batch}
INNER = r"""
import inspect, json, sys, time
import numpy as np
import torch_geometric.loader  # noqa: F401
from swarmgen.data import SwarmDataset, collate
root, batches, bs = sys.argv[1], int(sys.argv[2]), 4
keywords = "dtype" in inspect.signature(SwarmDataset.__init__).parameters
if keywords:
    modes = {"uint8 (trainer)": dict(dtype="uint8"), "float": dict(),
             "uint8 112x112": dict(dtype="uint8", size=(112, 112))}
else:
    from swarmgen.data import transforms as T
    graph = [T.RadiusGraph(25.0), T.PoseFeatures()]
    modes = {"uint8 (trainer)": dict(transform=T.Compose(graph)),
             "float": dict(transform=T.Compose([T.Normalize(), T.LongLabels()] + graph)),
             "uint8 112x112": dict(transform=T.Compose([T.Resize((112, 112))] + graph))}
out = {}
for name, kw in modes.items():
    ds = SwarmDataset(root, split="all", **kw)
    order = np.random.default_rng(0).permutation(len(ds))
    collate(ds.__getitems__(list(order[:bs])))  # open files, warm caches
    t = time.perf_counter()
    for b in range(batches):
        idx = [int(i) for i in order[(b * bs) % len(ds):][:bs]]
        if len(idx) < bs:
            idx = [int(i) for i in order[:bs]]
        collate(ds.__getitems__(idx))
    out[name] = (time.perf_counter() - t) / batches
print(json.dumps(out))
"""


def run(tree: Path, dataset: str, batches: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    res = subprocess.run([sys.executable, "-c", INNER, dataset, str(batches)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--base", required=True, help="git revision to compare the working tree with")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--batches", type=int, default=12)
    add_common_args(ap)
    a = ap.parse_args()
    if a.quick:
        a.rounds, a.batches = min(a.rounds, 5), min(a.batches, 8)
    rep = Report("loader_revisions")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(base), a.base],
                       check=True, capture_output=True)
        try:
            times = {"base": [], "new": []}
            for r in range(a.rounds):  # interleaved: base, new, base, new, ...
                for name, tree in (("base", base), ("new", REPO)):
                    times[name].append(run(tree, a.dataset, a.batches))
                print(f"round {r + 1}/{a.rounds} done", file=sys.stderr)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], capture_output=True)
    rep.print(f"loader __getitems__, batches of 4 frames, {a.rounds} interleaved rounds x {a.batches} batches, "
              f"base {a.base} vs the working tree")
    rep.print()
    rows = []
    for mode in times["base"][0]:
        b = statistics.median(t[mode] for t in times["base"])
        n = statistics.median(t[mode] for t in times["new"])
        key = mode.split()[0] + ("_112" if "112" in mode else "")
        rows.append([mode, rep.figure(f"{key}.base_ms", b * 1e3, ".1f") + " ms",
                     rep.figure(f"{key}.new_ms", n * 1e3, ".1f") + " ms", rep.figure(f"{key}.ratio", n / b, ".3f")])
    rep.table(["mode", f"base {a.base[:10]}", "working tree", "new / base"], rows)
    rep.save(a.json)


if __name__ == "__main__":
    main()
