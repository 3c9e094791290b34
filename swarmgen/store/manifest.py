"""The dataset manifest, ``DIR/manifest.json``: what a dataset is and which shards exist.

A dataset directory holds ``manifest.json`` plus shard files (``shard-00000.h5`` ...).
The manifest records the full config (and its hash), the frame/shard layout and, per
finished shard, its file name, global frame range, size and sha256.  A render resumes
by re-rendering :func:`missing_shards`; every update is read-modify-write under
:class:`~swarmgen.store.atomic.DirLock` and published with an atomic rename, so
concurrent renders into one directory never lose or corrupt a record.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from swarmgen import FORMAT_VERSION, __version__
from swarmgen.config.base import SwarmgenError, to_dict

from .atomic import DirLock, clean_stale_temps, write_text_atomic

MANIFEST_NAME = "manifest.json"


class DatasetError(SwarmgenError):
    """A directory is not a (readable, supported) swarmgen dataset."""


class DatasetConflictError(DatasetError):
    """The directory already holds a dataset made with a different config or layout."""


def sha256_file(path: str | os.PathLike, chunk_size: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in ``chunk_size``-byte blocks (constant memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk_size):
            h.update(block)
    return h.hexdigest()


def canonical_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces) of a config dict or dataclass."""
    return json.dumps(to_dict(obj), sort_keys=True, separators=(",", ":"))


def config_hash(config: Any) -> str:
    """sha256 hex of :func:`canonical_json` of ``config``."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def shard_frames(n_frames: int, frames_per_shard: int, index: int) -> tuple[int, int]:
    """Global frame range ``[start, stop)`` of shard ``index``; the last shard may be short."""
    n_shards = -(-n_frames // frames_per_shard)
    if not 0 <= index < n_shards:
        raise IndexError(f"shard {index} out of range: the dataset has {n_shards} shards")
    start = index * frames_per_shard
    return start, min(start + frames_per_shard, n_frames)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@dataclasses.dataclass
class Manifest:
    """Contents of ``manifest.json``.

    ``shards`` maps shard index -> ``{"file": name relative to DIR, "frame_start",
    "frame_stop" (global, stop exclusive), "sha256": hex, "bytes": size}``; only finished
    shards appear.  ``created``/``updated`` are ISO-8601 UTC timestamps.
    """

    format_version: int
    config: dict
    config_hash: str
    seed: int
    n_frames: int
    n_drones: int
    frames_per_shard: int
    n_shards: int
    shards: dict[int, dict]
    created: str
    updated: str
    swarmgen_version: str
    # corrupted RGB sets: key "NAME/INTENSITY" -> {"corruption", "intensity",
    # "shards": {index: {"file", "sha256", "bytes", "source_sha256"}}}
    variants: dict = dataclasses.field(default_factory=dict)

    # Layout keys compared (besides the config) when re-opening a dataset.
    LAYOUT = ("format_version", "seed", "n_frames", "n_drones", "frames_per_shard", "swarmgen_version")

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        d["shards"] = {str(i): rec for i, rec in sorted(self.shards.items())}
        d["variants"] = {k: dict(v, shards={str(i): r for i, r in sorted(v["shards"].items())})
                         for k, v in sorted(self.variants.items())}
        return json.dumps(d, indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str = MANIFEST_NAME) -> "Manifest":
        """Parse manifest text; :class:`DatasetError` naming ``where`` if malformed/too new."""
        fix = "delete the directory and rerun `swarmgen render`"
        try:
            d = json.loads(text)
            if not isinstance(d, dict):
                raise ValueError("not a JSON object")
            version = d.get("format_version")
            if isinstance(version, int) and version > FORMAT_VERSION:
                raise DatasetError(
                    f"{where}: dataset format_version {version} is newer than this swarmgen supports "
                    f"({FORMAT_VERSION}); upgrade swarmgen"
                )
            names = [f.name for f in dataclasses.fields(cls)]
            optional = {"variants"}
            missing = [k for k in names if k not in d and k not in optional]
            if missing:
                raise ValueError(f"missing key {missing[0]!r}")
            d = {k: d[k] for k in names if k in d}
            d["shards"] = {int(i): dict(rec) for i, rec in d["shards"].items()}
            d["variants"] = {k: dict(v, shards={int(i): dict(r) for i, r in v["shards"].items()})
                             for k, v in d.get("variants", {}).items()}
            return cls(**d)
        except DatasetError:
            raise
        except (ValueError, TypeError, AttributeError) as e:
            raise DatasetError(f"{where}: corrupt manifest ({e}); {fix}") from None

    def shard_identity(self, index: int) -> dict:
        """The attributes that tie recorded shard ``index`` to this dataset: ``seed``,
        ``shard_index``, ``frame_start``, ``frame_stop`` (what every reader compares with the
        file's attributes before trusting it: :func:`identity_difference`)."""
        rec = self.shards[index]
        return {"seed": self.seed, "shard_index": index, "frame_start": rec["frame_start"],
                "frame_stop": rec["frame_stop"]}

    def shard_path(self, directory: str | os.PathLike, index: int) -> Path:
        """Path of recorded shard ``index`` (KeyError if not recorded)."""
        return Path(directory) / self.shards[index]["file"]


def manifest_path(directory: str | os.PathLike) -> Path:
    return Path(directory) / MANIFEST_NAME


def identity_difference(attrs: dict, want: dict) -> str | None:
    """The first of ``want``'s keys whose value in a file's ``attrs`` differs, as
    ``"KEY is GOT, the manifest says WANT"``; None when all agree (NumPy scalars compare
    as Python values)."""
    for key, value in want.items():
        got = attrs.get(key)
        got = got.item() if hasattr(got, "item") else got
        if got != value:
            return f"{key} is {got!r}, the manifest says {value!r}"
    return None


def load_manifest(directory: str | os.PathLike) -> Manifest:
    """Read ``DIR/manifest.json``; :class:`DatasetError` if DIR is not a swarmgen dataset."""
    path = manifest_path(directory)
    try:
        text = path.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        raise DatasetError(
            f"{directory} is not a swarmgen dataset (no {MANIFEST_NAME}); "
            "pass the --out directory of `swarmgen render`"
        ) from None
    except OSError as e:
        raise DatasetError(f"{path}: cannot read ({e.strerror}); check the path and permissions") from None
    return Manifest.from_json(text, str(path))


def _save(directory: Path, m: Manifest) -> None:
    write_text_atomic(manifest_path(directory), m.to_json())


def first_difference(old: Any, new: Any, where: str = "") -> str | None:
    """``"key.path: old != new"`` for the first differing key of two JSON values, or None."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new), key=str):
            sub = f"{where}.{k}" if where else str(k)
            if k not in old or k not in new:
                return f"{sub}: {'absent' if k not in old else json.dumps(old[k])} != " \
                       f"{'absent' if k not in new else json.dumps(new[k])}"
            diff = first_difference(old[k], new[k], sub)
            if diff:
                return diff
        return None
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new)):
            diff = first_difference(a, b, f"{where}[{i}]")
            if diff:
                return diff
        return None
    if old != new or type(old) is not type(new):
        text = f"{json.dumps(old)} != {json.dumps(new)}"
        return f"{where or 'config'}: {text if len(text) <= 80 else text[:77] + '...'}"
    return None


def init_dataset(
    directory: str | os.PathLike, config: Any, seed: int, n_frames: int, n_drones: int, frames_per_shard: int
) -> Manifest:
    """Create dataset DIR (and its manifest) or re-open it for resuming.

    ``config`` is the full config (dict or config dataclass).  If DIR already holds a
    manifest it is returned when config, seed and layout are equal; otherwise
    :class:`DatasetConflictError` names the first differing key, unless no shard was
    finished yet (then the new config replaces the old).  Stale temp files of dead
    writers are removed.
    """
    for name, v in (("n_frames", n_frames), ("n_drones", n_drones), ("frames_per_shard", frames_per_shard)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"init_dataset: {name} must be a positive integer, got {v!r}")
    directory = Path(directory)
    cfg = json.loads(canonical_json(config))
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatasetError(f"{directory}: cannot create directory ({e.strerror}); choose another --out") from None
    with DirLock(directory):
        clean_stale_temps(directory)
        now = _now()
        new = Manifest(
            format_version=FORMAT_VERSION, config=cfg, config_hash=config_hash(cfg), seed=seed,
            n_frames=n_frames, n_drones=n_drones, frames_per_shard=frames_per_shard,
            n_shards=-(-n_frames // frames_per_shard), shards={}, created=now, updated=now,
            swarmgen_version=__version__,
        )
        if not manifest_path(directory).exists():
            _save(directory, new)
            return new
        old = load_manifest(directory)
        diff = None
        if old.config_hash != new.config_hash:
            diff = first_difference(old.config, new.config) or "config_hash differs"
        else:
            for key in Manifest.LAYOUT:
                if getattr(old, key) != getattr(new, key):
                    diff = f"{key}: {getattr(old, key)!r} != {getattr(new, key)!r}"
                    break
        if diff and not old.shards and not old.variants:
            _save(directory, new)  # nothing was finished under the old config: start afresh
            return new
        if diff:
            raise DatasetConflictError(
                f"{directory} already holds a dataset made with a different config ({diff}); "
                f"choose a new --out or delete {directory}"
            )
        return old


def record_shard(directory: str | os.PathLike, index: int, file_path: str | os.PathLike) -> Manifest:
    """Record finished shard ``index`` (file inside DIR) in the manifest; return the manifest.

    The checksum is computed before taking the lock; the manifest is then re-read,
    updated and atomically rewritten under :class:`DirLock`, so concurrent writers from
    several processes never lose each other's records.
    """
    directory = Path(directory)
    file_path = Path(file_path)
    if not file_path.is_absolute() and file_path.parent == Path("."):
        file_path = directory / file_path
    try:
        rel = file_path.resolve().relative_to(directory.resolve())
    except ValueError:
        raise ValueError(f"record_shard: {file_path} is not inside dataset directory {directory}") from None
    digest, size = sha256_file(file_path), file_path.stat().st_size
    with DirLock(directory):
        m = load_manifest(directory)
        start, stop = shard_frames(m.n_frames, m.frames_per_shard, index)
        m.shards[index] = {"file": rel.as_posix(), "frame_start": start, "frame_stop": stop,
                           "sha256": digest, "bytes": size}
        m.updated = _now()
        _save(directory, m)
    return m


def variant_key(corruption: str, intensity: int) -> str:
    """Manifest key of a corrupted set, e.g. ``"mb+sn/3"``."""
    return f"{corruption}/{intensity}"


def record_variant(directory: str | os.PathLike, corruption: str, intensity: int, index: int,
                   file_path: str | os.PathLike) -> Manifest:
    """Record the finished variant file of shard ``index`` (inside DIR) under the lock."""
    directory = Path(directory)
    file_path = Path(file_path)
    rel = file_path.resolve().relative_to(directory.resolve())
    digest, size = sha256_file(file_path), file_path.stat().st_size
    with DirLock(directory):
        m = load_manifest(directory)
        key = variant_key(corruption, intensity)
        v = m.variants.setdefault(key, {"corruption": corruption, "intensity": int(intensity), "shards": {}})
        v["shards"][index] = {"file": rel.as_posix(), "sha256": digest, "bytes": size,
                              "source_sha256": m.shards[index]["sha256"]}
        m.updated = _now()
        _save(directory, m)
    return m


def missing_variants(directory: str | os.PathLike, corruption: str, intensity: int) -> list[int]:
    """Shard indices whose variant (corruption, intensity) is absent, its file missing or
    resized, or made from a clean shard that has changed since (cheap check)."""
    directory = Path(directory)
    m = load_manifest(directory)
    recs = m.variants.get(variant_key(corruption, intensity), {}).get("shards", {})
    out = []
    for i in range(m.n_shards):
        rec = recs.get(i)
        try:
            ok = (rec is not None and (directory / rec["file"]).stat().st_size == rec["bytes"]
                  and i in m.shards and rec["source_sha256"] == m.shards[i]["sha256"])
        except OSError:
            ok = False
        if not ok:
            out.append(i)
    return out


def missing_shards(directory: str | os.PathLike) -> list[int]:
    """Shard indices still to render: not recorded, or file missing / size differs (cheap)."""
    directory = Path(directory)
    m = load_manifest(directory)
    out = []
    for i in range(m.n_shards):
        rec = m.shards.get(i)
        try:
            ok = rec is not None and (directory / rec["file"]).stat().st_size == rec["bytes"]
        except OSError:
            ok = False
        if not ok:
            out.append(i)
    return out


def verify_shards(directory: str | os.PathLike) -> list[str]:
    """Full check of every shard against the manifest (reads all bytes); [] if intact.

    Each problem is a one-line message naming the shard file and how to fix it.
    """
    directory = Path(directory)
    m = load_manifest(directory)
    fix = "rerun `swarmgen render` with the same --out to re-create it"
    problems = []
    for i in range(m.n_shards):
        rec = m.shards.get(i)
        if rec is None:
            problems.append(f"shard {i}: not rendered yet; {fix}")
            continue
        path = directory / rec["file"]
        try:
            size = path.stat().st_size
        except OSError:
            problems.append(f"{path}: shard {i} file is missing; {fix}")
            continue
        if size != rec["bytes"]:
            problems.append(f"{path}: size {size} != recorded {rec['bytes']} bytes; delete it and {fix}")
        elif sha256_file(path) != rec["sha256"]:
            problems.append(f"{path}: sha256 mismatch (file changed or corrupt); delete it and {fix}")
    return problems
