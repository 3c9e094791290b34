"""The file checks (no decoding; ``swarmgen verify --checksums-only`` runs only these):
present, of the recorded size, of the recorded sha256."""

from __future__ import annotations

from pathlib import Path

from ...store import sha256_file
from .report import Problem


def check_file(path: Path, rec: dict, what: str, fix: str) -> tuple[Problem | None, int]:
    """(the first problem of ``path`` against its manifest record, or None; its size or -1 if missing)."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return Problem(path, "present", f"missing ({what} is recorded in the manifest but the file is gone)",
                       fix.replace("delete it and ", "")), -1
    if size < rec["bytes"]:
        return Problem(path, "size", f"truncated ({size} of {rec['bytes']} bytes)", fix), size
    if size != rec["bytes"]:
        return Problem(path, "size", f"altered (size {size} != recorded {rec['bytes']} bytes)", fix), size
    if sha256_file(path) != rec["sha256"]:
        return Problem(path, "sha256", "altered (sha256 differs from the manifest: bytes changed)", fix), size
    return None, size
