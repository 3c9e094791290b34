"""Running a campaign: validate, record the runs, render every missing shard, summarise.

Resumable like ``swarmgen render``: rerunning the same (or a grown) campaign into the
same directory renders only the shards that are missing; finished shards, and the
runs and ids already recorded, are kept.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from ..config import SwarmgenError, rng_for
from ..flight import plan_flight
from ..pipeline.pool import default_workers
from ..pipeline.render import check_memory, check_space, identity, pending_bytes, pending_shards, remove_claims
from ..render.gl import configure
from ..store import clean_stale_temps, init_dataset, load_manifest, missing_shards, shard_frames
from ..store.space import disk_full, is_disk_full
from .executors import EXECUTORS, ShardTask, open_executor, run_dir, shard_memory
from .manifest import check_compatible, record_campaign
from .progress import CampaignProgress
from .spec import CampaignSpec


@dataclass(frozen=True)
class CampaignSummary:
    out: Path
    executor: str
    runs_total: int
    runs_complete: int
    shards_rendered: int
    views: int          # views rendered by this call
    seconds: float
    bytes_on_disk: int

    @property
    def views_per_second(self) -> float:
        return self.views / self.seconds if self.seconds > 0 else float("nan")

    def text(self) -> str:
        return (f"{self.views} views in {self.shards_rendered} shards rendered in {self.seconds:.1f} s "
                f"({self.views_per_second:.1f} views/s, executor {self.executor}); campaign {self.out}: "
                f"{self.runs_complete}/{self.runs_total} runs complete, {self.bytes_on_disk / 1e6:.1f} MB on disk")


def _check_writable(out: Path) -> None:
    """Refuse an --out that cannot be created or written, before anything is written."""
    p = out
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if not p.is_dir():
        raise SwarmgenError(f"--out {out}: {p} is not a directory; choose a directory path")
    if not os.access(p, os.W_OK | os.X_OK):
        raise SwarmgenError(f"--out {out}: {p} is not writable; choose a directory you can write")


def run_campaign(spec: CampaignSpec, out: str | os.PathLike, executor: str = "local", workers: int | None = None,
                 address: str | None = None, progress: bool = True, space_check: bool = True) -> CampaignSummary:
    """Render every missing shard of every run of ``spec`` into ``out`` (see module doc).

    ``executor`` ``local`` uses ``workers`` processes (default: one per CPU); ``ray``
    uses the Ray cluster at ``address`` or a new local Ray instance with ``workers``
    CPUs (an already initialised Ray in this process is used as it is).  Like
    ``render_dataset``, it refuses before writing when the missing shards' estimated
    size exceeds the free space at ``out`` (``space_check=False`` skips that), and a
    full disk during the run stops it with ``DiskFullError`` (finished shards kept).
    """
    out = Path(out)
    if executor not in EXECUTORS:
        raise SwarmgenError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address and executor != "ray":
        raise SwarmgenError(f"--address is for --executor ray (got --executor {executor}); drop it or use ray")
    # everything that can fail on bad input runs before anything is written
    check_compatible(out, spec)
    _check_writable(out)
    if executor == "local" or not address:  # the GL platform of this machine's workers
        configure(spec.base.render.gl)
    if executor == "local":
        biggest = max(spec.runs, key=lambda r: r.config.trajectory.drones * r.config.trajectory.camera.width
                      * r.config.trajectory.camera.height * min(r.config.render.frames_per_shard, r.config.trajectory.frames))
        check_memory(biggest.config, workers or default_workers())
    from ..scene.terrain import FLAT

    for r in spec.runs:  # the flight's parameters are checked before anything is written (over flat
        # ground: a run flying above its terrain gets the scene's field in its own shard tasks)
        plan_flight(r.config.trajectory, rng_for(r.config.seed, "flight"), frames=slice(0, 1), ground=FLAT)
    if space_check:
        check_space([(r.config, pending_shards(r.config, run_dir(out, r.id))) for r in spec.runs], out, "the campaign")
    need = max(shard_memory(r.config) for r in spec.runs)
    prepared = False
    try:
        with open_executor(executor, address, workers, need) as run_tasks:  # Ray: connected before any write
            tasks, remaining, views = _prepare(spec, out)
            prepared = True
            bar = CampaignProgress(remaining, len(spec.runs), views, progress)
            t0 = time.perf_counter()
            try:
                if tasks:
                    try:
                        run_tasks(tasks, bar, workers, address)
                    except Exception as e:
                        if not is_disk_full(e):
                            raise
                        left = pending_bytes([(r.config, run_dir(out, r.id)) for r in spec.runs])
                        raise disk_full(e, out, left, "swarmgen campaign", "finished shards") from None
            finally:
                done_views = bar.n
                bar.close()
        seconds = time.perf_counter() - t0
    finally:
        # after the executor has stopped its workers: temp files of workers stopped
        # mid-write (Ctrl-C, kill, a retried task) belong to dead processes now
        if prepared:
            for r in spec.runs:
                clean_stale_temps(run_dir(out, r.id))
                remove_claims(run_dir(out, r.id))
    complete, size = 0, 0
    for r in spec.runs:
        d = run_dir(out, r.id)
        m = load_manifest(d)
        size += sum(s["bytes"] for s in m.shards.values())
        complete += not missing_shards(d)
    return CampaignSummary(out, executor, len(spec.runs), complete, len(tasks), done_views, seconds, size)


def _prepare(spec: CampaignSpec, out: Path) -> tuple[list[ShardTask], dict[str, int], int]:
    """Record the campaign and initialise every run's dataset; the missing shard tasks,
    the missing shards per run and their views."""
    record_campaign(out, spec)
    tasks: list[ShardTask] = []
    remaining: dict[str, int] = {}
    views = 0
    for r in spec.runs:
        d = run_dir(out, r.id)
        cfg, t = r.config, r.config.trajectory
        init_dataset(d, identity(cfg), cfg.seed, t.frames, t.drones, cfg.render.frames_per_shard)
        todo = missing_shards(d)
        remaining[r.id] = len(todo)
        for i in todo:
            tasks.append(ShardTask(r.id, cfg, str(d), i))
            a, b = shard_frames(t.frames, cfg.render.frames_per_shard, i)
            views += (b - a) * t.drones
    return tasks, remaining, views
