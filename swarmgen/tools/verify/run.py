"""The checks in the order they run, and :func:`verify_dataset`."""

from __future__ import annotations

import os
from pathlib import Path

from ... import FORMAT_VERSION
from ...store import DatasetError, load_manifest
from . import contents, physical, variants, vehicles
from .context import CORRUPT_FIX, RENDER_FIX, ShardContext, VariantContext, plain
from .files import check_file
from .pixels import check_pixels
from .report import Check, Problem, Report, run_checks

# a shard's checks, in order (names are what a report's line ends with: [check: NAME])
SHARD_CHECKS: tuple[Check, ...] = (
    Check("format_version", contents.check_format_version, gate=True),
    Check("attributes", contents.check_attributes, gate=True),
    Check("identity", contents.check_identity, gate=True),
    Check("shard_range", contents.check_shard_range, gate=True),
    Check("spec", contents.check_spec, gate=True),
    Check("fine_table", contents.check_fine_table, gate=True),
    Check("pixels", check_pixels),  # runs pixels.FRAME_CHECKS; its findings carry their names
    Check("camera_finite", contents.check_camera_finite),
    Check("camera_rigid", contents.check_camera_rigid, needs=("camera_finite",)),
    Check("quaternion", contents.check_quaternion),
    Check("position", contents.check_position, needs=("camera_finite",)),
    Check("frame_index", contents.check_frame_index),
    Check("vehicle_presence", vehicles.check_presence),
    Check("vehicle_finite", vehicles.check_finite, needs=("vehicle_presence",)),
    Check("vehicle_heading", vehicles.check_heading, needs=("vehicle_presence",)),
    Check("vehicle_count", vehicles.check_count, needs=("vehicle_presence",)),
    Check("vehicle_same", vehicles.check_same, needs=("vehicle_presence", "vehicle_count")),
    Check("vehicle_classes", vehicles.check_classes, needs=("vehicle_presence", "vehicle_count")),
    Check("vehicle_kind", vehicles.check_kind, needs=("vehicle_presence", "vehicle_count")),
    Check("vehicle_moving", vehicles.check_moving, needs=("vehicle_presence", "vehicle_count")),
    Check("vehicle_parked", vehicles.check_parked,
          needs=("vehicle_presence", "vehicle_count", "vehicle_finite", "vehicle_moving")),
    Check("flight_records", physical.check_records, gate=True),
    Check("flight_finite", physical.check_finite, gate=True),
    Check("body_rigid", physical.check_body_rigid),
    Check("sensor_clocks", physical.check_clocks),
)

# a variant file's checks, in order
VARIANT_CHECKS: tuple[Check, ...] = (
    Check("variant_identity", variants.check_identity, gate=True),
    Check("variant_format_version", variants.check_format_version, gate=True),
    Check("variant_spec", variants.check_spec, gate=True),
    Check("variant_decode", variants.check_decode),
)


def open_h5(path: Path, fix: str):
    """(h5py.File, its attributes as plain values, None) or (None, None, the problem)."""
    import h5py
    import hdf5plugin  # noqa: F401  (blosc filter)

    try:
        f = h5py.File(path, "r")
    except OSError:
        return None, None, Problem(path, "hdf5", "not an HDF5 file (truncated or foreign)", fix)
    return f, {k: plain(v) for k, v in f.attrs.items()}, None


def check_shard(path: Path, index: int, m, state: dict) -> list[Problem]:
    """The :data:`SHARD_CHECKS` of shard ``index`` of manifest ``m`` at ``path``;
    ``state`` is shared by the shards of one dataset (the vehicle table's reference)."""
    f, attrs, problem = open_h5(path, RENDER_FIX)
    if problem is not None:
        return [problem]
    with f:
        return run_checks(SHARD_CHECKS, ShardContext(path, index, m, f, attrs, state), path, RENDER_FIX)


def check_variant(path: Path, key: str, v: dict, index: int, m) -> list[Problem]:
    """The :data:`VARIANT_CHECKS` of variant ``key``'s file of shard ``index``."""
    f, attrs, problem = open_h5(path, CORRUPT_FIX)
    if problem is not None:
        return [problem]
    with f:
        return run_checks(VARIANT_CHECKS, VariantContext(path, key, v, index, m, f, attrs), path, CORRUPT_FIX)


def verify_dataset(directory: str | os.PathLike, contents: bool = True) -> Report:
    """Check dataset ``directory`` against its manifest; ``contents=False`` checks only
    presence, sizes and checksums (no decoding).  Never raises for a damaged dataset:
    every finding is a :class:`~.report.Problem` of the report."""
    directory = Path(directory)
    report = Report()
    try:
        m = load_manifest(directory)
    except DatasetError as e:
        report.findings.append(Problem(None, "manifest", str(e)))
        return report
    if m.format_version != FORMAT_VERSION:
        report.findings.append(Problem(directory / "manifest.json", "manifest",
                                       f"format_version {m.format_version} is not {FORMAT_VERSION}",
                                       "re-render the dataset with this swarmgen"))

    def file_ok(path: Path, rec: dict, what: str, fix: str) -> bool:
        problem, size = check_file(path, rec, what, fix)
        if size >= 0:
            report.files += 1
            report.bytes += size
        if problem is not None:
            report.findings.append(problem)
        return problem is None

    state: dict = {}  # what the vehicle tables of the shards checked so far hold
    for i in range(m.n_shards):
        rec = m.shards.get(i)
        if rec is None:
            report.findings.append(Problem(directory, "manifest", f"shard {i} not rendered yet (not in the manifest)",
                                           "rerun `swarmgen render` with the same --out to finish it"))
            continue
        path = directory / rec["file"]
        if file_ok(path, rec, f"shard {i}", RENDER_FIX) and contents:
            report.findings += check_shard(path, i, m, state)
    for key, v in sorted(m.variants.items()):
        for i in range(m.n_shards):
            rec = v["shards"].get(i)
            if rec is None:
                report.findings.append(Problem(directory, "manifest", f"variant {key} lacks shard {i}",
                                               "rerun `swarmgen corrupt`"))
                continue
            path = directory / rec["file"]
            if not file_ok(path, rec, f"variant {key} of shard {i}", CORRUPT_FIX):
                continue
            if i in m.shards and rec["source_sha256"] != m.shards[i]["sha256"]:
                report.findings.append(Problem(path, "variant_source", f"stale (made from another version of shard {i})",
                                               CORRUPT_FIX))
            elif contents:
                report.findings += check_variant(path, key, v, i, m)
    return report
