"""The render job: scene + flight + renderer -> HDF5 shards and a manifest.

Each shard is an independent task, a pure function of (config, shard index):
:func:`render_shard` can run in any process or on any executor, and writes its file
atomically.  :func:`render_dataset` schedules the missing shards over local worker
processes, shows progress and returns a summary.

Concurrency: shards are claimed with a non-blocking ``flock`` on a per-shard claim
file, so two ``swarmgen render`` commands into one directory split the work instead
of both rendering it; manifest updates take the dataset lock.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import FORMAT_VERSION, __version__
from ..config import DatasetConfig, rng_for, to_dict, to_json
from ..config.dataset import identity_dict
from ..config.render import TRUTH_MODALITIES
from .pool import run_tasks
from .progress import progress_bar
from ..store import (
    ShardReader,
    clean_stale_temps,
    config_hash,
    ShardData,
    init_dataset,
    load_manifest,
    missing_shards,
    record_shard,
    shard_frames,
    shard_name,
    write_shard,
)

_CACHE: dict = {}  # per-process: (scene key) -> scene, (render key) -> renderer
_BUFFERS: dict = {}  # per-process: a shard's image arrays, reused shard after shard by render_shard


def _shard_array(pool: dict | None, name: str, shape: tuple, dtype) -> np.ndarray:
    """A (shape, dtype) array for a shard's ``name`` images: new, or with ``pool`` the
    first ``shape[0]`` frames of the pool's array (made or grown as needed).

    Reusing memory that is already mapped saves the kernel's work of faulting a fresh
    array's pages in as the views are written (docs/render_speed.md: about 0.45 ms of
    system time per view in a 1-worker job).  Only for callers that drop the shard's data
    before the next shard is rendered (render_shard writes it)."""
    if pool is None:
        return np.empty(shape, dtype)
    a = pool.get(name)
    if a is None or a.dtype != np.dtype(dtype) or a.shape[1:] != tuple(shape[1:]) or a.shape[0] < shape[0]:
        pool.pop(name, None)
        pool[name] = a = np.empty(shape, dtype)
    return a[:shape[0]]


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


def _cached(kind: str, key: tuple, make):
    key = (kind, *key)
    if key not in _CACHE:
        for k in [k for k in _CACHE if k[0] == kind]:  # one per process (campaigns visit many)
            del _CACHE[k]
        _CACHE[key] = make()
    return _CACHE[key]


def _scene(cfg: DatasetConfig):
    """The scene of ``cfg``: its geometry is built once per process and re-lit per
    condition (``relight`` gives the same arrays as building under the condition)."""
    from ..scene import build_scene
    from ..scene.lighting import relight

    geometry = cfg.scene.without_condition()
    base = _cached("scene-geometry", (to_json(geometry), cfg.scene_seed),
                   lambda: build_scene(geometry, rng_for(cfg.scene_seed, "scene")))
    return _cached("scene", (to_json(cfg.scene), cfg.scene_seed),
                   lambda: relight(base, cfg.scene.condition_spec()))


def flight_ground(cfg: DatasetConfig):
    """The height field the flight needs (``trajectory.path.altitude_reference:
    terrain``: the scene's), or None when it flies above the datum."""
    if getattr(cfg.trajectory.path, "altitude_reference", "datum") != "terrain":
        return None
    from ..scene.terrain import scene_ground

    return scene_ground(_scene(cfg))


def _close_renderers() -> None:
    for k in [k for k in _CACHE if k[0] == "renderer"]:
        _CACHE.pop(k).close()


def _renderer(cfg: DatasetConfig):
    from ..render import make_renderer

    key = ("renderer", to_json(cfg.scene), cfg.scene_seed, to_json(cfg.trajectory.camera), to_json(cfg.render))
    if key not in _CACHE:
        _close_renderers()  # one live GL renderer per process
        r = cfg.render
        _CACHE[key] = make_renderer(r.backend, _scene(cfg), cfg.trajectory.camera, r.shadows, r.gl, r.msaa,
                                      culling=r.culling)
    return _CACHE[key]


def shard_config(cfg: DatasetConfig) -> str:
    """The config JSON a shard records: the dataset's identity (options added this
    release left out at their defaults, so readers of earlier releases, which compare a
    shard's scene and trajectory with the manifest's, still read it) plus the GL platform."""
    import json as _json

    d = identity_dict(to_dict(cfg))
    d["render"]["gl"] = cfg.render.gl
    return _json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)


def shard_attrs(cfg: DatasetConfig, index: int, start: int, stop: int) -> dict:
    scene = _scene(cfg)
    return {
        "format_version": FORMAT_VERSION,
        "seed": cfg.seed,
        "shard_index": index,
        "frame_start": start,
        "frame_stop": stop,
        "config": shard_config(cfg),
        "classes": json.dumps(scene.class_table()),
        "instance_classes": json.dumps(scene.instance_table().tolist()),
        "swarmgen_version": __version__,
        "backend": cfg.render.backend,
        "shadows": cfg.render.shadows,
        "condition": json.dumps(scene.condition.attrs(), sort_keys=True),
        **({"fine_classes": json.dumps(scene.fine_table())}
           if "segmentation_fine" in cfg.render.modalities or "bev" in cfg.render.modalities else {}),
    }


def render_shard_data(cfg: DatasetConfig, index: int, progress=None, buffers: dict | None = None) -> ShardData:
    """Render shard ``index`` of the dataset described by ``cfg`` (no files touched).

    A pure function of (cfg, index): the flight's random draws come from the
    ``flight`` stream of ``cfg.seed`` and are evaluated at this shard's frames only.
    ``buffers`` (a dict kept by the caller, e.g. :data:`_BUFFERS`) makes the image
    arrays reuse its memory: the returned data is then only valid until the next call
    with the same dict.
    """
    from ..flight import plan_flight
    from ..render.view import render_into

    traj = cfg.trajectory
    start, stop = shard_frames(traj.frames, cfg.render.frames_per_shard, index)
    plan = plan_flight(traj, rng_for(cfg.seed, "flight"), frames=slice(start, stop), ground=flight_ground(cfg))
    renderer = _renderer(cfg)
    F, N, H, W = stop - start, traj.drones, traj.camera.height, traj.camera.width
    rgb = _shard_array(buffers, "rgb", (F, N, H, W, 3), np.uint8)
    depth = _shard_array(buffers, "depth", (F, N, H, W), np.float32)
    seg = _shard_array(buffers, "segmentation", (F, N, H, W), np.uint8)
    inst = _shard_array(buffers, "instance", (F, N, H, W), np.uint16)
    for f in range(F):
        for d in range(N):
            render_into(renderer, plan.world_from_camera[f, d], float(plan.times[f]),
                        rgb[f, d], depth[f, d], seg[f, d], inst[f, d])
        if progress is not None:
            progress(N)
    vehicles = vehicle_table(_scene(cfg), plan.times)
    extras = None
    truths = [m for m in cfg.render.modalities if m in TRUTH_MODALITIES]
    if truths:
        from .truths import TruthContext, compute_truths

        ctx = TruthContext(cfg, _scene(cfg), start, stop, plan.times, plan.world_from_camera, plan.K,
                           depth, seg, inst, vehicles, render_frame=lambda g: render_frame(cfg, g))
        extras = compute_truths(truths, ctx)
    body, sensors = physical_records(cfg, start, stop)
    return ShardData(rgb=rgb, depth=depth, segmentation=seg, instance=inst,
                     position=plan.positions, quaternion=plan.quaternions,
                     world_from_camera=plan.world_from_camera, time=plan.times,
                     frame_index=plan.frame_index.astype(np.int64), intrinsics=plan.K,
                     attrs=shard_attrs(cfg, index, start, stop), vehicles=vehicles, extras=extras,
                     body=body, sensors=sensors)


def physical_records(cfg: DatasetConfig, start: int, stop: int) -> tuple[dict | None, dict | None]:
    """The physical flight's records of frames ``start:stop`` (``store.shard.BODY_SCHEMA``,
    ``SENSOR_SCHEMA``), or (None, None) for a kinematic flight (its shards hold neither).

    ``world_from_body`` (F, N, 4, 4) is :func:`~swarmgen.flight.plan.body_poses` of the
    whole flight, sliced (every shard computes the same whole-flight arrays, so the
    values cannot depend on the split); ``wind`` (F, N, 3) m/s is the simulated air
    velocity at each drone, linear in time between the physics steps bracketing the
    frame; the sensors are :func:`~swarmgen.flight.sensors.shard_sensors` of the frames.
    """
    traj = cfg.trajectory
    if traj.dynamics != "quadrotor":
        return None, None
    from ..flight.dynamics import flight_times, simulate
    from ..flight.plan import body_poses, flight_seed
    from ..flight.sensors import shard_sensors

    ground = flight_ground(cfg)
    T = body_poses(traj, rng_for(cfg.seed, "flight"), ground=ground)        # (F_all, N, 4, 4)
    flight = simulate(traj, flight_seed(rng_for(cfg.seed, "flight")), ground=ground)
    t = flight_times(traj)
    dt = flight.times[1] - flight.times[0]
    i = np.clip(np.floor(t / dt + 1e-9).astype(np.int64), 0, flight.times.size - 2)
    u = np.clip(t / dt - i, 0.0, 1.0)[:, None, None]
    wind = (1.0 - u) * flight.wind[i] + u * flight.wind[i + 1]
    sensors = shard_sensors(traj, rng_for(cfg.seed, "flight"), slice(start, stop), ground=ground)
    body = {"world_from_body": np.ascontiguousarray(T[start:stop]), "wind": np.ascontiguousarray(wind[start:stop])}
    return body, {k: np.ascontiguousarray(v, np.float64) for k, v in sensors.items()}


def render_frame(cfg: DatasetConfig, g: int):
    """(world_from_camera (N, 4, 4), time s, depth (N, H, W), instance (N, H, W)) of the
    dataset's global frame ``g``, rendered here: what a truth needs of a frame outside
    its shard (flow at the shard's edges), computed rather than borrowed so shards stay
    pure tasks (the same pixels the neighbouring shard stores)."""
    from ..flight import plan_flight

    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"), frames=slice(g, g + 1), ground=flight_ground(cfg))
    renderer = _renderer(cfg)
    views = [renderer.render(T, time=float(plan.times[0])) for T in plan.world_from_camera[0]]
    return (plan.world_from_camera[0], float(plan.times[0]), np.stack([v.depth for v in views]),
            np.stack([v.instance for v in views]))


def vehicle_table(scene, times: np.ndarray) -> dict | None:
    """The shard's vehicle table (``store.shard.VEHICLE_SCHEMA``) at ``times`` (F,) s,
    or None for a scene without vehicles.  A pure function of (scene, times)."""
    tr = scene.traffic
    if tr is None:
        return None
    st = tr.states(times)
    return {"instance_id": tr.instance_id.astype(np.uint16), "class_id": tr.class_id.astype(np.uint8),
            "kind": tr.kind.astype(np.uint8), "moving": tr.moving.astype(np.uint8),
            "size": tr.size.astype(np.float64), "position": st["position"],
            "heading": st["heading"], "velocity": st["velocity"]}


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
            from ..config import SwarmgenError

            raise SwarmgenError(f"{out} holds a dataset with a different config; render_shard needs the "
                                "config the dataset was created with")
        if index not in missing_shards(out):  # finished by someone else meanwhile
            return True
        if _adopt(cfg, out, index):  # written completely, but killed before it was recorded
            return True
        data = render_shard_data(cfg, index, progress, buffers=_BUFFERS)
        path = write_shard(out / shard_name(index), data, cfg.render.compression)
        del data  # its image arrays are _BUFFERS, the next shard's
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
    from ..render.gl import configure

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


def identity(cfg: DatasetConfig) -> dict:
    """The part of the config that decides the arrays (what a rerun must match):
    :func:`swarmgen.config.dataset.identity_dict` of it (no GL platform; no modalities
    when they are the default)."""
    return identity_dict(to_dict(cfg))


def check_memory(cfg: DatasetConfig, workers: int) -> None:
    """Refuse shard sizes that cannot fit in memory (a shard is assembled in RAM)."""
    from ..config import SwarmgenError

    t = cfg.trajectory
    from .truths import TRUTHS

    per_pixel = 10 + sum(TRUTHS[m].cost_bytes + 4 * (m == "normals")  # + the cached face index
                         for m in cfg.render.modalities if m in TRUTHS)
    per_view = t.camera.width * t.camera.height * per_pixel  # rgb 3 + depth 4 + seg 1 + instance 2 bytes + truths
    need = 2.2 * per_view * t.drones * min(cfg.render.frames_per_shard, t.frames) * max(1, workers)
    have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    if need > 0.8 * have:
        raise SwarmgenError(f"a shard of {cfg.render.frames_per_shard} frames x {t.drones} drones at "
                            f"{t.camera.width}x{t.camera.height} needs ~{need / 1e9:.1f} GB with {workers} "
                            f"worker(s), {have / 1e9:.1f} GB is free; lower --frames-per-shard or --workers")


def render_dataset(cfg: DatasetConfig, out: str | os.PathLike, workers: int = 1,
                   progress: bool = True) -> RenderSummary:
    """Render every missing shard of ``cfg`` into ``out`` (resumable, see module doc)."""
    from ..flight import plan_flight
    from ..render.gl import configure

    out = Path(out)
    traj = cfg.trajectory
    # everything that can fail on bad input runs before anything is written
    check_memory(cfg, workers)
    platform = configure(cfg.render.gl)
    _scene(cfg)  # cached for the shards this process renders
    plan_flight(traj, rng_for(cfg.seed, "flight"), ground=flight_ground(cfg))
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
    finally:
        done_views = bar.n
        bar.close()
        clean_stale_temps(out)  # temp files of workers stopped mid-write (Ctrl-C, kill)
        _close_renderers()
        _BUFFERS.clear()  # the job's shard arrays (this process's, when it rendered some)
    seconds = time.perf_counter() - t0
    remove_claims(out)  # when complete, claim files are no longer needed
    m = load_manifest(out)
    size = sum(s["bytes"] for s in m.shards.values())
    return RenderSummary(out, done_views, len(todo), m.n_shards, len(m.shards), seconds, size)
