"""The scene pictures of the docs (docs/images/scenes/, in docs/districts.md and
docs/terrain.md): ``swarmgen scene preview`` of every generator at the docs' size.

    .venv/bin/python bench/district_views.py [--out docs/images/scenes] [--seed 0] [--only NAME ...]

A thin caller of :mod:`swarmgen.tools.scene_preview` (the code of the command): per
entry of :data:`SETS` it writes ``<generator>[-<spec>]-s<seed>-{map,map-classes,oblique,
oblique-classes}.png`` (and ``-height.png`` on terrain) and prints the equivalent
command.  Entries whose option the config does not take yet are skipped with a note.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: the docs' size: map side, oblique view width (pixels), palette colours
SIZE, VIEW, COLORS = 320, 240, 192
#: entry -> (scene file relative to the repository or None, --generator, --relief, --name or None
#: for the default ``<generator>[-<spec>][-relief<R>]-s<seed>``); s<seed> is appended to a name given
SETS = {
    "neighborhood": (None, "neighborhood", None, None),
    "downtown": (None, "downtown", None, None),
    "rural": (None, "rural", None, None),
    "hilly": ("scenes/hilly.yaml", None, None, None),
    "organic": ("scenes/organic.yaml", None, None, "organic"),
    "downtown-terrain": (None, "downtown", 24.0, None),
    "rural-hills": ("scenes/rural_hills.yaml", None, None, "rural-hills"),
    "mixed": ("scenes/mixed.yaml", None, None, None),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "scenes"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="+", choices=tuple(SETS), help="these entries only")
    a = ap.parse_args(argv)

    from swarmgen.config import ConfigError, SceneConfig, load_yaml
    from swarmgen.tools.scene_preview import default_name, preview_config, scene_preview

    for key in a.only or SETS:
        spec, generator, relief, stem = SETS[key]
        if spec is not None and not (ROOT / spec).exists():
            print(f"{key}: skipped ({spec} does not exist)")
            continue
        try:
            cfg = preview_config(load_yaml(SceneConfig, ROOT / spec) if spec else SceneConfig(), generator, relief)
        except ConfigError as e:
            print(f"{key}: skipped ({e})")
            continue
        seed = a.seed if cfg.seed is None else cfg.seed
        name = f"{stem}-s{seed}" if stem else default_name(cfg, seed, spec, relief)
        words = ["swarmgen scene preview"] + (["--scene", spec] if spec else []) + (["--generator", generator] if generator else [])
        words += (["--relief", f"{relief:g}"] if relief is not None else [])
        words += (["--name", name] if stem else [])
        words += ["--seed", str(seed), "--map-size", str(SIZE), "--view-size", str(VIEW), "--colors", str(COLORS),
                  "--out", a.out]
        s = scene_preview(cfg, seed, a.out, name=name, size=SIZE, view_size=(VIEW, VIEW * 3 // 4), colors=COLORS)
        print(f"{key}: {' '.join(words)}")
        print(f"  {s.text()}")
        for p in s.paths.values():
            print(f"  {p} ({p.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
