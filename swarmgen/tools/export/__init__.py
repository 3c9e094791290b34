"""Export a dataset to other layouts (``swarmgen export DIR --format NAME OUT``).

Formats are registered by name in :data:`FORMATS`; each writes resumably into an
:class:`~.target.ExportDir`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from ...config import SwarmgenError
from ...store import load_manifest
from ...store.space import disk_full, is_disk_full
from .airsim import export_airsim
from .coco import export_coco
from .opencood import export_opencood
from .png import export_png

FORMATS = {"airsim": export_airsim, "png": export_png, "coco": export_coco, "opencood": export_opencood}


@dataclass(frozen=True)
class ExportSummary:
    out: Path
    fmt: str
    written: int
    skipped: int
    seconds: float
    already_complete: bool

    def text(self) -> str:
        if self.already_complete:
            return f"{self.out}: already a complete {self.fmt} export of this dataset; nothing to do"
        return (f"wrote {self.out} ({self.fmt}): {self.written} files written, {self.skipped} already there, "
                f"{self.seconds:.1f} s")


def export_dataset(directory: str | os.PathLike, out: str | os.PathLike, fmt: str,
                   progress: bool = False, **options) -> ExportSummary:
    """Export ``directory`` to ``out`` in format ``fmt`` (one of :data:`FORMATS`);
    ``options`` go to the format (``airsim``: the fields of :class:`.airsim.AirSimOptions`)."""
    if fmt not in FORMATS:
        raise SwarmgenError(f"--format {fmt!r}: unknown export format; valid: {', '.join(FORMATS)}")
    if options and fmt != "airsim":
        names = ", ".join("--" + k.replace("_", "-") for k in sorted(options))
        raise SwarmgenError(f"{names}: only for --format airsim; drop it for --format {fmt}")
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        m = load_manifest(directory)
        bar = tqdm(total=m.n_frames * m.n_drones, unit="view", desc=f"export {fmt}", delay=1.0)
    views = 0

    def count(n: int) -> None:
        nonlocal views
        views += n
        if bar is not None:
            bar.update(n)

    try:
        target = FORMATS[fmt](directory, out, progress=count, **options)
    except Exception as e:
        if not is_disk_full(e):
            raise
        # the rest of the export at the size per view of what is on disk so far; before
        # the first frame is done, the size of the dataset's shards (the same views)
        size = sum(p.stat().st_size for p in Path(out).rglob("*") if p.is_file())
        m = load_manifest(directory)
        left = m.n_frames * m.n_drones - views
        needed = size / views * left if views else sum(r["bytes"] for r in m.shards.values())
        raise disk_full(e, out, max(needed, 0.0), "swarmgen export", "files already written") from None
    finally:
        if bar is not None:
            bar.close()
    done = target.written == 0 and target.skipped == 0
    return ExportSummary(Path(out), fmt, target.written, target.skipped, time.perf_counter() - t0, done)
