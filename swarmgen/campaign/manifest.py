"""The campaign manifest, ``OUT/campaign.json``, and reading a campaign's runs.

A campaign directory holds ``campaign.json`` and one ordinary swarmgen dataset per run
under ``runs/<run-id>/`` (its own ``manifest.json`` and shards).  The campaign
manifest records the campaign's base (what run ids are relative to) and the runs in
the order they were first planned into the directory, each with its parameters and
layout.  Rerunning a grown campaign appends the new runs, so positions and ids of the
existing ones never change.  Every update is read-modify-write under the directory
lock, published with an atomic rename.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .. import __version__
from ..config import SwarmgenError
from ..store import DatasetError, DirLock, load_manifest, missing_shards, write_text_atomic
from ..store.manifest import first_difference

CAMPAIGN_MANIFEST = "campaign.json"
FORMAT = "swarmgen-campaign"
FORMAT_VERSION = 1
RUNS_DIR = "runs"


class CampaignError(SwarmgenError):
    """A directory is not a (readable) campaign directory, or holds another campaign."""


@dataclass(frozen=True)
class Run:
    """One run of a campaign directory.

    ``path`` is an ordinary swarmgen dataset directory; ``params`` maps axis names to
    JSON values.  ``complete`` is True when every shard of the run is recorded in its
    manifest and on disk with the recorded size (the cheap check of
    ``swarmgen.store.missing_shards``; ``swarmgen campaign status --verify`` reads the
    bytes); ``shards_done`` of ``n_shards`` are.
    """

    id: str
    path: Path
    params: dict
    complete: bool
    shards_done: int
    n_shards: int
    n_drones: int
    n_frames: int

    @property
    def views(self) -> int:
        return self.n_drones * self.n_frames


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def manifest_path(out: str | os.PathLike) -> Path:
    return Path(out) / CAMPAIGN_MANIFEST


def read_campaign_manifest(out: str | os.PathLike) -> dict:
    """The parsed ``OUT/campaign.json``; :class:`CampaignError` if OUT is not a campaign."""
    path = manifest_path(out)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, NotADirectoryError):
        raise CampaignError(f"{out} is not a campaign directory (no {CAMPAIGN_MANIFEST}); pass the --out "
                            "directory of `swarmgen campaign run`") from None
    except OSError as e:
        raise CampaignError(f"{path}: cannot read ({e.strerror}); check the path and permissions") from None
    except (ValueError, UnicodeDecodeError):
        raise CampaignError(f"{path}: corrupt campaign manifest (not JSON); rerun `swarmgen campaign run` "
                            "with the campaign file to rewrite it") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT or not isinstance(d.get("runs"), list):
        raise CampaignError(f"{path}: not a swarmgen campaign manifest; pass the --out directory of "
                            "`swarmgen campaign run`")
    if not isinstance(d.get("format_version"), int) or d["format_version"] > FORMAT_VERSION:
        raise CampaignError(f"{path}: campaign format_version {d.get('format_version')!r} is not supported "
                            f"by this swarmgen (up to {FORMAT_VERSION}); upgrade swarmgen")
    for r in d["runs"]:
        if not (isinstance(r, dict) and isinstance(r.get("id"), str) and isinstance(r.get("params"), dict)
                and isinstance(r.get("path"), str)):
            raise CampaignError(f"{path}: corrupt run record {r!r}; rerun `swarmgen campaign run` to rewrite it")
    return d


def _run_record(run) -> dict:
    t = run.config.trajectory
    return {"id": run.id, "params": run.params, "path": f"{RUNS_DIR}/{run.id}", "n_drones": t.drones,
            "n_frames": t.frames, "n_shards": run.n_shards, "views": run.views,
            "resolution": [t.camera.width, t.camera.height]}


def check_compatible(out: Path, spec) -> None:
    """Raise :class:`CampaignError` unless OUT is absent, empty, or holds a campaign with
    the same base as ``spec`` (so that equal run ids mean equal runs).  Writes nothing."""
    if not out.exists():
        return
    if not out.is_dir():
        raise CampaignError(f"--out {out}: exists and is not a directory; choose a directory path")
    if not manifest_path(out).exists():
        if any(out.iterdir()):
            raise CampaignError(f"--out {out}: not empty and not a campaign directory (no {CAMPAIGN_MANIFEST}); "
                                "choose a new or empty directory")
        return
    d = read_campaign_manifest(out)
    if d.get("base") != spec.base_identity():
        diff = first_difference(d.get("base"), spec.base_identity()) or "base differs"
        raise CampaignError(f"{out} holds a campaign with a different base ({diff}); run ids mean other runs "
                            "there: choose a new --out, or change only the vary: groups")


def record_campaign(out: Path, spec) -> dict:
    """Create or update ``OUT/campaign.json`` with ``spec``'s runs (new ones appended);
    return the manifest.  Call :func:`check_compatible` first."""
    out.mkdir(parents=True, exist_ok=True)
    with DirLock(out):
        now = _now()
        if manifest_path(out).exists():
            d = read_campaign_manifest(out)
        else:
            d = {"format": FORMAT, "format_version": FORMAT_VERSION, "name": spec.name, "seed": spec.seed,
                 "base": spec.base_identity(), "runs": [], "created": now, "swarmgen_version": __version__}
        known = {r["id"] for r in d["runs"]}
        d["runs"].extend(_run_record(r) for r in spec.runs if r.id not in known)
        d["name"], d["source"], d["updated"] = spec.name, spec.source, now
        write_text_atomic(manifest_path(out), json.dumps(d, indent=2, sort_keys=True) + "\n")
    return d


def load_runs(out_dir: str | os.PathLike) -> list[Run]:
    """The runs of campaign directory ``out_dir``, in the campaign manifest's order.

    Every run planned into the directory is listed, finished or not: check
    ``run.complete`` (all shards present with their recorded sizes) before reading a
    run; an incomplete run's dataset directory may lack shards or, if the campaign was
    stopped before the run was initialised, its manifest (then ``shards_done`` is 0).
    Raises :class:`~swarmgen.config.SwarmgenError` (one line) when ``out_dir`` is not a
    campaign directory.  Imports neither Ray nor torch.
    """
    out = Path(out_dir)
    d = read_campaign_manifest(out)
    runs = []
    for r in d["runs"]:
        path = out / r["path"]
        n_shards = int(r.get("n_shards", 0))
        try:
            m = load_manifest(path)
            n_shards = m.n_shards
            done = n_shards - len(missing_shards(path))
        except DatasetError:
            done = 0
        runs.append(Run(id=r["id"], path=path, params=dict(r["params"]), complete=n_shards > 0 and done == n_shards,
                        shards_done=done, n_shards=n_shards, n_drones=int(r.get("n_drones", 0)),
                        n_frames=int(r.get("n_frames", 0))))
    return runs
