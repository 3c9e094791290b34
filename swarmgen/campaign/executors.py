"""Executors: where a campaign's shard tasks run (a registry: ``local``, ``ray``).

Every executor runs the same task, :func:`swarmgen.pipeline.render.ensure_shard`
(cfg, run directory, shard index), a pure function of its arguments that opens the
GL context of its own process and publishes its shard atomically; so the arrays are
the same whatever the executor and worker count, and a retried or duplicated task
never damages a shard.  An executor is ``fn(tasks, progress, workers, address)``.

* ``local`` -- worker processes on this machine (``swarmgen.pipeline.pool``).
* ``ray``   -- one Ray task per shard (``num_cpus=1``, ``memory`` = the shard's buffer
  size, ``max_retries``: a task whose worker process or node dies is run again), on
  the cluster at ``address`` (``auto``: the one this machine belongs to) or on a new
  local Ray instance when no address is given.  Ray does the scheduling; the driver
  only submits tasks, waits for them and counts progress.
"""

from __future__ import annotations

import logging
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..config import DatasetConfig, SwarmgenError
from ..pipeline.pool import default_workers, run_tasks
from ..pipeline.render import ensure_shard
from .manifest import RUNS_DIR

RAY_MAX_RETRIES = 3
LOCAL_RAY_OBJECT_STORE = 256 * 2**20  # tasks return one integer: the store stays almost empty


@dataclass(frozen=True)
class ShardTask:
    run_id: str
    config: DatasetConfig
    out: str      # the run's dataset directory
    index: int


def shard_memory(cfg: DatasetConfig) -> int:
    """Bytes a shard's arrays take while it is assembled (the render job's estimate)."""
    t = cfg.trajectory
    per_view = t.camera.width * t.camera.height * 10  # rgb 3 + depth 4 + seg 1 + instance 2 bytes
    return int(2.2 * per_view * t.drones * min(cfg.render.frames_per_shard, t.frames))


def run_local(tasks: list[ShardTask], progress, workers: int | None, address: str | None) -> None:
    env = {k: os.environ[k] for k in ("SWARMGEN_GL", "EGL_PLATFORM") if k in os.environ}
    run_tasks(ensure_shard, [(t.config, t.out, t.index) for t in tasks], workers or default_workers(),
              progress, env, done=lambda i: progress.shard_done(tasks[i].run_id))


def render_shard_task(cfg: DatasetConfig, out: str, index: int) -> int:
    """The Ray task (its worker's process title reads ``ray::render_shard_task``)."""
    return ensure_shard(cfg, out, index)


def _check_reachable(address: str) -> None:
    """Fail fast (Ray itself retries for a minute) when nothing listens at ``host:port``."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", or a ray:// client address: left to Ray
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise SwarmgenError(f"--address {address}: nothing answers there ({e.strerror or e}); start the head "
                            "with `ray start --head` and pass the address it prints") from None


def _connect(address: str | None, workers: int | None) -> bool:
    """Connect to (or start) Ray unless this process already is; True if we did."""
    import ray

    if ray.is_initialized():
        return False
    if address:
        _check_reachable(address)
    try:
        if address:
            ray.init(address=address, logging_level=logging.WARNING)
        else:
            # Ray runs workers at niceness 15 by default: on a machine shared with other work
            # that makes rendering many times slower than local processes (nice 0)
            ray.init(address="local", num_cpus=workers or default_workers(), include_dashboard=False,
                     object_store_memory=LOCAL_RAY_OBJECT_STORE, logging_level=logging.WARNING,
                     _system_config={"worker_niceness": 0})
    except (ConnectionError, RuntimeError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        hint = "start one with `ray start --head` on the head node" if address else "check `ray status`"
        raise SwarmgenError(f"cannot connect to {where} ({first}); {hint}") from None
    return True


def run_ray(tasks: list[ShardTask], progress, workers: int | None, address: str | None) -> None:
    """Run ``tasks`` on the Ray this process is connected to (see :func:`open_executor`)."""
    import ray
    from ray.exceptions import RayTaskError

    # No ray.cancel on errors or Ctrl-C: cancelling a task while it completes crashes the
    # Ray 2.61 driver ("Tried to complete task that was not pending").  A Ray that
    # open_executor connected is shut down on the way out, which ends this job's tasks; on
    # a Ray the caller connected, submitted tasks run on and only ever add complete shards.
    pending: dict = {}
    remote = ray.remote(render_shard_task)
    limit = workers if (address and workers) else len(tasks)
    todo = iter(tasks)

    def submit() -> None:
        t = next(todo, None)
        if t is not None:
            ref = remote.options(num_cpus=1, memory=max(shard_memory(t.config), 1), max_retries=RAY_MAX_RETRIES,
                                 retry_exceptions=False).remote(t.config, t.out, t.index)
            pending[ref] = t

    for _ in range(limit):
        submit()
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
        for ref in ready:
            t = pending.pop(ref)
            try:
                views = ray.get(ref)
            except RayTaskError as e:
                if isinstance(e.cause, SwarmgenError):
                    raise SwarmgenError(str(e.cause)) from None
                raise
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.TaskUnschedulableError) as e:
                raise SwarmgenError(f"shard {t.index} of run {t.run_id} failed after {RAY_MAX_RETRIES} Ray "
                                    f"retries ({type(e).__name__}); finished shards are kept: rerun "
                                    "`swarmgen campaign run` to resume") from None
            progress.update(views)
            progress.shard_done(t.run_id)
            submit()


def _check_cluster(need: int) -> None:
    """Refuse a cluster that cannot run a shard task needing ``need`` bytes."""
    import ray

    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    if not any(r.get("CPU", 0) >= 1 for r in nodes):
        raise SwarmgenError("the Ray cluster has no node with a CPU; add worker nodes (`ray start --address "
                            "...`) or use --executor local")
    biggest = max((r.get("memory", 0) for r in nodes), default=0)
    if need > biggest:
        raise SwarmgenError(f"a shard needs ~{need / 1e9:.1f} GB while rendering, the largest Ray node offers "
                            f"{biggest / 1e9:.1f} GB; lower render.frames_per_shard")


EXECUTORS = {"local": run_local, "ray": run_ray}


@contextmanager
def open_executor(name: str, address: str | None = None, workers: int | None = None, shard_bytes: int = 0):
    """Yield executor ``name``'s run function, ready: for ``ray``, connected to the cluster
    at ``address`` or to a new local instance (shut down on exit), unless this process is
    already connected (then left as it is), and checked to offer a CPU and
    ``shard_bytes`` of memory on one node."""
    if name not in EXECUTORS:
        raise SwarmgenError(f"unknown executor {name!r}; valid: {', '.join(EXECUTORS)}")
    if address and name != "ray":
        raise SwarmgenError(f"--address is for --executor ray (got --executor {name}); drop it or use ray")
    started = name == "ray" and _connect(address, workers)
    try:
        if name == "ray":
            _check_cluster(shard_bytes)
        yield EXECUTORS[name]
    finally:
        if started:
            import ray

            ray.shutdown()


def run_dir(out: str | os.PathLike, rid: str) -> Path:
    return Path(out) / RUNS_DIR / rid
