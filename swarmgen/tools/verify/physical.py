"""The checks of a physical flight's records (``trajectory.dynamics: quadrotor``; their
dtypes and shapes are the spec check's): finite values, rigid body poses (orthonormal
rotation with det +1 to 1e-9, last row 0 0 0 1) whose origin is the camera position,
IMU / GNSS time stamps strictly increasing at their configured rates and covering
exactly the shard's time span ([first frame's time, next frame's time), the last shard
to the flight's end).  A kinematic dataset's shards hold none of these."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ...config import TrajectoryConfig, from_dict
from ...store import BODY_SCHEMA, SENSOR_SCHEMA, pose_problems
from .contents import is_physical
from .context import ShardContext

RIGID_TOL = 1e-9
RECORDS = tuple(BODY_SCHEMA) + tuple(f"sensors/{k}" for k in SENSOR_SCHEMA)


def check_records(ctx: ShardContext) -> Iterator[str]:
    """A kinematic flight's shard holds no body poses, wind or sensor streams; a physical
    flight's has a readable trajectory config."""
    held = [k for k in BODY_SCHEMA if k in ctx.f] + (["sensors"] if "sensors" in ctx.f else [])
    if not is_physical(ctx.m.config):
        if held:
            yield (f"holds {', '.join(held)} but the dataset's trajectory.dynamics is kinematic (only physical "
                   "flights record them)")
        return
    try:
        ctx.cache["trajectory"] = from_dict(TrajectoryConfig, ctx.m.config["trajectory"],
                                            "manifest.json config.trajectory")
    except Exception as e:  # a manifest this swarmgen cannot read as a config: say so once
        yield f"the manifest's trajectory config is unreadable ({e})"


def check_finite(ctx: ShardContext) -> Iterator[str]:
    """No NaN or infinite value in the body poses, wind and sensor streams."""
    if not is_physical(ctx.m.config):
        return
    for name in RECORDS:
        bad = ~np.isfinite(ctx.array(name))
        if bad.any():
            yield f"{int(bad.sum())} NaN/infinite value(s) in {name!r}"


def check_body_rigid(ctx: ShardContext) -> Iterator[str]:
    """world_from_body is rigid and its origin is the camera position (the centre of mass)."""
    if not is_physical(ctx.m.config):
        return
    T = ctx.array("world_from_body")
    for what, mask in pose_problems(T, RIGID_TOL)[1:]:
        if mask.any():
            yield f"world_from_body {what}: {int(mask.sum())} pose(s) (first at {ctx.at(mask)})"
    if np.abs(T[..., :3, 3] - ctx.array("position")).max(initial=0) > RIGID_TOL:
        yield "world_from_body's origin differs from the camera position (the camera sits at the centre of mass)"


def check_clocks(ctx: ShardContext) -> Iterator[str]:
    """IMU and GNSS time stamps: strictly increasing, at the configured rates, covering the shard's span."""
    if not is_physical(ctx.m.config):
        return
    cfg, rec, t = ctx.cache["trajectory"], ctx.rec, ctx.array("time")
    period = cfg.quadrotor.time_scale * cfg.duration / cfg.frames      # the physical flight's frame period, s
    q = cfg.quadrotor
    last = rec["frame_stop"] >= cfg.frames
    lo = t[0] if t.size else 0.0
    hi = t[-1] + 2.0 / q.rate if last else rec["frame_stop"] * period   # last shard: the flight's end
    for clock, step in (("imu_time", q.sensors.imu_every / q.rate), ("gnss_time", 1.0 / q.sensors.gnss_rate)):
        ts = ctx.array("sensors/" + clock)
        tol = 1e-9 * max(1.0, hi)
        if ts.size and np.any(np.diff(ts) <= 0):
            yield f"sensors/{clock} is not strictly increasing"
        elif ts.size > 1 and np.abs(np.diff(ts) - step).max() > 1e-6:
            yield f"sensors/{clock} is not sampled every {step:g} s (the configured rate)"
        elif ts.size and (ts[0] < lo - tol or ts[-1] > hi + tol or (not last and ts[-1] >= hi - tol)):
            yield (f"sensors/{clock} spans [{ts[0]:.6f}, {ts[-1]:.6f}] s, outside the shard's "
                   f"[{lo:.6f}, {hi:.6f}{']' if last else ')'} s")
        elif not ts.size and hi - lo >= step:
            yield f"sensors/{clock} is empty but the shard spans {hi - lo:.3f} s"
        elif ts.size and (ts[0] - lo >= step + tol or (not last and hi - ts[-1] > step + tol)):
            yield (f"sensors/{clock} [{ts[0]:.6f}, {ts[-1]:.6f}] s does not cover the shard's "
                   f"[{lo:.6f}, {hi:.6f}) s (a gap of more than one sample at an end)")
