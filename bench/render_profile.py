"""Where a MuJoCo view's time goes: scene update, culling, each pass's draw calls, rasterisation, read-back.

    .venv/bin/python bench/render_profile.py [--views 96] [--rounds 4] [--fits 24] [--quick] [--json PATH]

Default scene (seed 0), the paper's flight (16 drones), 224 x 224, MuJoCo backend,
baked shadows, no MSAA.  ``--views`` poses spread evenly over the flight, split into
``--rounds`` chunks; each round measures every configuration on the same chunk
(order rotated; medians over all views printed).

1. Steps of one view, culling off and on (``BenchMujocoRenderer.stages``: each step run
   alone and waited for with ``mjr_finish``, so each is charged its own time):
   ``update`` (``mjv_updateScene``), ``cull`` (frustum test + compaction of the geom
   records), per pass (RGB; ids + depth): ``submit`` (``mjr_render``: MuJoCo's per-geom
   GL calls, Mesa's state validation, vertex processing and binning, in this thread),
   ``raster`` (``mjr_finish``: llvmpipe's threads rasterise and shade) and ``read``
   (``mjr_readPixels``: the copy into NumPy).  Their sum is the view's serial cost.
2. ``Renderer.draw`` as the product runs it, culling off / on, with the two passes
   in turn or overlapped (both submitted, then both read: the RGB raster runs
   while the id pass is submitted).
3. The fixed and per-geom costs: random subsets of the scene's geoms (culling off),
   alternately of small geoms (<= 4 triangles: ground tiles) and of large ones
   (>= 40: buildings, trees), of growing size, drawn into an 8 x 8 viewport (almost
   no pixels; submit + raster, the least of 3 runs) and fitted by least squares, per
   pass, as ``fixed + a * geoms + b * triangles`` (ms); ``--fits`` subsets.
   The pixel cost of a view is its raster time at 224 x 224 minus at 8 x 8 (same views).
4. Merged colour geometry (an experiment, not in the product; ``--no-merge`` skips):
   the static parts merged into one mesh per (texture, ``--cell`` m grid cell), in draw
   order (parts larger than two cells stay alone), rendered by a second MuJoCo
   renderer with culling; its RGB pass against the per-part renderer's (culled) on
   the same views: time and how many pixels differ.  Merged meshes are re-centred by
   MuJoCo, so their vertices reach the GL transform as other floats: edge coverage
   and interpolation change, and the RGB bits with them (the id pass would keep the
   per-part geoms).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from bench_renderer import STEPS, bench_renderer  # noqa: E402
from benchlib import Report, add_common_args, rotated  # noqa: E402

from swarmgen.config import DatasetConfig, rng_for  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.render import make_renderer  # noqa: E402
from swarmgen.render.mujoco_backend import draw_order, geom_records  # noqa: E402
from swarmgen.scene import build_scene  # noqa: E402


def _steps(r, T) -> dict[str, float]:
    """ms per step of one view (serial, each step waited for)."""
    r.stages = clock = []
    try:
        r.draw(T)
    finally:
        r.stages = None
    return {name: (t - clock[k][1]) * 1e3 for k, (name, t) in enumerate(clock[1:])}


def _drawn_triangles(r, tris_of_geom) -> int:
    ints = r._records[:r.drawn, :16].view(np.int32) if r._records is not None else None
    if ints is None:
        return int(tris_of_geom.sum())
    return int(tris_of_geom[ints[:, 3]].sum())


def _rate(r, poses) -> float:
    t = time.perf_counter()
    for T in poses:
        r.draw(T)
    return len(poses) / (time.perf_counter() - t)


def _subset_pass_ms(r, T, keep, rect, mj) -> tuple[float, float]:
    """(RGB, id) submit + raster ms of the geoms ``keep`` (scene indices) into ``rect``."""
    r.draw(T)  # pose, update; (culling off) all geoms in the records
    mj.mjv_updateScene(r.model, r.data, r._opt, None, r._cam, mj.mjtCatBit.mjCAT_ALL, r._scn)
    rec = geom_records(r._scn) if r._records is None else r._records
    r._records = rec
    rec[:len(keep)] = rec[keep]
    r._scn.ngeom = len(keep)
    full, r._rect = r._rect, rect
    out = []
    try:
        for name in ("rgb", "seg"):
            mj.mjr_finish()
            t = time.perf_counter()
            r._submit(name)
            mj.mjr_finish()
            out.append((time.perf_counter() - t) * 1e3)
    finally:
        r._rect = full
    return out[0], out[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=96, help="views per configuration (split into rounds)")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--fits", type=int, default=24, help="random geom subsets of the per-geom fit")
    ap.add_argument("--gl", default="auto")
    ap.add_argument("--no-merge", action="store_true", help="skip the merged-colour-geometry experiment")
    ap.add_argument("--cell", type=float, default=40.0, help="grid cell of the merge experiment, metres")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.views, args.fits = min(args.views, 48), min(args.fits, 16)
    rep = Report("render_profile", argv)

    base = DatasetConfig()
    scene = build_scene(base.scene, rng_for(base.scene_seed, "scene"))
    plan = plan_flight(base.trajectory, rng_for(base.seed, "flight"))
    poses = plan.world_from_camera.reshape(-1, 4, 4)
    pick = poses[np.linspace(0, len(poses) - 1, args.views).astype(int)]
    camera = base.trajectory.camera
    order = draw_order(scene)
    tris_of_geom = np.array([len(scene.parts[i].faces) for i in order])

    rend = {c: bench_renderer(scene, camera, "baked", args.gl, 0, culling=c) for c in (False, True)}
    probe = make_renderer("mujoco", scene, camera, "baked", args.gl, 0, culling=False)  # the subset fit's
    import mujoco as mj

    for r in (*rend.values(), probe):
        for T in pick[:3]:
            r.render(T)
    small = mj.MjrRect(0, 0, 8, 8)
    steps = {c: {s: [] for s in STEPS} for c in rend}
    small_raster = {c: [] for c in rend}
    drawn = {c: [] for c in rend}
    tris = {c: [] for c in rend}
    readback, decode, decode_into = [], [], []
    cam = probe.camera
    outs = (np.empty((cam.height, cam.width, 3), np.uint8), np.empty((cam.height, cam.width), np.float32),
            np.empty((cam.height, cam.width), np.uint8), np.empty((cam.height, cam.width), np.uint16))
    modes = [(c, o) for c in (False, True) for o in (False, True)]  # (culling, overlap)
    rates = {m: [] for m in modes}
    per = max(1, args.views // args.rounds)
    for k in range(args.rounds):
        chunk = pick[k * per:(k + 1) * per]
        for c in rotated(list(rend), k):
            r = rend[c]
            for T in chunk:
                for s, v in _steps(r, T).items():
                    steps[c][s].append(v)
                drawn[c].append(r.drawn)
                tris[c].append(_drawn_triangles(r, tris_of_geom))
                t = time.perf_counter()
                r._read("rgb")
                r._read("seg")
                readback.append((time.perf_counter() - t) * 1e3)
                t = time.perf_counter()
                r._decode()
                decode.append((time.perf_counter() - t) * 1e3)
                t = time.perf_counter()
                r._decode_into(*outs)
                decode_into.append((time.perf_counter() - t) * 1e3)
                # the same view's raster time into an 8 x 8 viewport: its pixel-free part
                full, r._rect = r._rect, small
                try:
                    st = _steps(r, T)
                finally:
                    r._rect = full
                small_raster[c].append(st["rgb_raster"] + st["seg_raster"])
        for m in rotated(modes, k):
            r = rend[m[0]]
            r.overlap = m[1]
            rates[m].append(_rate(r, chunk))
            r.overlap = True

    # fit: fixed + a * geoms + b * triangles per pass, 8 x 8 viewport
    rng = np.random.default_rng(0)
    n_geom = probe.model.ngeom
    small_geoms = np.flatnonzero(tris_of_geom <= 4)  # ground tiles: a draw call with ~no triangles
    large_geoms = np.flatnonzero(tris_of_geom >= 40)  # buildings, trees: many triangles per call
    X, Y = [], []
    for j in range(args.fits):
        pool = small_geoms if j % 2 == 0 else large_geoms
        size = max(1, int(len(pool) * (0.1 + 0.9 * (j // 2) / max(1, (args.fits - 1) // 2))))
        keep = np.sort(rng.choice(pool, size=min(size, len(pool)), replace=False))
        T = pick[j % len(pick)]
        ms = [_subset_pass_ms(probe, T, keep, small, mj) for _ in range(3)]
        X.append([1.0, len(keep), tris_of_geom[keep].sum() / 1000.0])
        Y.append(np.min(ms, axis=0))  # the least disturbed of 3 (a shared machine only adds time)
    coef, *_ = np.linalg.lstsq(np.array(X), np.array(Y), rcond=None)  # (3, 2): rows fixed, per geom, per 1k tri
    for r in (*rend.values(), probe):
        r.close()
    merge = None if args.no_merge else _merge_experiment(scene, camera, pick, args, order)

    med = {c: {s: statistics.median(v) for s, v in steps[c].items()} for c in rend}
    total = {c: sum(med[c].values()) for c in rend}
    rep.print(f"default scene: {len(scene.parts)} parts (geoms), {scene.n_triangles} triangles; "
              f"{camera.width}x{camera.height}; MuJoCo, baked shadows, msaa 0; {len(pick)} views of the "
              f"paper's flight (16 drones) in {args.rounds} interleaved rounds; medians, ms per view")
    rep.print()
    label = {"update": "mjv_updateScene", "cull": "frustum test + compaction",
             "rgb_submit": "RGB pass: draw calls (mjr_render)", "rgb_raster": "RGB pass: rasterise (mjr_finish)",
             "rgb_read": "RGB pass: read-back", "seg_submit": "id+depth pass: draw calls",
             "seg_raster": "id+depth pass: rasterise", "seg_read": "id+depth pass: read-back"}
    rows = []
    for s in STEPS:
        rows.append([label[s], rep.figure(f"off.{s}_ms", med[False][s], ".2f"),
                     rep.figure(f"on.{s}_ms", med[True][s], ".2f")])
    rows.append(["**sum (serial view)**", rep.figure("off.total_ms", total[False], ".2f"),
                 rep.figure("on.total_ms", total[True], ".2f")])
    rows.append(["geoms drawn per pass (mean)", rep.figure("off.geoms", float(np.mean(drawn[False])), ".0f"),
                 rep.figure("on.geoms", float(np.mean(drawn[True])), ".0f")])
    rows.append(["triangles drawn per pass (mean)", rep.figure("off.triangles", float(np.mean(tris[False])), ",.0f"),
                 rep.figure("on.triangles", float(np.mean(tris[True])), ",.0f")])
    pix = {c: med[c]["rgb_raster"] + med[c]["seg_raster"] - statistics.median(small_raster[c]) for c in rend}
    rows.append(["pixels: raster at 224x224 - at 8x8 (both passes)", rep.figure("off.pixels_ms", pix[False], ".2f"),
                 rep.figure("on.pixels_ms", pix[True], ".2f")])
    rep.table(["step", "culling off", "culling on"], rows)
    rep.print(f"read-back alone (both passes' buffers read again, a pure copy): "
              f"{rep.figure('readback_copy_ms', statistics.median(readback), '.2f')} ms; decoding (ids -> labels, "
              f"depth -> metres) into the caller's arrays, as render() and the render job do: "
              f"{rep.figure('decode_into_ms', statistics.median(decode_into), '.2f')} ms; the plain way into a "
              f"new View (decode_ids + make_view, the plain decode): {rep.figure('decode_ms', statistics.median(decode), '.2f')} ms")
    rep.print()
    rep.print("Renderer.draw as run (views/s, median of rounds):")
    mrow = []
    for c, o in modes:
        v = statistics.median(rates[c, o])
        key = f"draw.{'cull' if c else 'all'}_{'overlap' if o else 'serial'}"
        mrow.append(["on" if c else "off", "overlapped" if o else "in turn", rep.figure(key, v, ".1f"),
                     rep.figure(f"{key}_vs_today", v / statistics.median(rates[False, False]), ".2f"),
                     " / ".join(f"{x:.1f}" for x in rates[c, o])])
    rep.table(["culling", "passes", "views/s", "/ culling off, in turn (today)", "per round"], mrow)
    rep.print()
    rep.print(f"per-pass cost fit over {args.fits} random geom subsets (culling off, 8 x 8 viewport: "
              f"draw calls + rasterisation without pixels), ms = fixed + per geom x geoms + per 1k triangles x k-tris:")
    frows = []
    for j, name in enumerate(("RGB", "id+depth")):
        key = "rgb" if j == 0 else "seg"
        frows.append([name, rep.figure(f"fit.{key}_fixed_ms", coef[0, j], ".2f"),
                      rep.figure(f"fit.{key}_us_per_geom", coef[1, j] * 1e3, ".1f"),
                      rep.figure(f"fit.{key}_us_per_1k_triangles", coef[2, j] * 1e3, ".0f")])
    rep.table(["pass", "fixed ms", "us per geom", "us per 1000 triangles"], frows)
    g = coef[1, 0] + coef[1, 1]
    rep.print(f"draw calls of the whole scene ({n_geom} geoms, both passes): "
              f"{rep.figure('fit.all_geoms_ms', g * n_geom, '.1f')} ms; of the culled views' "
              f"{np.mean(drawn[True]):.0f}: {rep.figure('fit.culled_geoms_ms', g * np.mean(drawn[True]), '.1f')} ms")
    if merge is not None:
        rep.print()
        n_groups, drawn_m, t_part, t_merged, diff = merge
        rep.print(f"merge experiment: {len(scene.parts)} parts -> {rep.figure('merge.geoms', n_groups, ',')} colour geoms "
                  f"(texture x {args.cell:g} m cell); RGB pass (submit + raster + read, culled, median ms): per-part "
                  f"{rep.figure('merge.rgb_parts_ms', t_part, '.2f')}, merged {rep.figure('merge.rgb_merged_ms', t_merged, '.2f')} "
                  f"(x{rep.figure('merge.rgb_speedup', t_part / t_merged, '.2f')}; {drawn_m:.0f} geoms drawn); RGB pixels that "
                  f"differ: {rep.figure('merge.pixels_differ_pct', 100 * diff[0], '.3f')} % (by more than 8 levels: "
                  f"{rep.figure('merge.pixels_differ8_pct', 100 * diff[1], '.4f')} %, at most {rep.figure('merge.max_diff', diff[2], 'd')})"
                  " - not bit-identical, so not used")
    rep.save(args.json)
    return 0


def _merge_experiment(scene, camera, pick, args, order):
    """(colour geoms, geoms drawn, per-part RGB ms, merged RGB ms, (frac differing,
    frac > 8 levels, max level difference)) - see the module doc, part 4."""
    import dataclasses

    groups: dict = {}
    for i in order:
        p = scene.parts[i]
        lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
        if (hi - lo)[:2].max() > 2 * args.cell:
            key = (p.texture, "alone", int(i))
        else:
            c = (lo + hi) / 2
            key = (p.texture, int(np.floor(c[0] / args.cell)), int(np.floor(c[1] / args.cell)))
        groups.setdefault(key, []).append(i)
    merged = []
    for idx in groups.values():
        ps = [scene.parts[i] for i in idx]
        offs = np.cumsum([0] + [len(p.vertices) for p in ps[:-1]])
        merged.append(dataclasses.replace(ps[0], vertices=np.concatenate([p.vertices for p in ps]),
                                          faces=np.concatenate([p.faces + o for p, o in zip(ps, offs)]),
                                          uv=np.concatenate([p.uv for p in ps])))
    mscene = dataclasses.replace(scene, parts=tuple(merged), traffic=None)
    part_r = bench_renderer(scene, camera, "baked", args.gl, 0, culling=True)
    merged_r = bench_renderer(mscene, camera, "baked", args.gl, 0, culling=True)
    t = {0: [], 1: []}
    diffs, drawn = [], []
    for k, T in enumerate(pick):
        for j in ((0, 1) if k % 2 == 0 else (1, 0)):
            st = _steps((part_r, merged_r)[j], T)
            t[j].append(st["rgb_submit"] + st["rgb_raster"] + st["rgb_read"])
        drawn.append(merged_r.drawn)
        d = np.abs(part_r._rgb.astype(np.int16) - merged_r._rgb.astype(np.int16)).max(axis=-1)
        diffs.append(((d > 0).mean(), (d > 8).mean(), int(d.max())))
    part_r.close()
    merged_r.close()
    diffs = np.array(diffs)
    return (len(merged), float(np.mean(drawn)), statistics.median(t[0]), statistics.median(t[1]),
            (float(diffs[:, 0].mean()), float(diffs[:, 1].mean()), int(diffs[:, 2].max())))


if __name__ == "__main__":
    sys.exit(main())
