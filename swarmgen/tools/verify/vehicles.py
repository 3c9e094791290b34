"""The checks of a shard's vehicle table (group ``vehicles``; its dtypes and shapes are
the spec check's): present in every shard or in none (a dataset rendered before the
table existed has none), the same vehicles in every shard, instance and class ids of
class ``vehicle``, kinds in the group's list, no moving vehicle unless
``scene.traffic.mode`` is ``moving``, parked vehicles at one pose with zero velocity,
finite values and headings in [-pi, pi).  ``ctx.state`` carries the first shard's
table to the next shards."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np

from ...store.shard import VEHICLE_SCHEMA
from .context import ShardContext, plain

VEHICLE_STATIC = ("instance_id", "class_id", "kind", "moving", "size")  # the same in every shard


def traffic_mode(config: dict) -> str:
    """The dataset config's scene.traffic.mode (``parked`` for configs older than traffic)."""
    t = config.get("scene", {}).get("traffic", "parked")
    return t if isinstance(t, str) else t.get("mode", "parked")


def table(ctx: ShardContext) -> dict[str, np.ndarray]:
    """The shard's vehicle table, read once."""
    return {name: ctx.array(f"vehicles/{name}") for name in VEHICLE_SCHEMA}


def check_presence(ctx: ShardContext) -> Iterator[str]:
    """A vehicle table (an HDF5 group) in every shard of the dataset, or in none."""
    has = "vehicles" in ctx.f
    if "has" not in ctx.state:
        ctx.state["has"] = (ctx.index, has)
    elif ctx.state["has"][1] != has:
        j, other = ctx.state["has"]
        yield (f"{'has' if has else 'has no'} vehicle table (group 'vehicles') but shard {j} "
               f"{'has one' if other else 'has none'}: the shards come from different renders")
        return
    if has and not hasattr(ctx.f["vehicles"], "keys"):
        yield "'vehicles' is not an HDF5 group"


def has_table(ctx: ShardContext) -> bool:
    return "vehicles" in ctx.f


def check_finite(ctx: ShardContext) -> Iterator[str]:
    """No NaN or infinite size, position, heading or velocity."""
    if not has_table(ctx):
        return
    v = table(ctx)
    for name in ("size", "position", "heading", "velocity"):
        nf = ~np.isfinite(v[name])
        if nf.any():
            yield f"{int(nf.sum())} NaN/infinite value(s) in 'vehicles/{name}'"


def check_heading(ctx: ShardContext) -> Iterator[str]:
    """Headings in [-pi, pi)."""
    if not has_table(ctx):
        return
    h = table(ctx)["heading"]
    out = np.isfinite(h) & ((h < -np.pi) | (h >= np.pi))
    if out.any():
        fr, k = np.argwhere(out)[0]
        yield (f"{int(out.sum())} vehicle heading(s) outside [-pi, pi) (first: vehicle {k} at frame "
               f"{ctx.frame_start + fr}, {h[fr, k]:.6f} rad)")


def check_count(ctx: ShardContext) -> Iterator[str]:
    """As many vehicles as the first shard's table."""
    if not has_table(ctx):
        return
    v = table(ctx)
    if "ref" not in ctx.state:
        ctx.state["ref"] = (ctx.index, {n: v[n] for n in VEHICLE_STATIC}, v["position"][:1], v["heading"][:1])
    j, static, _, _ = ctx.state["ref"]
    V, ref = v["instance_id"].shape[0], static["instance_id"].shape[0]
    if V != ref:
        yield f"vehicle table has V = {V} vehicles, shard {j} has {ref}: every shard holds the same vehicles"


def check_same(ctx: ShardContext) -> Iterator[str]:
    """The same vehicles (instance_id, class_id, kind, moving, size) as the first shard's table."""
    if not has_table(ctx):
        return
    v = table(ctx)
    j, static, _, _ = ctx.state["ref"]
    differ = [n for n in VEHICLE_STATIC if not np.array_equal(v[n], static[n], equal_nan=True)]
    if differ:
        yield (f"vehicles/{', vehicles/'.join(differ)} differ(s) from shard {j}'s: every shard holds the same "
               "vehicles")


def check_classes(ctx: ShardContext) -> Iterator[str]:
    """Every vehicle's instance id is of class ``vehicle`` in instance_classes, and so is its class_id."""
    if not has_table(ctx):
        return
    v = table(ctx)
    try:
        instances = np.asarray(json.loads(ctx.attrs["instance_classes"]), np.int64)
        vid = [c["id"] for c in json.loads(ctx.attrs["classes"]) if c["name"] == "vehicle"]
    except (KeyError, TypeError, ValueError):
        yield "no readable instance_classes / classes attributes to check the vehicle table against"
        return
    if not vid:
        yield "the class table has no class 'vehicle' but the shard has a vehicle table"
        return
    iid = v["instance_id"].astype(np.int64)
    cls = np.where(iid < len(instances), instances[np.minimum(iid, len(instances) - 1)], -1)
    wrong = cls != vid[0]
    if wrong.any():
        k = int(np.argmax(wrong))
        got = "beyond the instance table" if cls[k] < 0 else f"of class {cls[k]}"
        yield (f"{int(wrong.sum())} vehicle(s) whose instance id is not of class 'vehicle' (id {vid[0]}) in "
               f"instance_classes (first: vehicle {k}, instance id {iid[k]} {got})")
    wrong = v["class_id"] != vid[0]
    if wrong.any():
        k = int(np.argmax(wrong))
        yield (f"{int(wrong.sum())} vehicle(s) with class_id != {vid[0]} ('vehicle') (first: vehicle {k}, "
               f"class_id {v['class_id'][k]})")


def check_kind(ctx: ShardContext) -> Iterator[str]:
    """Every kind indexes the group attribute ``kinds``."""
    if not has_table(ctx):
        return
    kinds = ctx.f["vehicles"].attrs.get("kinds")
    if kinds is not None:
        n_kinds = len(json.loads(plain(kinds)))
        wrong = table(ctx)["kind"] >= n_kinds
        if wrong.any():
            yield f"{int(wrong.sum())} vehicle(s) with kind beyond the group's {n_kinds} kinds"


def check_moving(ctx: ShardContext) -> Iterator[str]:
    """moving is 0 or 1, and 1 only where the dataset's scene.traffic.mode is ``moving``."""
    if not has_table(ctx):
        return
    moving = table(ctx)["moving"]
    mode = traffic_mode(ctx.m.config)
    if mode != "moving" and (moving != 0).any():
        yield (f"{int((moving != 0).sum())} vehicle(s) with moving = 1 but the dataset's scene.traffic.mode is "
               f"{mode!r} (nothing drives)")
    elif (moving > 1).any():
        yield "vehicles/moving holds values other than 0 and 1"


def check_parked(ctx: ShardContext) -> Iterator[str]:
    """Parked vehicles (moving = 0) keep the first shard's first pose and have zero velocity."""
    if not has_table(ctx):
        return
    v = table(ctx)
    j, _, pos0, head0 = ctx.state["ref"]
    parked = v["moving"] == 0
    still = np.all(v["position"][:, parked] == pos0[:, parked], axis=-1) & (v["heading"][:, parked] == head0[:, parked])
    if not still.all():
        fr, k = np.argwhere(~still)[0]
        n = int((~still).any(axis=0).sum())
        yield (f"{n} parked vehicle(s) (moving = 0) change position or heading (first: vehicle "
               f"{np.flatnonzero(parked)[k]} at frame {ctx.frame_start + fr}, against the first frame of shard {j})")
    fast = np.any(v["velocity"][:, parked] != 0, axis=-1)
    if fast.any():
        fr, k = np.argwhere(fast)[0]
        yield (f"{int(fast.any(axis=0).sum())} parked vehicle(s) (moving = 0) with non-zero velocity (first: "
               f"vehicle {np.flatnonzero(parked)[k]} at frame {ctx.frame_start + fr})")
