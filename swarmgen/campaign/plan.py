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
    """Estimates for one run: bytes on disk, worker-seconds of rendering its views, and
    seconds of one scene build (paid by every worker process that renders a shard of it)."""

    run: RunSpec
    bytes: float
    view_seconds: float
    scene_seconds: float

    def worker_seconds(self, workers: int) -> float:
        """CPU time of the run on ``workers`` workers (each builds the scene at most once)."""
        return self.view_seconds + min(workers, self.run.n_shards) * self.scene_seconds

    @property
    def seconds(self) -> float:
        """Wall time of this run alone on one reference machine (2 workers)."""
        return self.worker_seconds(REF_WORKERS) / REF_WORKERS


def estimate_run(run: RunSpec) -> RunEstimate:
    cfg = run.config
    cam = cfg.trajectory.camera
    px = cam.width * cam.height
    sx, sy = cfg.scene.neighborhood.size
    per_view = REF_WORKERS * (FIXED_SECONDS_PER_VIEW + PIXEL_SECONDS_PER_VIEW * px)  # one worker's time
    return RunEstimate(run, run.views * REF_BYTES_PER_VIEW * px / REF_PIXELS, run.views * per_view,
                       SCENE_SECONDS_PER_KM2 * sx * sy / 1e6)


def plan_campaign(spec: CampaignSpec) -> list[RunEstimate]:
    return [estimate_run(r) for r in spec.runs]


def campaign_seconds(estimates: list[RunEstimate], machines: int = 1) -> float:
    """Wall time on ``machines`` reference machines (2 workers each): all worker-seconds
    (scene builds grow with the workers a run is spread over) over the workers, plus the
    workers' start and the last wave of shards, which can leave workers idle."""
    workers = REF_WORKERS * machines
    if not estimates:
        return 0.0
    work = sum(e.worker_seconds(workers) for e in estimates)
    longest_shard = max(e.view_seconds / e.run.n_shards + e.scene_seconds for e in estimates)
    tail = longest_shard if sum(e.run.n_shards for e in estimates) > workers else 0.0
    return max(work / workers, longest_shard) + tail / 2 + WORKER_START_SECONDS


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
    total_b = sum(e.bytes for e in est)
    shards = sum(r.n_shards for r in spec.runs)
    total_s = campaign_seconds(est, 1)
    more = (f" (~{_duration(campaign_seconds(est, 10))} on 10 such machines)"
            if shards >= 10 * REF_WORKERS * 4 else "")
    lines.append(f"total: {len(est)} runs, {spec.views} views, {shards} shards, ~{_size(total_b)} on disk, "
                 f"~{_duration(total_s)} on one 2-core machine{more}")
    lines.append(RATE_SOURCE)
    return "\n".join(lines)
