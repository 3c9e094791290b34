"""What a campaign will make: runs, views, and estimated disk size and render time.

Nothing is rendered: the estimates scale the figures of the last recorded `make bench`
run (:mod:`.bench_rates`, generated from bench/results/latest.json by bench/make_doc.py;
docs/benchmarks.md shows the same run), so they are those of the machine that ran it.
A run of the planner measures nothing itself: it stays instant, needs no OpenGL (a
campaign can be planned on a login node) and gives the same answer every time.

The model (:class:`Reference`):

* a view costs one worker ``view_seconds x ((1 - pixel_share) + pixel_share x pixels /
  224²)``: geometry and draw calls do not shrink with the image, pixels do;
  ``pixel_share`` is bench/render_profile.py's pixel cost over its whole view;
* a run builds its scene once in every worker process that renders one of its shards:
  bench/render.py's build of the default scene, scaled by map area;
* the workers start once per campaign (:data:`WORKER_START_SECONDS`, an allowance);
* disk: the benchmarked job's bytes per view, scaled by pixels.

``view_seconds`` is the one unknown: it is chosen so that the model, applied to the
job bench/dataset.py timed (`swarmgen render` of the default config, a whole command
in a child process), gives that job's measured wall time.  Whatever the allowance for
start-up gets wrong is then absorbed at the benchmarked job's size.

On N machines of that kind the time divides by about N (shards are independent;
see docs/campaigns.md for the reasoning).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..config import DatasetConfig
from . import bench_rates
from .ids import canonical_params
from .spec import CampaignSpec, RunSpec

REF_WORKERS = 2  # the workers of one reference machine (2 cores)
WORKER_START_SECONDS = 5.0  # allowance: spawn, imports and GL context of the workers, once per campaign


@dataclass(frozen=True)
class Reference:
    """The calibrated model: a 224² view's worker-seconds, the share of it that scales
    with pixels, bytes per 224² view, scene-build seconds per km² (see the module doc)."""

    view_seconds: float
    pixel_share: float
    bytes_per_view: float
    scene_seconds_per_km2: float
    source: str

    @property
    def views_per_second(self) -> float:
        """A 224² view's rate on one reference machine (its workers together), builds excluded."""
        return REF_WORKERS / self.view_seconds


REF_PIXELS = 224 * 224


def benchmarked_job(rates=bench_rates) -> RunSpec:
    """The job bench/dataset.py timed: the default config with its frames and drones."""
    cfg = DatasetConfig()
    traj = dataclasses.replace(cfg.trajectory, frames=rates.JOB_FRAMES, drones=rates.JOB_DRONES)
    return RunSpec("benchmarked-job", {}, dataclasses.replace(cfg, trajectory=traj))


def calibrate(rates=bench_rates) -> Reference:
    """The :class:`Reference` whose estimate of :func:`benchmarked_job` on
    ``rates.JOB_WORKERS`` workers is ``rates.JOB_SECONDS``.

    The estimate grows strictly with ``view_seconds`` (piecewise linearly), so bisection
    finds it.  If the job's fixed costs in the model (start, scene builds) already reach
    its measured time, there is nothing to solve for and the job's whole time is spread
    over its views instead (the estimate then errs high, never at zero).
    """
    job = benchmarked_job(rates)
    cam, (sx, sy) = job.config.trajectory.camera, job.config.scene.neighborhood.size
    scene_per_km2 = rates.SCENE_SECONDS / (sx * sy / 1e6)
    pixel_share = min(max(rates.PIXEL_MS / rates.VIEW_MS, 0.0), 1.0)
    pixels = cam.width * cam.height
    source = (f"estimates scale `make bench` of {rates.DATE} ({rates.MACHINE}; docs/benchmarks.md): "
              f"`swarmgen render`, {job.views:,} views at {cam.width}x{cam.height}, {rates.JOB_SECONDS:.1f} s "
              f"on {rates.JOB_WORKERS} workers; scene build {rates.SCENE_SECONDS:.1f} s; "
              f"pixels {100 * pixel_share:.0f} % of a view")

    def ref(v: float) -> Reference:
        return Reference(v, pixel_share, rates.JOB_BYTES / job.views * REF_PIXELS / pixels, scene_per_km2, source)

    def seconds(v: float) -> float:
        return campaign_seconds([estimate_run(job, ref(v))], workers=rates.JOB_WORKERS)

    hi = rates.JOB_WORKERS * rates.JOB_SECONDS / job.views  # every second of the job spent on views
    if seconds(0.0) >= rates.JOB_SECONDS:
        return ref(hi)
    lo = 0.0
    while seconds(hi) < rates.JOB_SECONDS:  # the tail of the last wave can make hi too small
        lo, hi = hi, 2 * hi
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if seconds(mid) < rates.JOB_SECONDS else (lo, mid)
    return ref((lo + hi) / 2)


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


def estimate_run(run: RunSpec, ref: Reference | None = None) -> RunEstimate:
    ref = REFERENCE if ref is None else ref
    cfg = run.config
    cam = cfg.trajectory.camera
    scale = cam.width * cam.height / REF_PIXELS
    sx, sy = cfg.scene.neighborhood.size
    per_view = ref.view_seconds * ((1 - ref.pixel_share) + ref.pixel_share * scale)  # one worker's time
    return RunEstimate(run, run.views * ref.bytes_per_view * scale, run.views * per_view,
                       ref.scene_seconds_per_km2 * sx * sy / 1e6)


def plan_campaign(spec: CampaignSpec) -> list[RunEstimate]:
    return [estimate_run(r) for r in spec.runs]


def campaign_seconds(estimates: list[RunEstimate], machines: int = 1, workers: int | None = None) -> float:
    """Wall time on ``machines`` reference machines (2 workers each; or on ``workers``
    workers): all worker-seconds (scene builds grow with the workers a run is spread
    over) over the workers, plus the workers' start and the last wave of shards, which
    can leave workers idle."""
    workers = REF_WORKERS * machines if workers is None else workers
    if not estimates:
        return 0.0
    work = sum(e.worker_seconds(workers) for e in estimates)
    longest_shard = max(e.view_seconds / e.run.n_shards + e.scene_seconds for e in estimates)
    tail = longest_shard if sum(e.run.n_shards for e in estimates) > workers else 0.0
    return max(work / workers, longest_shard) + tail / 2 + WORKER_START_SECONDS


REFERENCE = calibrate()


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
    lines.append(REFERENCE.source)
    return "\n".join(lines)
