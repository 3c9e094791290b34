"""Shared pieces of the ``bench/`` scripts: recorded figures, interleaved rounds, raw render cost.

Every script builds a :class:`Report`.  ``rep.figure(key, value, fmt)`` records a
measured figure and returns it formatted exactly as the script prints it;
``rep.print`` prints a line and keeps it.  With ``--json PATH`` (``add_common_args``)
the script writes ``{"script", "argv", "figures": {key: {"value", "text"}}, "stdout"}``
to PATH, which ``bench/run_all.py`` collects and ``bench/make_doc.py`` turns into
docs/benchmarks.md (``{{script.key}}`` in the template is replaced by ``text``).

``draw_rate`` is the one definition of the *raw* rasteriser cost used by
``bench/render.py`` and ``bench/render_backends.py``: ``Renderer.draw`` (camera pose,
both GL passes, read-back; no decoding into a View).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path


class Report:
    """Figures (key -> value and printed text) and the lines printed, of one script run."""

    def __init__(self, script: str, argv=None):
        self.script = script
        self.argv = list(sys.argv[1:] if argv is None else argv)
        self.figures: dict[str, dict] = {}
        self.lines: list[str] = []

    def figure(self, key: str, value, fmt: str = "") -> str:
        """Record ``value`` under ``key`` (unique); returns ``format(value, fmt)``."""
        if key in self.figures:
            raise KeyError(f"figure {key!r} recorded twice")
        text = format(value, fmt)
        self.figures[key] = {"value": value, "text": text}
        return text

    def print(self, line: str = "") -> None:
        print(line, flush=True)
        self.lines.append(line)

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        """Print a markdown table (cells already formatted)."""
        self.print("| " + " | ".join(header) + " |")
        self.print("|" + "---|" * len(header))
        for row in rows:
            self.print("| " + " | ".join(str(c) for c in row) + " |")

    def save(self, path: Path | None) -> None:
        if path is None:
            return
        text = "\n".join(self.lines) + "\n"
        missing = [k for k, f in self.figures.items() if f["text"] not in text]
        if missing:  # a recorded figure must also be printed
            raise RuntimeError(f"{self.script}: figures recorded but not printed: {', '.join(missing)}")
        doc = {"script": self.script, "argv": self.argv, "figures": self.figures, "stdout": text}
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(f"{path}.tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        os.replace(tmp, path)


def add_common_args(ap) -> None:
    ap.add_argument("--json", type=Path, default=None,
                    help="also write the figures and the printed lines to this JSON file")
    ap.add_argument("--quick", action="store_true", help="smaller sizes (what `make bench` uses)")


def rotated(keys: list, k: int) -> list:
    """``keys`` rotated by ``k`` (round k of an interleaved measurement starts at a new key)."""
    k %= len(keys)
    return keys[k:] + keys[:k]


def alternating(keys: list, k: int) -> list:
    """``keys`` in order on even rounds, reversed on odd rounds."""
    return list(keys) if k % 2 == 0 else list(keys)[::-1]


def draw_rate(renderer, poses) -> float:
    """Raw rasteriser rate (views/s) of ``renderer`` over ``poses`` ((n, 4, 4) world_from_camera):
    ``renderer.draw`` per pose (pose, both GL passes, read-back), no decoding."""
    t = time.perf_counter()
    for T in poses:
        renderer.draw(T)
    return len(poses) / (time.perf_counter() - t)


def render_rate(renderer, poses) -> float:
    """Complete View records per second (``renderer.render``: raw + id/depth decoding)."""
    t = time.perf_counter()
    for T in poses:
        renderer.render(T)
    return len(poses) / (time.perf_counter() - t)


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"
