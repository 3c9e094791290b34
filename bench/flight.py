"""Physical flight: simulation speed and tracking of the quadrotor mode, and
its cost against the render of the same flight.

    .venv/bin/python bench/flight.py [--drones 16 256] [--seconds 30] [--render-frames 5]
        [--full] [--quick] [--json PATH]

For each drone count: the quadrotor flight of the default trajectory (time scale 3,
200 Hz) for ``--seconds`` of simulated time (``--full``: the whole default flight,
1400 frames over 90 s) in calm air and at 5 m/s mean wind with moderate Dryden
turbulence, interleaved in one run; for the first drone count also the swarm modes
``independent`` and ``leader_follower`` (calm) and the wind with discrete gusts.
Printed per run: wall seconds, simulated seconds per wall second, microseconds per
physics step, RMS / max tracking error (m), peak speed (m/s), peak tilt (deg), peak
rotor thrust (N) and its limit.

Then the issue's goal, "the whole 1400-frame flight of 16 drones simulates in < 2 %
of its render time": ``--render-frames`` frames of the default dataset (16 drones,
224 x 224, default scene and backend) are rendered with
``swarmgen.pipeline.shard_task.frame_views`` with a job's renderer (16 View records each, after one warm-up
frame that builds the scene and the renderer), in the same run; the flight's render
time is 1400 x the median frame time, its simulation time the wall time of the
whole 16-drone calm flight (90 simulated s; simulated for this when the runs above
are shorter).  ``--quick``: 5 simulated seconds per run, 3 rendered frames (what
``make bench`` runs).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, load_average  # noqa: E402

from swarmgen.config import DatasetConfig, SwarmConfig, TrajectoryConfig  # noqa: E402
from swarmgen.config.trajectory import QuadrotorConfig, WindConfig  # noqa: E402
from swarmgen.flight import plan_flight  # noqa: E402
from swarmgen.flight.dynamics import _simulate  # noqa: E402

WINDS = {"calm": WindConfig(),
         "wind": WindConfig(mean=(5.0, 0.0, 0.0), turbulence="moderate"),
         "gusts": WindConfig(mean=(-5.0, 0.0, 0.0), turbulence="moderate", gusts=3)}
AIR = {"calm": "calm", "wind": "5 m/s, moderate", "gusts": "-5 m/s, moderate, 3 gusts"}


def _cfg(n: int, wind: WindConfig, seconds: float | None, mode: str = "grid") -> TrajectoryConfig:
    q = QuadrotorConfig(wind=wind)
    duration = 30.0 if seconds is None else seconds / q.time_scale
    frames = 1400 if seconds is None else max(2, round(1400 * duration / 30.0))
    return TrajectoryConfig(drones=n, frames=frames, duration=duration, dynamics="quadrotor", quadrotor=q,
                            swarm=SwarmConfig(mode=mode))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[16, 256])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    ap.add_argument("--render-frames", type=int, default=5, help="frames rendered to time the render")
    ap.add_argument("--full", action="store_true", help="simulate the whole 1400-frame flights")
    ap.add_argument("--gl", default="auto")
    add_common_args(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.seconds, a.render_frames = min(a.seconds, 5.0), min(a.render_frames, 3)
    seconds = None if a.full else a.seconds
    from swarmgen.render.gl import configure

    configure(a.gl)                    # before MuJoCo is imported (the render at the end needs GL)
    rep = Report("flight", argv)
    rep.print(f"quadrotor flights of the default trajectory (time scale 3, 200 Hz), "
              f"{'whole flights' if a.full else f'{a.seconds:g} simulated s each'}; load average {load_average()}")
    runs = []
    for i, n in enumerate(a.drones):
        runs += [(n, w, "grid") for w in ("calm", "wind")]
        if i == 0:
            runs += [(n, "gusts", "grid"), (n, "calm", "independent"), (n, "calm", "leader_follower")]
    rows, rate16 = [], None
    for n, w, mode in runs:
        q = QuadrotorConfig(wind=WINDS[w])
        f = _simulate(_cfg(n, WINDS[w], seconds, mode), 0)
        e = np.linalg.norm(f.position - f.ref_position, axis=-1)
        tilt = np.rad2deg(np.arccos(np.clip(1 - 2 * (f.quaternion[..., 1] ** 2 + f.quaternion[..., 2] ** 2), -1, 1)))
        sim = float(f.times[-1])
        key = f"n{n}.{w}" + ("" if mode == "grid" else f".{mode}")
        rate = sim / f.wall_seconds
        if n == 16 and w == "calm" and mode == "grid":
            rate16, wall16 = rate, f.wall_seconds
        rows.append([n, mode, AIR[w], f"{sim:.1f}", f"{f.wall_seconds:.2f}", rep.figure(f"{key}.sim_per_wall", rate, ".1f"),
                     f"{1e6 * f.wall_seconds / f.times.size:.0f}", rep.figure(f"{key}.rms_err", float(np.sqrt(np.mean(e ** 2))), ".3f"),
                     f"{e.max():.3f}", f"{np.linalg.norm(f.velocity, axis=-1).max():.1f}", f"{tilt.max():.1f}",
                     f"{f.thrust.max():.2f} ({q.thrust_max:.0f})"])
    rep.table(["drones", "swarm", "air", "sim s", "wall s", "sim s / wall s", "us / step", "RMS err m", "max err m",
               "peak speed m/s", "peak tilt deg", "peak thrust N (limit)"], rows)
    t0 = time.perf_counter()
    plan_flight(TrajectoryConfig(), np.random.default_rng(0))
    rep.print(f"kinematic plan of the default flight (16 drones, 1400 frames): {time.perf_counter() - t0:.3f} s")

    if rate16 is not None and a.render_frames > 0:
        from swarmgen.pipeline.resources import ShardResources
        from swarmgen.pipeline.shard_task import frame_views

        cfg = DatasetConfig()
        res = ShardResources()  # the scene and renderer a render job's process keeps

        def render_frame(cfg, g):
            return frame_views(cfg, res.renderer(cfg), g, res.ground(cfg))

        t0 = time.perf_counter()
        render_frame(cfg, 0)                                   # builds the scene and the renderer
        setup = time.perf_counter() - t0
        per = []
        for g in np.linspace(100, cfg.trajectory.frames - 1, a.render_frames).astype(int):
            t0 = time.perf_counter()
            render_frame(cfg, int(g))
            per.append(time.perf_counter() - t0)
        frame_s = statistics.median(per)
        render_total = frame_s * cfg.trajectory.frames
        sim_total = wall16 if a.full else _simulate(_cfg(16, WINDS["calm"], None), 0).wall_seconds
        rep.print(f"render of a 16-drone frame (default dataset, {cfg.render.backend}, median of {len(per)}; "
                  f"scene + renderer set-up {setup:.1f} s apart): {rep.figure('render_frame_s', frame_s, '.2f')} s")
        rep.print(f"whole 1400-frame 16-drone flight: simulation {rep.figure('sim16_total_s', sim_total, '.1f')} s "
                  f"(measured), render {rep.figure('render16_total_s', render_total, '.0f')} s"
                  f" (1400 x the frame): simulation / render = {rep.figure('sim_vs_render_pct', 100 * sim_total / render_total, '.2f')} %"
                  " (goal < 2 %)")
    rep.save(a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
