"""The render job: scene + flight + renderer -> HDF5 shards and a manifest.

Each shard is an independent task whose arrays are a pure function of (config, shard
index) (:func:`.shard_task.render_shard_arrays`): :func:`render_shard` can run in any
process or on any executor, and writes its file atomically.  :func:`render_dataset`
schedules the missing shards over local worker processes, shows progress and returns a
summary.  Each process keeps its scene, renderer and shard arrays in :data:`SHARED`
(:class:`.resources.ShardResources`) from one shard to the next.

Concurrency: shards are claimed with a non-blocking ``flock`` on a per-shard claim
file, so two ``swarmgen render`` commands into one directory split the work instead
of both rendering it; manifest updates take the dataset lock.

Disk space: before writing, the missing shards' estimated size (:func:`shard_bytes`)
must fit in the free space (:func:`check_space`); a full disk during the job (another
writer, an estimate too low) ends it with one :class:`~swarmgen.store.space.DiskFullError`
(the writers in :mod:`swarmgen.store.atomic` leave no temporary file and no HDF5
handle behind), and a rerun resumes.
"""

from __future__ import annotations

import fcntl
import os
import time
from dataclasses import dataclass
from pathlib import Path

from ..config import DatasetConfig, SwarmgenError, rng_for
from ..flight import plan_flight
from ..render.gl import configure
from ..store import (
    ShardData,
    ShardReader,
    clean_stale_temps,
    config_hash,
    init_dataset,
    load_manifest,
    missing_shards,
    record_shard,
    shard_frames,
    shard_name,
    write_shard,
)
from ..store.space import InsufficientSpaceError, disk_full, free_bytes, is_disk_full, mb, stored_bytes
from .pool import run_tasks
from .progress import progress_bar
from .resources import ShardResources
from .shard_task import (  # noqa: F401  (identity, shard_config, vehicle_table: this module's API too)
    ArrayPool,
    frame_views,
    identity,
    render_shard_arrays,
    shard_config,
    vehicle_table,
)
from .truths import TRUTHS

SHARED = ShardResources()  # this process's scene, renderer and shard arrays (module doc)


@dataclass(frozen=True)
class RenderSummary:
    out: Path
    views: int  # views rendered by this call
    shards_rendered: int
    shards_total: int
    shards_complete: int
    seconds: float
    bytes_on_disk: int

    @property
    def views_per_second(self) -> float:
        return self.views / self.seconds if self.seconds > 0 else float("nan")

    def text(self) -> str:
        return (f"{self.views} views in {self.shards_rendered} shards rendered in {self.seconds:.1f} s "
                f"({self.views_per_second:.1f} views/s); dataset {self.out}: {self.shards_complete}/"
                f"{self.shards_total} shards complete, {self.bytes_on_disk / 1e6:.1f} MB on disk")


def job_scene(cfg: DatasetConfig):
    """The scene of ``cfg`` as this process's render job has it (:data:`SHARED`)."""
    return SHARED.scene(cfg)


def close_renderers() -> None:
    """Close this process's live job renderer (its GL context), if any."""
    SHARED.close_renderer()



def flight_ground(cfg: DatasetConfig):
    """The height field the flight needs (``trajectory.path.altitude_reference:
    terrain``: the scene's), or None when it flies above the datum."""
    return SHARED.ground(cfg)


def render_shard_data(cfg: DatasetConfig, index: int, progress=None, arrays: ArrayPool | None = None,
                      resources: ShardResources | None = None) -> ShardData:
    """Render shard ``index`` of the dataset described by ``cfg`` (no files touched):
    :func:`~.shard_task.render_shard_arrays` with the scene and renderer of
    ``resources`` (default :data:`SHARED`, this process's).  ``arrays`` as there."""
    res = SHARED if resources is None else resources
    return render_shard_arrays(cfg, index, res.scene(cfg), res.renderer(cfg), progress, arrays)


def _adopt(cfg: DatasetConfig, out: Path, index: int) -> bool:
    """Record an existing shard file if it is complete and made by this config.

    A file only ever appears under its final name complete (atomic rename), so a
    process killed between the rename and the manifest update leaves a good shard
    that a rerun can record instead of rendering again.
    """
    path = out / shard_name(index)
    if not path.exists():
        return False
    try:
        with ShardReader(path) as r:
            a = r.attrs
            ok = (a["config"] == shard_config(cfg) and a["shard_index"] == index
                  and (a["frame_start"], a["frame_stop"]) == shard_frames(cfg.trajectory.frames,
                                                                           cfg.render.frames_per_shard, index))
    except Exception:  # unreadable or foreign: render it again (the rename replaces it)
        return False
    if ok:
        record_shard(out, index, path)
    return ok


def render_shard(cfg: DatasetConfig, out: str | os.PathLike, index: int, progress=None) -> bool:
    """Render shard ``index`` into ``out`` and record it; False if another process
    holds its claim (it is being rendered elsewhere)."""
    out = Path(out)
    claim = open(out / f".{shard_name(index)}.claim", "a")
    try:
        try:
            fcntl.flock(claim, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        m = load_manifest(out)
        if m.config_hash != config_hash(identity(cfg)):
            raise SwarmgenError(f"{out} holds a dataset with a different config; render_shard needs the "
                                "config the dataset was created with")
        if index not in missing_shards(out):  # finished by someone else meanwhile
            return True
        if _adopt(cfg, out, index):  # written completely, but killed before it was recorded
            return True
        data = render_shard_data(cfg, index, progress, arrays=SHARED.arrays)
        path = write_shard(out / shard_name(index), data, cfg.render.compression)
        del data  # its image arrays are SHARED.arrays, the next shard's
        record_shard(out, index, path)
        return True
    finally:
        claim.close()


def ensure_shard(cfg: DatasetConfig, out: str | os.PathLike, index: int, progress=None) -> int:
    """Make shard ``index`` of dataset ``out`` complete, whoever renders it; return the
    number of views this call rendered (0 if it was done already).

    The task function of campaign executors: it configures this process's GL platform
    (a no-op once chosen), renders the shard unless it is recorded or can be adopted, and
    when another process holds its claim waits for that process to finish or die (the
    kernel drops a dead holder's ``flock``) and checks again.  The shard file appears
    only complete (atomic rename), so a retried or duplicated call never damages it.
    The dataset must exist (``init_dataset`` with ``identity(cfg)``).
    """
    configure(cfg.render.gl)
    out = Path(out)
    rendered = 0

    def count(n: int) -> None:
        nonlocal rendered
        rendered += n
        if progress is not None:
            progress(n)

    while not render_shard(cfg, out, index, progress=count):
        with open(out / f".{shard_name(index)}.claim", "a") as claim:
            fcntl.flock(claim, fcntl.LOCK_EX)
    return rendered


def remove_claims(out: str | os.PathLike) -> None:
    """Delete the shard claim files of a complete dataset (no longer needed)."""
    if not missing_shards(out):
        for claim in Path(out).glob(".shard-*.h5.claim"):
            claim.unlink(missing_ok=True)


def available_memory(meminfo: str = "/proc/meminfo") -> int | None:
    """Bytes of memory a new allocation can get without swapping, or None where this
    platform does not say.

    Linux: ``MemAvailable`` of /proc/meminfo (free memory plus the page cache and
    reclaimable slabs the kernel can drop; ``MemFree`` alone, what
    ``sysconf(SC_AVPHYS_PAGES)`` gives, leaves out the cache, which on a machine that
    has read a few datasets is most of the memory); kernels older than 3.14 lack the
    field: ``MemFree + Buffers + Cached`` there.  Elsewhere ``SC_AVPHYS_PAGES`` where
    the platform has it."""
    try:
        with open(meminfo, encoding="ascii") as f:
            fields = {k.strip(): int(v.split()[0]) * 1024 for k, v in
                      (line.split(":", 1) for line in f if ":" in line) if v.split() and v.split()[0].isdigit()}
    except OSError:
        fields = {}
    if "MemAvailable" in fields:
        return fields["MemAvailable"]
    if "MemFree" in fields:
        return fields["MemFree"] + fields.get("Buffers", 0) + fields.get("Cached", 0)
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(cfg: DatasetConfig, workers: int) -> None:
    """Refuse shard sizes that cannot fit in memory (a shard is assembled in RAM)."""
    t = cfg.trajectory
    per_pixel = pixel_bytes(cfg) + 4 * ("normals" in cfg.render.modalities)  # + the cached face index
    per_view = t.camera.width * t.camera.height * per_pixel
    need = 2.2 * per_view * t.drones * min(cfg.render.frames_per_shard, t.frames) * max(1, workers)
    have = available_memory()
    if have is not None and need > 0.8 * have:
        raise SwarmgenError(f"a shard of {cfg.render.frames_per_shard} frames x {t.drones} drones at "
                            f"{t.camera.width}x{t.camera.height} needs ~{need / 1e9:.1f} GB with {workers} "
                            f"worker(s), {have / 1e9:.1f} GB is available; lower --frames-per-shard or --workers")


VIEW_TABLE_BYTES = 1024  # per view: poses, times, intrinsics and vehicle rows (an upper figure)


def pixel_bytes(cfg: DatasetConfig) -> int:
    """Stored bytes per pixel of a view of ``cfg`` (uncompressed): rgb 3 + depth 4 +
    segmentation 1 + instance 2, plus each rendered truth's ``cost_bytes``."""
    return 10 + sum(TRUTHS[m].cost_bytes for m in cfg.render.modalities if m in TRUTHS)


def shard_bytes(cfg: DatasetConfig, index: int) -> float:
    """Estimated size on disk of shard ``index`` of ``cfg``: its views x (pixels x the
    stored bytes per pixel of its modalities -- rgb 3 + depth 4 + segmentation 1 +
    instance 2 + each truth's ``cost_bytes`` -- plus :data:`VIEW_TABLE_BYTES`) x the
    compression's stored fraction (:data:`~swarmgen.store.space.STORED_FRACTION`), plus
    a physical flight's sensor tables (stored uncompressed: IMU samples at the physics
    rate, 6 float64 per drone and a time; GNSS fixes, 3 float64 per drone and a time)
    over the shard's frames."""
    t = cfg.trajectory
    a, b = shard_frames(t.frames, cfg.render.frames_per_shard, index)
    raw = (b - a) * t.drones * (t.camera.width * t.camera.height * pixel_bytes(cfg) + VIEW_TABLE_BYTES)
    size = stored_bytes(raw, cfg.render.compression)
    if t.dynamics == "quadrotor":
        q = t.quadrotor
        seconds = (b - a) * q.time_scale * t.duration / t.frames  # flight.dynamics.flight_times' frame step
        imu = seconds * q.rate / q.sensors.imu_every
        size += imu * (48 * t.drones + 8) + seconds * q.sensors.gnss_rate * (24 * t.drones + 8)
    return size


def pending_shards(cfg: DatasetConfig, out: str | os.PathLike) -> list[int]:
    """The shards of ``cfg`` that ``out`` does not hold yet (read only; every shard when
    ``out`` holds no dataset of ``cfg``)."""
    n = -(-cfg.trajectory.frames // cfg.render.frames_per_shard)
    try:
        m = load_manifest(out)
    except (SwarmgenError, OSError, ValueError):
        return list(range(n))
    if m.config_hash != config_hash(identity(cfg)):
        return list(range(n))
    return [i for i in range(n) if i not in m.shards]


def pending_bytes(jobs: list[tuple[DatasetConfig, str | os.PathLike]]) -> float:
    """Estimated bytes (:func:`shard_bytes`) of the shards each ``(config, dataset
    directory)`` pair still lacks (:func:`pending_shards`)."""
    return sum(shard_bytes(cfg, i) for cfg, d in jobs for i in pending_shards(cfg, d))


def check_space(jobs: list[tuple[DatasetConfig, list[int]]], out: str | os.PathLike, what: str) -> float:
    """Refuse (:class:`~swarmgen.store.space.InsufficientSpaceError`, one line) when the
    estimated size of the given shards (``(config, shard indices)`` pairs,
    :func:`shard_bytes`) exceeds the free space at ``out``; returns the estimate."""
    need = sum(shard_bytes(cfg, i) for cfg, shards in jobs for i in shards)
    have = free_bytes(out)
    if need > have:
        n = sum(len(s) for _, s in jobs)
        raise InsufficientSpaceError(f"{out}: {what} needs ~{mb(need)} for {n} shard(s) (estimated from the "
                                     f"config), {mb(have)} is free; free space, choose another --out, or "
                                     "render fewer frames or drones")
    return need


def render_dataset(cfg: DatasetConfig, out: str | os.PathLike, workers: int = 1,
                   progress: bool = True, space_check: bool = True) -> RenderSummary:
    """Render every missing shard of ``cfg`` into ``out`` (resumable, see module doc).

    Before anything is written, the missing shards' estimated size (:func:`shard_bytes`)
    is compared with the free space at ``out``: :class:`~swarmgen.store.space.InsufficientSpaceError`
    if it does not fit (``space_check=False`` skips the comparison).  A write that finds
    the disk full during the job stops it with :class:`~swarmgen.store.space.DiskFullError`
    (the space still needed and how to resume); finished shards are kept and no temporary
    file is left."""
    out = Path(out)
    traj = cfg.trajectory
    # everything that can fail on bad input runs before anything is written
    check_memory(cfg, workers)
    platform = configure(cfg.render.gl)
    SHARED.scene(cfg)  # kept for the shards this process renders
    plan_flight(traj, rng_for(cfg.seed, "flight"), ground=flight_ground(cfg))
    if space_check:
        check_space([(cfg, pending_shards(cfg, out))], out, "the render")
    init_dataset(out, identity(cfg), cfg.seed, traj.frames, traj.drones, cfg.render.frames_per_shard)
    todo = missing_shards(out)
    total_views = 0
    for i in todo:
        a, b = shard_frames(traj.frames, cfg.render.frames_per_shard, i)
        total_views += (b - a) * traj.drones
    bar = progress_bar(total_views, progress)
    t0 = time.perf_counter()
    try:
        run_tasks(render_shard, [(cfg, str(out), i) for i in todo], workers, bar, {"SWARMGEN_GL": platform})
        # shards claimed by a concurrent render: wait for their claims, then re-check
        for i in missing_shards(out):
            with open(out / f".{shard_name(i)}.claim", "a") as claim:
                fcntl.flock(claim, fcntl.LOCK_EX)
            if i in missing_shards(out):
                render_shard(cfg, out, i, progress=bar.update)
    except Exception as e:
        if not is_disk_full(e):
            raise
        raise disk_full(e, out, pending_bytes([(cfg, out)]), "swarmgen render", "finished shards") from None
    finally:
        done_views = bar.n
        bar.close()
        clean_stale_temps(out)  # temp files of workers stopped mid-write (Ctrl-C, kill)
        SHARED.close_renderer()
        SHARED.arrays.clear()  # the job's shard arrays (this process's, when it rendered some)
    seconds = time.perf_counter() - t0
    remove_claims(out)  # when complete, claim files are no longer needed
    m = load_manifest(out)
    size = sum(s["bytes"] for s in m.shards.values())
    return RenderSummary(out, done_views, len(todo), m.n_shards, len(m.shards), seconds, size)
