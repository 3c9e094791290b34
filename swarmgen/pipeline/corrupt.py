"""The corrupt job: corrupted RGB variants of every view, stored beside the shards.

Each (shard, corruption, intensity) is written to its own variant file atomically and
recorded in the manifest with the checksum of the clean shard it came from, so a
crash never touches the clean shards and a rerun completes only what is missing.
Every view is a pure function of (dataset seed, frame, drone, corruption, intensity)
(:func:`swarmgen.corrupt.corrupt_view`), so the result does not depend on workers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import FORMAT_VERSION, __version__
from ..config import DatasetConfig, SwarmgenError, from_dict, rng_for
from ..corrupt import check_severity, corrupt_view, get
from ..flight.plan import plan_at_times
from ..store import (
    ShardReader,
    VariantData,
    clean_stale_temps,
    load_manifest,
    missing_shards,
    missing_variants,
    record_variant,
    variant_path,
    write_variant,
)
from ..store.space import InsufficientSpaceError, disk_full, free_bytes, is_disk_full, mb, stored_bytes
from .pool import run_tasks
from .progress import progress_bar
from .render import flight_ground


@dataclass(frozen=True)
class CorruptSummary:
    out: Path
    views: int
    files: int
    seconds: float

    def text(self) -> str:
        rate = self.views / self.seconds if self.seconds > 0 else float("nan")
        return (f"{self.views} corrupted views in {self.files} variant files, {self.seconds:.1f} s "
                f"({rate:.0f} views/s); variants under {self.out / 'variants'}")


def validate(directory: Path, types: list[str], intensities: list[int]) -> None:
    """Check everything before writing anything (one-line SwarmgenError otherwise)."""
    m = load_manifest(directory)
    for t in types:
        get(t)
    for i in intensities:
        check_severity(i)
    if not types or not intensities:
        raise SwarmgenError("nothing to do: give at least one --types name and one --intensities level")
    todo = missing_shards(directory)
    if todo:
        raise SwarmgenError(f"{directory}: {len(todo)} of {m.n_shards} shards are not rendered yet; "
                            "finish `swarmgen render` first (rerun it with the same arguments)")


def corrupt_shard(directory: str | Path, index: int, variants: list[tuple[str, int]],
                  progress=None) -> int:
    """Write the given (corruption, intensity) variants of shard ``index``; views done."""
    import cv2

    cv2.setNumThreads(1)  # processes are the unit of parallelism; OpenCV threads only contend
    directory = Path(directory)
    m = load_manifest(directory)
    compression = m.config.get("render", {}).get("compression", "blosc")
    needs_context = any(get(name).needs_context for name, _ in variants)
    with ShardReader(m.shard_path(directory, index)) as r:
        data = r.read(modalities=["rgb", "depth"] if needs_context else ["rgb"])
    rgb, frames = data.rgb, data.frame_index
    F, N = rgb.shape[:2]
    context = _context(m, data) if needs_context else None
    done = 0
    for name, level in variants:
        spec = get(name)
        out = np.empty_like(rgb)
        params = {p: np.full((F, N), np.nan) for p in spec.params}
        for f in range(F):
            for d in range(N):
                ctx = context(f, d) if spec.needs_context else None
                out[f, d], drawn = corrupt_view(rgb[f, d], name, level, m.seed, int(frames[f]), d, ctx)
                for k, v in drawn.items():
                    params[k][f, d] = v
            if progress is not None:
                progress(N)
        attrs = {"format_version": FORMAT_VERSION, "corruption": name, "intensity": int(level),
                 "seed": m.seed, "shard_index": index, "frame_start": int(frames[0]),
                 "frame_stop": int(frames[-1]) + 1, "source_sha256": m.shards[index]["sha256"],
                 "swarmgen_version": __version__}
        path = write_variant(variant_path(directory, name, level, index), VariantData(out, params, attrs),
                             compression)
        record_variant(directory, name, level, index, path)
        done += F * N
    return done


def _context(m, data):
    """Per-view context for corruptions that need depth and motion: the flight is
    re-planned from the dataset's stored config at times inside each exposure."""
    cfg = from_dict(DatasetConfig, m.config)
    ground = flight_ground(cfg)  # None unless the drones fly above the terrain

    def context(f: int, d: int) -> dict:
        t = float(data.time[f])

        def poses_at(offsets):
            plan = plan_at_times(cfg.trajectory, rng_for(cfg.seed, "flight"), t + np.asarray(offsets), ground=ground)
            return plan.world_from_camera[:, d]

        return {"depth": data.depth[f, d], "K": data.intrinsics, "poses_at": poses_at}

    return context


def _missing(directory: Path, types: list[str], intensities: list[int]) -> dict[int, list[tuple[str, int]]]:
    todo: dict[int, list[tuple[str, int]]] = {}
    for t in types:
        for i in intensities:
            for s in missing_variants(directory, t, i):
                todo.setdefault(s, []).append((t, i))
    return todo


def variant_bytes(m, todo: dict[int, list]) -> float:
    """Estimated size on disk of the variant files ``todo`` (shard -> variants) of the
    dataset with manifest ``m``: each view's RGB (width x height x 3 bytes) x the
    dataset compression's stored fraction (:data:`~swarmgen.store.space.STORED_FRACTION`;
    noise corruptions compress less than the clean views, so this is low for them)."""
    cam = m.config.get("trajectory", {}).get("camera", {})
    w, h = cam.get("width", 224), cam.get("height", 224)
    compression = m.config.get("render", {}).get("compression", "blosc")
    views = sum(len(v) * (m.shards[s]["frame_stop"] - m.shards[s]["frame_start"]) * m.n_drones
                for s, v in todo.items())
    return stored_bytes(views * w * h * 3, compression)


def corrupt_dataset(directory: str | Path, types: list[str], intensities: list[int], workers: int = 1,
                    progress: bool = True, space_check: bool = True) -> CorruptSummary:
    """Create every missing (type, intensity) variant of the dataset in ``directory``.

    Refuses before writing when the variants' estimated size (:func:`variant_bytes`)
    exceeds the free space (``space_check=False`` skips that); a full disk during the
    job stops it with :class:`~swarmgen.store.space.DiskFullError` (finished variant
    files kept, no temporary file left)."""
    directory = Path(directory)
    validate(directory, types, intensities)
    m = load_manifest(directory)
    todo = _missing(directory, types, intensities)
    total = sum(len(v) * (m.shards[s]["frame_stop"] - m.shards[s]["frame_start"]) * m.n_drones
                for s, v in todo.items())
    if space_check:
        need, have = variant_bytes(m, todo), free_bytes(directory)
        if need > have:
            raise InsufficientSpaceError(f"{directory}: the variants need ~{mb(need)} (estimated from the views' "
                                         f"size), {mb(have)} is free; free space or give fewer --types or "
                                         "--intensities")

    bar = progress_bar(total, progress)
    t0 = time.perf_counter()
    try:
        run_tasks(corrupt_shard, [(str(directory), s, v) for s, v in sorted(todo.items())], workers, bar)
        views = bar.n
    except Exception as e:
        if not is_disk_full(e):
            raise
        needed = variant_bytes(load_manifest(directory), _missing(directory, types, intensities))
        raise disk_full(e, directory, needed, "swarmgen corrupt", "finished variants") from None
    finally:
        bar.close()
        clean_stale_temps(directory)
        for sub in (directory / "variants").glob("*"):
            clean_stale_temps(sub)
    return CorruptSummary(directory, views, sum(len(v) for v in todo.values()), time.perf_counter() - t0)
