"""One shard's data as a pure function: (config, shard index, scene, renderer) -> arrays.

Nothing here touches files, keeps state between calls or knows about processes: the
caller passes the scene and a renderer of it (:class:`.resources.ShardResources` keeps
them per process for the render job; a test builds them itself), and
:func:`render_shard_arrays` returns the shard's :class:`~swarmgen.store.ShardData`.
The flight's random draws come from the ``flight`` stream of ``cfg.seed`` and are
evaluated at the shard's frames only, so the arrays are the same for any shard split
or worker count.
"""

from __future__ import annotations

import json

import numpy as np

from .. import FORMAT_VERSION, __version__
from ..config import DatasetConfig, rng_for, to_dict
from ..config.dataset import identity_dict
from ..config.render import TRUTH_MODALITIES
from ..flight import plan_flight
from ..flight.dynamics import flight_times, simulate
from ..flight.plan import body_poses, flight_seed
from ..flight.sensors import shard_sensors
from ..render.view import render_into
from ..store import ShardData, shard_frames
from .truths import TruthContext, compute_truths


class ArrayPool:
    """Image arrays reused shard after shard, one per (modality) name.

    Reusing memory that is already mapped saves the kernel's work of faulting a fresh
    array's pages in as the views are written (docs/render_speed.md: about 0.45 ms of
    system time per view in a 1-worker job).  Only for callers that drop a shard's data
    before the next shard is rendered (the render job writes it first): the arrays
    :meth:`get` returns are overwritten by the next shard."""

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple, dtype) -> np.ndarray:
        """A (shape, dtype) array: the first ``shape[0]`` rows of the pool's array for
        ``name``, made (or grown) as needed."""
        a = self._arrays.get(name)
        if a is None or a.dtype != np.dtype(dtype) or a.shape[1:] != tuple(shape[1:]) or a.shape[0] < shape[0]:
            self._arrays.pop(name, None)
            self._arrays[name] = a = np.empty(shape, dtype)
        return a[:shape[0]]

    def clear(self) -> None:
        self._arrays.clear()


def _array(pool: ArrayPool | None, name: str, shape: tuple, dtype) -> np.ndarray:
    return np.empty(shape, dtype) if pool is None else pool.get(name, shape, dtype)


def identity(cfg: DatasetConfig) -> dict:
    """The part of the config that decides the arrays (what a rerun must match):
    :func:`swarmgen.config.dataset.identity_dict` of it (no GL platform; no modalities
    when they are the default)."""
    return identity_dict(to_dict(cfg))


def shard_config(cfg: DatasetConfig) -> str:
    """The config JSON a shard records: the dataset's identity (optional keys left out at
    their defaults, so a default dataset's shards compare equal to the manifest's scene
    and trajectory whichever version of swarmgen reads them) plus the GL platform."""
    d = identity(cfg)
    d["render"]["gl"] = cfg.render.gl
    return json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)


def shard_attrs(cfg: DatasetConfig, scene, index: int, start: int, stop: int) -> dict:
    """The HDF5 attributes of shard ``index`` (frames ``start:stop``) of ``cfg`` over ``scene``."""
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


def ground_of(cfg: DatasetConfig, scene):
    """The height field the flight needs (``trajectory.path.altitude_reference:
    terrain``: ``scene``'s), or None when it flies above the datum."""
    if getattr(cfg.trajectory.path, "altitude_reference", "datum") != "terrain":
        return None
    from ..scene.terrain import scene_ground

    return scene_ground(scene)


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


def physical_records(cfg: DatasetConfig, start: int, stop: int, ground=None) -> tuple[dict | None, dict | None]:
    """The physical flight's records of frames ``start:stop`` (``store.shard.BODY_SCHEMA``,
    ``SENSOR_SCHEMA``), or (None, None) for a kinematic flight (its shards hold neither).

    ``ground`` is :func:`ground_of` the config's scene.  ``world_from_body`` (F, N, 4, 4)
    is :func:`~swarmgen.flight.plan.body_poses` of the whole flight, sliced (every shard
    computes the same whole-flight arrays, so the values cannot depend on the split);
    ``wind`` (F, N, 3) m/s is the simulated air velocity at each drone, linear in time
    between the physics steps bracketing the frame; the sensors are
    :func:`~swarmgen.flight.sensors.shard_sensors` of the frames.
    """
    traj = cfg.trajectory
    if traj.dynamics != "quadrotor":
        return None, None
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


def frame_views(cfg: DatasetConfig, renderer, g: int, ground=None):
    """(world_from_camera (N, 4, 4), time s, depth (N, H, W), instance (N, H, W)) of the
    dataset's global frame ``g``, rendered with ``renderer``: what a truth needs of a
    frame outside its shard (flow at the shard's edges), computed rather than borrowed
    so shards stay pure tasks (the same pixels the neighbouring shard stores)."""
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"), frames=slice(g, g + 1), ground=ground)
    views = [renderer.render(T, time=float(plan.times[0])) for T in plan.world_from_camera[0]]
    return (plan.world_from_camera[0], float(plan.times[0]), np.stack([v.depth for v in views]),
            np.stack([v.instance for v in views]))


def render_shard_arrays(cfg: DatasetConfig, index: int, scene, renderer, progress=None,
                        arrays: ArrayPool | None = None) -> ShardData:
    """Shard ``index`` of the dataset described by ``cfg``, rendered with ``renderer``
    (a :class:`~swarmgen.render.view.Renderer` of ``scene`` with ``cfg``'s camera and
    render options); no files touched.

    ``scene`` must be the config's scene (``build_scene`` of ``cfg.scene`` with the
    ``scene`` stream of ``cfg.scene_seed``).  ``progress(n)``, if given, is called with
    the number of views finished after each frame.  With ``arrays`` the image arrays
    are the pool's: the returned data is valid only until the pool's next use.
    """
    traj = cfg.trajectory
    start, stop = shard_frames(traj.frames, cfg.render.frames_per_shard, index)
    ground = ground_of(cfg, scene)
    plan = plan_flight(traj, rng_for(cfg.seed, "flight"), frames=slice(start, stop), ground=ground)
    F, N, H, W = stop - start, traj.drones, traj.camera.height, traj.camera.width
    rgb = _array(arrays, "rgb", (F, N, H, W, 3), np.uint8)
    depth = _array(arrays, "depth", (F, N, H, W), np.float32)
    seg = _array(arrays, "segmentation", (F, N, H, W), np.uint8)
    inst = _array(arrays, "instance", (F, N, H, W), np.uint16)
    for f in range(F):
        for d in range(N):
            render_into(renderer, plan.world_from_camera[f, d], float(plan.times[f]),
                        rgb[f, d], depth[f, d], seg[f, d], inst[f, d])
        if progress is not None:
            progress(N)
    vehicles = vehicle_table(scene, plan.times)
    extras = None
    truths = [m for m in cfg.render.modalities if m in TRUTH_MODALITIES]
    if truths:
        ctx = TruthContext(cfg, scene, start, stop, plan.times, plan.world_from_camera, plan.K,
                           depth, seg, inst, vehicles, render_frame=lambda g: frame_views(cfg, renderer, g, ground))
        extras = compute_truths(truths, ctx)
    body, sensors = physical_records(cfg, start, stop, ground)
    return ShardData(rgb=rgb, depth=depth, segmentation=seg, instance=inst,
                     position=plan.positions, quaternion=plan.quaternions,
                     world_from_camera=plan.world_from_camera, time=plan.times,
                     frame_index=plan.frame_index.astype(np.int64), intrinsics=plan.K,
                     attrs=shard_attrs(cfg, scene, index, start, stop), vehicles=vehicles, extras=extras,
                     body=body, sensors=sensors)
