"""Campaign speed: the same campaign with the local and the Ray executor, side by side.

    .venv/bin/python bench/campaign.py [--campaign campaigns/bench.yaml] [--workers 2] [--rounds 3]
        [--json PATH]

Each round renders the campaign into a fresh directory with ``--executor local``
(``workers`` processes) and with ``--executor ray`` on a fresh local Ray instance
with ``workers`` CPUs (local first on even rounds, Ray first on odd rounds), so both
start cold (worker processes, imports, GL context and
scene builds are inside both timings).  Ray's start (``ray.init``) is timed apart and
shown as well.  Prints views/s per round, the medians and the ratio ray/local
(target >= 0.85), and checks that both executors wrote the same arrays.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "bench"))
from benchlib import Report, add_common_args, alternating  # noqa: E402


def _same_arrays(a: Path, b: Path) -> bool:
    import numpy as np

    from swarmgen.campaign import load_runs
    from swarmgen.store import read_shard

    for ra, rb in zip(load_runs(a), load_runs(b)):
        for p in sorted(ra.path.glob("shard-*.h5")):
            x, y = read_shard(p), read_shard(rb.path / p.name)
            for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera"):
                if not np.array_equal(getattr(x, k), getattr(y, k)):
                    return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--campaign", type=Path, default=ROOT / "campaigns" / "bench.yaml")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    add_common_args(ap)
    args = ap.parse_args(argv)
    rep = Report("campaign", argv)

    import ray

    from swarmgen.campaign import load_campaign, run_campaign
    from swarmgen.campaign.executors import _connect
    from swarmgen.render.gl import configure

    configure("auto")  # before Ray starts, so its workers inherit the choice (as the CLI does)
    spec = load_campaign(args.campaign)
    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    rates: dict[str, list[float]] = {"local": [], "ray": [], "ray incl. start": []}
    starts = []
    try:
        for r in range(args.rounds):
            for executor in alternating(["local", "ray"], r):
                if executor == "local":
                    s = run_campaign(spec, tmp / f"local-{r}", executor="local", workers=args.workers,
                                     progress=False)
                    rates["local"].append(s.views_per_second)
                    print(f"round {r} local: {s.text()}", flush=True)
                    continue
                t0 = time.perf_counter()
                _connect(None, args.workers)
                start = time.perf_counter() - t0
                starts.append(start)
                try:
                    s = run_campaign(spec, tmp / f"ray-{r}", executor="ray", progress=False)
                finally:
                    ray.shutdown()
                rates["ray"].append(s.views_per_second)
                rates["ray incl. start"].append(s.views / (s.seconds + start))
                print(f"round {r} ray:   {s.text()} (+ {start:.1f} s ray.init)", flush=True)
        same = _same_arrays(tmp / "local-0", tmp / "ray-0")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    rep.print(f"campaign {spec.name}: {len(spec.runs)} runs, {rep.figure('views', spec.views, ',')} views, "
              f"{sum(r.n_shards for r in spec.runs)} shard tasks, {args.workers} workers, "
              f"{args.rounds} interleaved rounds")
    keys = {"local": "local", "ray": "ray", "ray incl. start": "ray_with_init"}
    rows = []
    for k, v in rates.items():
        rows.append([k, rep.figure(f"{keys[k]}.rate", statistics.median(v), ".1f"), ", ".join(f"{x:.1f}" for x in v)])
    rep.table(["executor", "views/s (median)", "per round"], rows)
    ratio = statistics.median(rates["ray"]) / statistics.median(rates["local"])
    ratio_start = statistics.median(rates["ray incl. start"]) / statistics.median(rates["local"])
    rep.print(f"ray/local: {rep.figure('ray_per_local', ratio, '.2f')} (target >= 0.85); with ray.init "
              f"({rep.figure('init_s', statistics.median(starts), '.1f')} s): "
              f"{rep.figure('ray_init_per_local', ratio_start, '.2f')}")
    rep.print(f"same arrays with both executors: {rep.figure('same_arrays', 'yes' if same else 'NO')}")
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
