"""What a dataset holds, as a table or JSON (``swarmgen inspect``).

Layout facts (shards, frames, drones, resolution, modalities, variants, bytes on disk,
the flight's dynamics and, for physical flights, the recorded body pose, wind and
sensor streams with their sample counts and rates) come from the manifest and the files' metadata; pixel statistics (class shares, depth
range, invalid-depth fraction) from ``sample`` views spread evenly over the recorded
frames (whole frames, every drone), or from every view with ``sample=0``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..store import BODY_SCHEMA, IMAGE_MODALITIES, ShardReader, load_manifest

DEFAULT_SAMPLE = 320


def sample_frames(recorded: list[int], n_drones: int, sample: int) -> list[int]:
    """Global frames to read so that about ``sample`` views are seen (all if 0 or more than held)."""
    want = len(recorded) if sample <= 0 else max(1, -(-sample // n_drones))
    if want >= len(recorded):
        return list(recorded)
    pick = np.round(np.linspace(0, len(recorded) - 1, want)).astype(int)
    return [recorded[i] for i in np.unique(pick)]


def _disk_bytes(directory: Path) -> int:
    return sum(p.stat().st_size for p in directory.rglob("*") if p.is_file())


def inspect_dataset(directory: str | os.PathLike, sample: int = DEFAULT_SAMPLE) -> dict:
    """A JSON-able summary of dataset ``directory`` (keys as in :func:`format_table`)."""
    import h5py

    directory = Path(directory)
    m = load_manifest(directory)
    cam = m.config["trajectory"]["camera"]
    info: dict = {
        "directory": str(directory), "format_version": m.format_version, "swarmgen_version": m.swarmgen_version,
        "seed": m.seed, "config_hash": m.config_hash,
        "shards": {"recorded": len(m.shards), "total": m.n_shards, "frames_per_shard": m.frames_per_shard},
        "frames": {"recorded": int(sum(r["frame_stop"] - r["frame_start"] for r in m.shards.values())),
                   "total": m.n_frames},
        "drones": m.n_drones, "views": 0,
        "resolution": {"width": cam["width"], "height": cam["height"], "fov_deg": cam["fov"]},
        "compression": m.config.get("render", {}).get("compression"),
        "modalities": [], "variants": {},
        "bytes": {"shards": int(sum(r["bytes"] for r in m.shards.values())),
                  "variants": int(sum(r["bytes"] for v in m.variants.values() for r in v["shards"].values())),
                  "on_disk": _disk_bytes(directory)},
    }
    info["views"] = info["frames"]["recorded"] * m.n_drones
    for key, v in sorted(m.variants.items()):
        info["variants"][key] = {"shards": len(v["shards"]), "of": m.n_shards}
    classes: list[dict] = []
    if m.shards:
        with h5py.File(m.shard_path(directory, min(m.shards)), "r") as f:
            info["modalities"] = [k for k in IMAGE_MODALITIES if k in f]
            classes = json.loads(f.attrs["classes"])
    info["flight"] = _flight_info(directory, m)
    recorded = [f for i in sorted(m.shards) for f in range(m.shards[i]["frame_start"], m.shards[i]["frame_stop"])]
    frames = sample_frames(recorded, m.n_drones, sample)
    counts = np.zeros(256, np.int64)
    invalid = total = 0
    lo, hi = np.inf, -np.inf
    by_shard: dict[int, list[int]] = {}
    for f in frames:
        by_shard.setdefault(f // m.frames_per_shard, []).append(f)
    for i, fs in by_shard.items():
        with ShardReader(m.shard_path(directory, i)) as r:
            start = m.shards[i]["frame_start"]
            for f in fs:  # one frame at a time: constant memory
                d = r.read(frames=[f - start], modalities=("depth", "segmentation"))
                counts += np.bincount(d.segmentation.ravel(), minlength=256)
                valid = d.depth > 0
                invalid += int((~valid).sum())
                total += valid.size
                if valid.any():
                    lo, hi = min(lo, float(d.depth[valid].min())), max(hi, float(d.depth[valid].max()))
    names = {c["id"]: c["name"] for c in classes}
    info["sample"] = {"views": len(frames) * m.n_drones, "of": info["views"], "frames": len(frames),
                      "all": len(frames) == len(recorded)}
    info["class_shares"] = {names.get(k, f"unknown id {k}"): float(counts[k] / max(1, counts.sum()))
                            for k in sorted(set(names) | set(np.nonzero(counts)[0].tolist()))}
    info["depth"] = {"min_m": lo if total and np.isfinite(lo) else None,
                     "max_m": hi if total and np.isfinite(hi) else None,
                     "invalid_fraction": invalid / total if total else None}
    return info


def _flight_info(directory: Path, m) -> dict:
    """``dynamics`` and, where shards hold them, ``records`` (root arrays and groups of
    the physical flight) and ``sensors`` (samples over all recorded shards, rates in Hz)."""
    import h5py

    info: dict = {"dynamics": m.config["trajectory"].get("dynamics", "kinematic"), "records": []}
    counts = {"imu_samples": 0, "gnss_samples": 0}
    span = {}
    for i in sorted(m.shards):
        with h5py.File(m.shard_path(directory, i), "r") as f:
            if i == min(m.shards):
                info["records"] = [k for k in BODY_SCHEMA if k in f] + (["sensors"] if "sensors" in f else [])
            if "sensors" not in f:
                continue
            for key, clock in (("imu_samples", "imu_time"), ("gnss_samples", "gnss_time")):
                ts = f["sensors"][clock][()]
                counts[key] += int(ts.size)
                if ts.size > 1:
                    span.setdefault(key, float(ts[1] - ts[0]))
    if "sensors" in info["records"]:
        info["sensors"] = {**counts, "imu_hz": 1.0 / span["imu_samples"] if "imu_samples" in span else None,
                           "gnss_hz": 1.0 / span["gnss_samples"] if "gnss_samples" in span else None}
    return info


def _gb(n: int) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"


def _flight_text(fl: dict) -> str:
    text = str(fl.get("dynamics", "kinematic"))
    if fl.get("records"):
        text += f" (records {', '.join(fl['records'])})"
    sn = fl.get("sensors")
    if sn:
        rate = lambda hz: f" at {hz:.4g} Hz" if hz else ""
        text += (f"; IMU {sn['imu_samples']} samples{rate(sn['imu_hz'])}, GNSS {sn['gnss_samples']} fixes"
                 f"{rate(sn['gnss_hz'])}")
    return text


def format_table(info: dict) -> str:
    """The summary as an aligned two-column text table."""
    s, fr, res, b = info["shards"], info["frames"], info["resolution"], info["bytes"]
    smp, dep = info["sample"], info["depth"]
    variants = ", ".join(f"{k} ({v['shards']}/{v['of']} shards)" for k, v in info["variants"].items()) or "none"
    rows = [
        ("dataset", f"{info['directory']} (format {info['format_version']}, swarmgen {info['swarmgen_version']}, "
                    f"seed {info['seed']})"),
        ("shards", f"{s['recorded']} of {s['total']} ({s['frames_per_shard']} frames each)"),
        ("frames", f"{fr['recorded']} of {fr['total']}"),
        ("drones", str(info["drones"])),
        ("views", str(info["views"])),
        ("resolution", f"{res['width']}x{res['height']} px, {res['fov_deg']:g} deg horizontal FOV"),
        ("modalities", ", ".join(info["modalities"]) or "-"),
        ("compression", str(info["compression"])),
        ("flight", _flight_text(info.get("flight") or {})),
        ("variants", variants),
        ("size on disk", f"{_gb(b['on_disk'])} (shards {_gb(b['shards'])}, variants {_gb(b['variants'])})"),
    ]
    where = "all views" if smp["all"] else f"a sample of {smp['views']} of {smp['of']} views ({smp['frames']} frames " \
                                            "spread over the flight; --sample 0 for all)"
    rows.append(("pixel statistics", f"from {where}"))
    for name, share in info["class_shares"].items():
        rows.append((f"  class {name}", f"{100 * share:6.2f} %"))
    if dep["min_m"] is not None:
        rows.append(("  depth range", f"{dep['min_m']:.2f} .. {dep['max_m']:.2f} m"))
    if dep["invalid_fraction"] is not None:
        rows.append(("  invalid depth", f"{100 * dep['invalid_fraction']:.2f} % of pixels (0 = sky / nothing hit)"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
