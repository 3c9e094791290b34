"""Render speed: raw rasteriser vs View records vs render job, for shadow and MSAA settings.

    .venv/bin/python bench/render.py [--views 240] [--frames 100] [--workers 2]
        [--configs baked:0 off:0 map:0 baked:4] [--conditions NAME ...] [--rounds 5] [--quick] [--json PATH]

Default scene (seed 0), default flight, 224 x 224, MuJoCo backend (the product's
default).  One MuJoCo renderer per ``shadows:msaa`` configuration, all live in one
process; ``--views`` poses spread evenly over the flight are split into ``--rounds``
chunks, and each round measures every configuration on the same chunk (order
rotated each round, so machine noise hits all alike; medians printed):

* ``raw``  ``Renderer.draw`` per view: camera pose, both GL passes (RGB; ids +
  depth) and their read-back, no decoding (``benchlib.draw_rate``; the same
  definition as ``bench/render_backends.py``);
* ``view`` ``Renderer.render``: raw + decoding into a View (ids -> labels, depth).

Conditions (``--conditions``, default every built-in one): one more renderer per
condition, on the same scene re-lit (``scene.lighting.relight``) with the first
configuration's shadows and MSAA, measured in the same rounds (the rotation covers
configurations and conditions together); its View rate includes the atmosphere.
``clear_noon`` is the default, so its renderer is a second copy of the first
configuration's: the two View rates differ by noise only.  The paired column renders
every pose with the default renderer and the condition's back to back (order
alternating) and takes the median of the time ratios, which a loaded machine
disturbs far less than rates taken seconds apart.

Moving traffic (unless ``--no-traffic``): one more renderer, on the default scene
with ``traffic: moving``, the first configuration's shadows and MSAA, measured in the
same rounds; every pose is drawn at its flight frame's time, so each view also poses
the moving vehicles (``traffic.deltas`` + geom poses).  The traffic simulation over the
flight is run before the timing (once per scene and process).

Optimisations: the configurations above render as the product does
(``render.culling`` on: per-view frustum culling with the scene updated once per
frame, both passes submitted before either is read back, decoding without
temporaries).  One more renderer of the first configuration with culling off (the
scene updated for every view), the passes drawn and read in turn and the plain
decode (``decode_ids`` + ``make_view``; ``bench/bench_renderer.py``'s switches) is
measured in the same rounds (row ``culling off``), so the speed-up is a ratio of
rates taken side by side; ``--no-baseline`` skips it.  Every array is the same
either way (tests/render/test_culling.py, test_decode_into.py).  The render job's
own savings (decoding into the shard's arrays, shard arrays reused) are in both of
its culling rows; ``bench/job_revisions.py`` compares whole jobs with an older
revision.

Then, for the first configuration, ``render_dataset`` of 16 drones x ``--frames``
frames into a temporary directory, shards written (blosc), ``--job-rounds`` times
each (order alternating), every job preceded by a raw measurement of the first
configuration (one round's chunk of views), so that raw/job compares rates taken
side by side:

* ``job, 1 worker``: in this process; its scene is already built (not timed), its
  renderer is created inside the timing;
* ``job, N workers``: N fresh (spawned) processes, each building its own scene and
  renderer inside the timing;

each with ``render.culling`` on and off (unless ``--no-baseline``).  The paper's
dataset (the default config: 16 drones x 1,400 frames = 22,400 views) is priced at
the N-worker job rates.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from bench_renderer import bench_renderer  # noqa: E402
from benchlib import Report, add_common_args, alternating, draw_rate, render_rate, rotated  # noqa: E402

from swarmgen.config import DatasetConfig, RenderConfig, rng_for  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.pipeline.render import render_dataset  # noqa: E402
from swarmgen.render import make_renderer  # noqa: E402
from swarmgen.scene import build_scene  # noqa: E402
from swarmgen.scene.lighting import relight  # noqa: E402


class _AtFrameTime:
    """A renderer that renders each pose at its flight frame's time (moving traffic);
    ``times`` maps a pose's bytes to seconds."""

    def __init__(self, renderer, times: dict):
        self.r, self.times = renderer, times

    def draw(self, T):
        self.r.draw(T, self.times[T.tobytes()])

    def render(self, T):
        return self.r.render(T, self.times[T.tobytes()])

    def close(self):
        self.r.close()


def _moving_traffic_renderer(base, plan, pick, camera, first, gl):
    """The default scene with ``traffic: moving`` (first configuration's shadows and
    MSAA), its simulation run over the whole flight before any timing (once per scene
    and process: not a per-view cost), warmed up like the others."""
    scene = build_scene(dataclasses.replace(base.scene, traffic="moving"), rng_for(base.scene_seed, "scene"))
    scene.traffic.states(plan.times)
    n = plan.world_from_camera.shape[1]
    flat = plan.world_from_camera.reshape(-1, 4, 4)
    times = {T.tobytes(): float(plan.times[i // n]) for i, T in enumerate(flat)}
    r = _AtFrameTime(make_renderer(RenderConfig().backend, scene, camera, first[0], gl, first[1]), times)
    for T in pick[:3]:
        r.render(T)
    return r


def _paired_cost(static, moving, poses, method: str = "render") -> float:
    """Median over ``poses`` of (moving View time / static View time), each pose
    rendered by both back to back (order alternating): robust to slow load changes.
    ``method="draw"`` times the raw ``draw`` instead of the View."""
    ratios = []
    for k, T in enumerate(poses):
        dt = {}
        for name, r in ((("s", static), ("m", moving)) if k % 2 == 0 else (("m", moving), ("s", static))):
            t = time.perf_counter()
            getattr(r, method)(T)
            dt[name] = time.perf_counter() - t
        ratios.append(dt["m"] / dt["s"])
    return statistics.median(ratios)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=240, help="views per configuration (split into rounds)")
    ap.add_argument("--frames", type=int, default=100, help="frames of the job benchmark (16 drones)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--configs", nargs="+", default=["baked:0", "off:0", "map:0", "baked:4"],
                    help="shadows:msaa pairs; the first is the one the jobs use")
    ap.add_argument("--conditions", nargs="*", default=None,
                    help="conditions measured beside the configurations (default: every built-in one)")
    ap.add_argument("--gl", default="auto")
    ap.add_argument("--no-traffic", action="store_true", help="skip the moving-traffic row")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the rows with the optimisations off (culling off, passes in turn, plain decode)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--job-rounds", type=int, default=2, help="runs of each render job (median)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.views, args.frames = min(args.views, 150), min(args.frames, 30)
    rep = Report("render", argv)
    configs = []
    for c in args.configs:
        shadows, _, msaa = c.partition(":")
        configs.append((shadows, int(msaa or 0)))

    base = DatasetConfig()
    default = RenderConfig()
    t = time.perf_counter()
    scene = build_scene(base.scene, rng_for(base.scene_seed, "scene"))
    t_scene = time.perf_counter() - t
    plan = plan_flight(base.trajectory, rng_for(base.seed, "flight"))
    poses = plan.world_from_camera.reshape(-1, 4, 4)
    pick = poses[np.linspace(0, len(poses) - 1, args.views).astype(int)]
    camera = base.trajectory.camera

    table = base.scene.condition_table()
    conditions = list(table) if args.conditions is None else args.conditions
    renderers = {}
    for shadows, msaa in configs:
        r = make_renderer(default.backend, scene, camera, shadows, args.gl, msaa)
        for T in pick[:3]:  # warm-up: shaders, textures, shadow map
            r.render(T)
        renderers[shadows, msaa] = r
    first = configs[0]
    for name in conditions:
        r = make_renderer(default.backend, relight(scene, table[name]), camera, first[0], args.gl, first[1])
        for T in pick[:3]:
            r.render(T)
        renderers["condition", name] = r
    keys = configs + [("condition", n) for n in conditions]
    if not args.no_baseline:  # the first configuration with the optimisations off
        r = bench_renderer(scene, camera, first[0], args.gl, first[1], culling=False)
        r.overlap = False  # the passes drawn and read in turn
        r.fast_decode = False  # decode_ids + make_view into a new View
        for T in pick[:3]:
            r.render(T)
        renderers["baseline", "off"] = r
        keys.append(("baseline", "off"))
    if not args.no_traffic:  # moving traffic beside the static default, same rounds
        renderers["traffic", "moving"] = _moving_traffic_renderer(base, plan, pick, camera, first, args.gl)
        keys.append(("traffic", "moving"))
    rates = {(c, kind): [] for c in keys for kind in ("raw", "view")}
    per = max(1, args.views // args.rounds)
    for k in range(args.rounds):
        chunk = pick[k * per:(k + 1) * per]
        for c in rotated(keys, k):
            rates[c, "raw"].append(draw_rate(renderers[c], chunk))
            rates[c, "view"].append(render_rate(renderers[c], chunk))
    med = {key: statistics.median(v) for key, v in rates.items()}
    if not args.no_traffic:
        paired = _paired_cost(renderers[first], renderers["traffic", "moving"], pick)
    # each condition against the default renderer, pose by pose (robust to a loaded machine)
    paired_condition = {n: _paired_cost(renderers[first], renderers["condition", n], pick) for n in conditions}
    if not args.no_baseline:  # optimisations off vs on, pose by pose: baseline time / default time
        paired_speedup = {m: _paired_cost(renderers[first], renderers["baseline", "off"], pick, m)
                          for m in ("draw", "render")}

    cfg = dataclasses.replace(
        base, trajectory=dataclasses.replace(base.trajectory, frames=args.frames),
        render=dataclasses.replace(default, shadows=first[0], msaa=first[1], gl=args.gl,
                                   frames_per_shard=max(1, args.frames // 4)))
    workers = sorted({1, args.workers})  # --workers 1: the in-process job alone
    cullings = [True] if args.no_baseline else [True, False]
    jobs = {(w, c): [] for w in workers for c in cullings}
    job_raw = []
    for k in range(args.job_rounds):
        for w in alternating(workers, k):
            for c in alternating(cullings, k):
                job_raw.append(draw_rate(renderers[first], pick[:per]))
                jcfg = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, culling=c))
                with tempfile.TemporaryDirectory(prefix="swarmgen-bench-render-") as tmp:
                    jobs[w, c].append(render_dataset(jcfg, tmp, workers=w, progress=False))
    for r in renderers.values():
        r.close()

    rep.print(f"scene: {len(scene.parts)} parts, {scene.n_triangles} triangles (built in {t_scene:.1f} s); "
              f"{camera.width}x{camera.height}; backend {default.backend}; gl={os.environ.get('SWARMGEN_GL')}; "
              f"{len(pick)} views per configuration in {args.rounds} interleaved rounds (median)")
    rows = []
    for c in configs:
        key = f"{c[0]}_msaa{c[1]}"
        raw = rep.figure(f"{key}.raw", med[c, "raw"], ".1f")
        view = rep.figure(f"{key}.view", med[c, "view"], ".1f")
        ratio = rep.figure(f"{key}.raw_per_view", med[c, "raw"] / med[c, "view"], ".2f")
        rel = rep.figure(f"{key}.raw_vs_first", med[c, "raw"] / med[first, "raw"], ".2f")
        rounds = " / ".join(f"{x:.1f}" for x in rates[c, "raw"])
        rows.append([c[0], c[1], raw, view, ratio, rel, rounds])
    rep.print()
    rep.table(["shadows", "msaa", "raw views/s", "View views/s", "raw/view",
               f"raw rate / {first[0]}, msaa {first[1]}", "raw per round"], rows)
    if not args.no_baseline:
        b = ("baseline", "off")
        rep.print()
        rep.print(f"optimisations on ({first[0]}, msaa {first[1]}: culling + overlapped passes) vs off "
                  f"(culling off: the scene updated every view; passes in turn; plain decode), same rounds:")
        rep.table(["renderer", "raw views/s", "View views/s", "raw speed-up", "View speed-up", "raw per round"],
                  [["optimisations on (default)", f"{med[first, 'raw']:.1f}", f"{med[first, 'view']:.1f}", "1.00", "1.00",
                    " / ".join(f"{x:.1f}" for x in rates[first, "raw"])],
                   ["optimisations off", rep.figure("baseline.raw", med[b, "raw"], ".1f"),
                    rep.figure("baseline.view", med[b, "view"], ".1f"),
                    rep.figure("speedup.raw", med[first, "raw"] / med[b, "raw"], ".2f"),
                    rep.figure("speedup.view", med[first, "view"] / med[b, "view"], ".2f"),
                    " / ".join(f"{x:.1f}" for x in rates[b, "raw"])]])
        rep.print(f"paired per view (each pose drawn by both, order alternating, median of the {len(pick)} time "
                  f"ratios off / on): raw speed-up {rep.figure('speedup.paired_raw', paired_speedup['draw'], '.2f')}, "
                  f"View speed-up {rep.figure('speedup.paired_view', paired_speedup['render'], '.2f')}")
    raw0 = statistics.median(job_raw)
    rep.print()
    rep.print(f"render jobs, {args.job_rounds} runs each (median); raw rate of {first[0]}, msaa {first[1]} "
              f"measured before each job: {rep.figure('job.raw', raw0, '.1f')} views/s (median)")
    jrows = []
    for c in cullings:
        for w in workers:
            rate_ = statistics.median(s.views_per_second for s in jobs[w, c])
            sfx = "" if c else "_noculling"
            rate = rep.figure(f"job{w}{sfx}.rate", rate_, ".1f")
            ratio = rep.figure(f"job{w}{sfx}.raw_per_job", raw0 / rate_, ".2f")
            what = ("1 worker, in this process (scene prebuilt)" if w == 1
                    else f"{w} workers, spawned (each builds its scene)")
            jrows.append([what, "on" if c else "off", rep.figure(f"job{w}{sfx}.views", jobs[w, c][0].views, ","),
                          rep.figure(f"job{w}{sfx}.seconds", statistics.median(s.seconds for s in jobs[w, c]), ".1f"),
                          rate, ratio, " / ".join(f"{s.views_per_second:.1f}" for s in jobs[w, c])])
    rep.table([f"render_dataset, {first[0]}, msaa {first[1]}", "culling", "views", "seconds", "views/s",
               "raw/job", "views/s per run"], jrows)
    paper = int(np.prod(plan.world_from_camera.shape[:2]))
    wN = args.workers
    on_rate = statistics.median(s.views_per_second for s in jobs[wN, True])
    line = (f"paper's dataset ({rep.figure('paper.views', paper, ',')} views) at the {wN}-worker job rate: "
            f"{rep.figure('paper.seconds', paper / on_rate, '.0f')} s")
    if not args.no_baseline:
        def speedup(w):
            return (statistics.median(s.views_per_second for s in jobs[w, True])
                    / statistics.median(s.views_per_second for s in jobs[w, False]))

        off_rate = statistics.median(s.views_per_second for s in jobs[wN, False])
        line += f" (culling off: {rep.figure('paper_noculling.seconds', paper / off_rate, '.0f')} s); job speed-up"
        line += "".join(f" {w} worker{'s' if w > 1 else ''}: {rep.figure(f'job{w}.speedup', speedup(w), '.2f')}x"
                        for w in dict.fromkeys(workers))
    rep.print(line)
    if conditions:
        rep.print()
        noon = ("condition", "clear_noon") if "clear_noon" in conditions else first
        crows = []
        for n in conditions:
            c = ("condition", n)
            cond = table[n]
            crows.append([n, "inf" if cond.visibility == "inf" else f"{cond.visibility:g}",
                          rep.figure(f"condition.{n}.raw", med[c, "raw"], ".1f"),
                          rep.figure(f"condition.{n}.view", med[c, "view"], ".1f"),
                          rep.figure(f"condition.{n}.cost_vs_clear_noon", med[noon, "view"] / med[c, "view"], ".3f"),
                          rep.figure(f"condition.{n}.cost_vs_first", med[first, "view"] / med[c, "view"], ".3f"),
                          rep.figure(f"condition.{n}.paired_cost_vs_first", paired_condition[n], ".3f"),
                          " / ".join(f"{x:.1f}" for x in rates[c, "view"])])
        rep.table(["condition", "visibility m", "raw views/s", "View views/s", "View cost / clear_noon's",
                   f"View cost / {first[0]}, msaa {first[1]}'s",
                   f"paired per view: cost / {first[0]}, msaa {first[1]}'s (median of {len(pick)})",
                   "View per round"], crows)
    if not args.no_traffic:
        rep.print()
        c = ("traffic", "moving")
        rep.table(["scene", "raw views/s", "View views/s", f"View cost / {first[0]}, msaa {first[1]}'s (static)",
                   "View per round"],
                  [["static default (traffic: parked)", f"{med[first, 'raw']:.1f}", f"{med[first, 'view']:.1f}", "1.000",
                    " / ".join(f"{x:.1f}" for x in rates[first, "view"])],
                   ["traffic: moving", rep.figure("traffic.moving.raw", med[c, "raw"], ".1f"),
                    rep.figure("traffic.moving.view", med[c, "view"], ".1f"),
                    rep.figure("traffic.moving.cost_vs_static", med[first, "view"] / med[c, "view"], ".3f"),
                    " / ".join(f"{x:.1f}" for x in rates[c, "view"])]])
        rep.print(f"paired per view (each pose rendered by both, order alternating, median of the "
                  f"{len(pick)} time ratios): moving / static View cost = "
                  f"{rep.figure('traffic.moving.paired_cost_vs_static', paired, '.3f')}")
    rep.figure("views", len(pick))
    rep.figure("scene_seconds", t_scene, ".1f")
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
