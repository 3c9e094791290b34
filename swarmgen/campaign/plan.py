"""What a campaign will make: runs, views, and estimated disk size and render time.

Nothing is rendered: the estimates scale rates measured on this project's reference
machine (2 CPU cores, Mesa llvmpipe, MuJoCo backend, baked shadows, no MSAA, blosc,
2 worker processes), recorded in docs/benchmarks.md and docs/campaigns.md:

* time per view = a fixed cost (geometry, both passes' draw calls) plus a cost per
  pixel.  At 224 x 224 the paper's dataset (22,400 views) renders at 88.5 views/s.  In
  one process on the default scene 32 x 24 views render 1.95x as fast as 224 x 224
  views (119 vs 61 views/s, measured 2026-12-13 with render_shard_data), so a tiny
  view costs about half a 224 x 224 one: :data:`FIXED_SECONDS_PER_VIEW`.
* a run builds its scene once in every worker process that renders one of its shards:
  :data:`SCENE_SECONDS_PER_KM2` per square kilometre of map (~4 s for the default
  440 m map).
* disk: 0.276 MB per view at 224 x 224 (6.19 GB / 22,400 views, blosc), scaled by
  pixels.

On N machines of that kind the time divides by about N (shards are independent;
see docs/campaigns.md for the reasoning).
"""

from __future__ import annotations

from dataclasses import dataclass

from .spec import CampaignSpec, RunSpec

REF_PIXELS = 224 * 224
REF_VIEWS_PER_SECOND = 88.5          # docs/benchmarks.md: paper dataset, 224x224, 2 workers
FIXED_SECONDS_PER_VIEW = 1 / (REF_VIEWS_PER_SECOND * 1.95)  # 32x24 views: ~173 views/s with 2 workers
PIXEL_SECONDS_PER_VIEW = (1 / REF_VIEWS_PER_SECOND - FIXED_SECONDS_PER_VIEW) / REF_PIXELS
REF_BYTES_PER_VIEW = 6.19e9 / 22_400  # docs/benchmarks.md, blosc
SCENE_SECONDS_PER_KM2 = 4.0 / 0.1936  # ~4 s per worker for the 440 m x 440 m default map
REF_WORKERS = 2
WORKER_START_SECONDS = 5.0  # spawn, imports and GL context of the worker processes, once per campaign
RATE_SOURCE = ("estimates scale rates measured on the 2-core reference machine with 2 workers "
               "(docs/benchmarks.md: 88.5 views/s at 224x224, 0.276 MB/view; ~1.95x that per view at 32x24; "
               "~4 s scene build per worker for a 440 m map)")


@dataclass(frozen=True)
class RunEstimate:
    run: RunSpec
    bytes: float
    seconds: float


def estimate_run(run: RunSpec) -> RunEstimate:
    """Estimated bytes on disk and seconds (2 workers, reference machine) of one run."""
    cfg = run.config
    cam = cfg.trajectory.camera
    px = cam.width * cam.height
    sx, sy = cfg.scene.neighborhood.size
    scene_builds = min(REF_WORKERS, run.n_shards)
    seconds = (run.views * (FIXED_SECONDS_PER_VIEW + PIXEL_SECONDS_PER_VIEW * px)
               + scene_builds * SCENE_SECONDS_PER_KM2 * sx * sy / 1e6 / REF_WORKERS)
    return RunEstimate(run, run.views * REF_BYTES_PER_VIEW * px / REF_PIXELS, seconds)


def plan_campaign(spec: CampaignSpec) -> list[RunEstimate]:
    return [estimate_run(r) for r in spec.runs]


def _size(b: float) -> str:
    for unit, k in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= k:
            return f"{b / k:.1f} {unit}"
    return f"{b:.0f} B"


def _duration(s: float) -> str:
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def plan_text(spec: CampaignSpec) -> str:
    """The table printed by ``swarmgen campaign plan``: one line per run, then totals."""
    from .ids import canonical_params

    est = plan_campaign(spec)
    rows = [(e.run.id, canonical_params(e.run.params), f"{e.run.views}", f"{e.run.n_shards}",
             _size(e.bytes), _duration(e.seconds)) for e in est]
    head = ("run id", "parameters", "views", "shards", "disk (est.)", "time (est.)")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:{'>' if i in (2, 3, 4, 5) else '<'}{w}}}" for i, w in enumerate(widths))
    lines = [f"campaign {spec.name!r} ({spec.source}), seed {spec.seed}: {len(est)} runs",
             fmt.format(*head), *(fmt.format(*r) for r in rows)]
    total_b, total_s = sum(e.bytes for e in est), sum(e.seconds for e in est)
    shards = sum(r.n_shards for r in spec.runs)
    total_s += WORKER_START_SECONDS
    more = (f" (~{_duration(total_s / 10 + WORKER_START_SECONDS)} on 10 such machines)"
            if shards >= 10 * REF_WORKERS * 4 else "")
    lines.append(f"total: {len(est)} runs, {spec.views} views, {shards} shards, ~{_size(total_b)} on disk, "
                 f"~{_duration(total_s)} on one 2-core machine{more}")
    lines.append(RATE_SOURCE)
    return "\n".join(lines)
