"""Physical flight (issue 17): simulation speed and tracking of the quadrotor mode.

    .venv/bin/python bench/flight.py [--drones 16 256] [--seconds 30] [--full]

For each drone count: the quadrotor flight of the default trajectory (time scale 3,
200 Hz) for ``--seconds`` of simulated time (``--full``: the whole default flight,
1400 frames over 90 s) in calm air and at 5 m/s mean wind with moderate Dryden
turbulence, interleaved in one run.  Printed per run: wall seconds, simulated seconds
per wall second, microseconds per physics step, RMS / max tracking error (m), peak
speed (m/s), peak tilt (deg), peak rotor thrust (N) and its limit; and, for the
default 16-drone flight, the kinematic plan's wall time in the same run.
"""

from __future__ import annotations

import argparse
import time
import numpy as np

from swarmgen.config import TrajectoryConfig
from swarmgen.config.trajectory import QuadrotorConfig, WindConfig
from swarmgen.flight import plan_flight
from swarmgen.flight.dynamics import _simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[16, 256])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--full", action="store_true")
    a = ap.parse_args()
    winds = {"calm": WindConfig(), "wind 5 m/s moderate": WindConfig(mean=(5.0, 0.0, 0.0), turbulence="moderate")}
    print("| drones | air | sim s | wall s | sim s / wall s | us / step | RMS err m | max err m | "
          "peak speed m/s | peak tilt deg | peak thrust N (limit) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in a.drones:
        for name, wind in winds.items():
            q = QuadrotorConfig(wind=wind)
            duration = 30.0 if a.full else a.seconds / q.time_scale
            frames = 1400 if a.full else max(2, round(1400 * duration / 30.0))
            cfg = TrajectoryConfig(drones=n, frames=frames, duration=duration, dynamics="quadrotor", quadrotor=q)
            f = _simulate(cfg, 0)
            e = np.linalg.norm(f.position - f.ref_position, axis=-1)
            tilt = np.rad2deg(np.arccos(np.clip(1 - 2 * (f.quaternion[..., 1] ** 2 + f.quaternion[..., 2] ** 2), -1, 1)))
            sim = f.times[-1]
            print(f"| {n} | {name} | {sim:.1f} | {f.wall_seconds:.2f} | {sim / f.wall_seconds:.1f} | "
                  f"{1e6 * f.wall_seconds / f.times.size:.0f} | {np.sqrt(np.mean(e ** 2)):.3f} | {e.max():.3f} | "
                  f"{np.linalg.norm(f.velocity, axis=-1).max():.1f} | {tilt.max():.1f} | "
                  f"{f.thrust.max():.2f} ({q.thrust_max:.0f}) |")
    t0 = time.perf_counter()
    plan_flight(TrajectoryConfig(), np.random.default_rng(0))
    print(f"kinematic plan of the default flight (16 drones, 1400 frames): {time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
