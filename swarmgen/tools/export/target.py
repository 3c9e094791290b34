"""An export's output directory: refused unless empty or a previous export of the same
dataset, files that appear only when complete, resume, and a completion marker.

``OUT/.swarmgen-export.json`` records what the directory is an export of (format, the
dataset's config hash, every source file's sha256, plus format-specific keys) and
whether it is complete.  Every file is written under a temporary sibling name and
renamed, so a file under its final name is whole; a rerun after a crash skips those
and writes the rest.  The marker says ``"complete": true`` only after all files were
written and flushed to disk (``os.sync``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ...config import SwarmgenError
from ...store import Manifest, clean_stale_temps, write_text_atomic
from ...store.atomic import atomic_write

MARKER = ".swarmgen-export.json"


def export_identity(m: Manifest, fmt: str, **extra) -> dict:
    """What makes two exports the same: format, dataset config, every source file's checksum."""
    return {"format": fmt, "config_hash": m.config_hash, "format_version": m.format_version,
            "shards": {str(i): r["sha256"] for i, r in sorted(m.shards.items())},
            "variants": {k: {str(i): r["sha256"] for i, r in sorted(v["shards"].items())}
                         for k, v in sorted(m.variants.items())}, **extra}


class ExportDir:
    """The output directory of one export (see the module docstring)."""

    def __init__(self, out: str | os.PathLike, identity: dict):
        self.out = Path(out)
        self.identity = identity
        self.complete = False
        self.written = self.skipped = 0
        marker = self.out / MARKER
        if self.out.exists() and not self.out.is_dir():
            raise SwarmgenError(f"{self.out}: exists and is not a directory; choose a new directory for OUT")
        if self.out.is_dir() and any(self.out.iterdir()):
            try:
                old = json.loads(marker.read_text())
            except (OSError, ValueError):
                raise SwarmgenError(f"{self.out}: not empty and not a swarmgen export; choose an empty or new "
                                    "directory for OUT") from None
            if old.get("identity") != identity:
                what = old.get("identity", {}).get("format", "?")
                raise SwarmgenError(f"{self.out}: holds an export (format {what}) of another dataset, format, "
                                    "location or export options; "
                                    "choose an empty or new directory for OUT, or delete it")
            self.complete = bool(old.get("complete"))
            for d, _, _ in os.walk(self.out):  # temporaries of a killed run
                clean_stale_temps(d)
        else:
            self.out.mkdir(parents=True, exist_ok=True)
            self._mark(False)

    def _mark(self, complete: bool) -> None:
        write_text_atomic(self.out / MARKER, json.dumps({"identity": self.identity, "complete": complete},
                                                        indent=1, sort_keys=True) + "\n")

    def has(self, rel: str) -> bool:
        """Whether file ``rel`` (relative to OUT) already exists (then it is complete)."""
        return (self.out / rel).exists()

    def path(self, rel: str) -> Path:
        return (self.out / rel).resolve()

    def write(self, rel: str, data: bytes, replace: bool = False) -> bool:
        """Write ``data`` to ``OUT/rel`` unless it exists (``replace`` rewrites it); True if written."""
        final = self.out / rel
        if final.exists() and not replace:
            self.skipped += 1
            return False
        final.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(final, fsync=False) as tmp:  # finish() flushes everything once
            tmp.write_bytes(data)
        self.written += 1
        return True

    def finish(self) -> None:
        """Flush everything to disk, then mark the export complete."""
        os.sync()
        self._mark(True)
        self.complete = True
