"""Checkpoints: everything needed to resume a run exactly, written atomically.

A checkpoint is a ``torch.save`` dict:

    config      TrainConfig as a plain dict (rebuilt with from_dict on load)
    epoch       number of finished epochs
    step        optimiser steps taken
    model       state dict of the unwrapped model
    optimizer   Adam state;  scaler: GradScaler state or None
    rng         one {"torch": CPU generator state, "cuda": [device states]} per process
    best        {"metric": name, "value": float, "epoch": int} or None
    history     one dict per finished epoch (losses, validation metrics, timings)
    classes     the dataset's class table; data: the dataset directories and their config hashes
    depth_scale metres: the model's depth output scale (part of the model)

Everything else the run draws is a pure function of (seed, epoch): the shuffling
order and the training corruptions (swarmgen.data.TrainPolicy).

Resuming (:func:`check_resume`) accepts a config that differs from the saved one only in
what neither the weights' shapes nor the run's data and schedule depend on
(:data:`RESUMABLE`): more epochs, another device, mixed precision on or off, the loader's
worker count, the timing switch.  Another device or precision continues the same run
but is not bit-identical to an uninterrupted one (other kernels, another dropout stream
on the GPU).  Anything else (the model, the data and its split, the optimiser, the
losses, the seed, the caps per epoch) would make a different run under the old name,
so it is refused, naming the keys.
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..config import ConfigError, TrainConfig, from_dict, to_dict
from ..store.atomic import atomic_write

# TrainConfig keys (dotted) a resumed run may change; see the module docstring
RESUMABLE = frozenset({"epochs", "device", "amp", "data.workers", "timing"})


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save(path: Path, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (a crash leaves the previous file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp:
        torch.save(state, tmp)


def load(path: Path) -> tuple[dict, TrainConfig]:
    """(checkpoint dict, its TrainConfig); one-line errors for missing or foreign files."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such checkpoint; pass a .pt file written by `swarmgen train`")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)  # plain data + tensors only
    except Exception as e:  # torch raises many types for a damaged file
        raise ConfigError(f"{path}: not a readable checkpoint ({type(e).__name__}); pass a file written by "
                          "`swarmgen train`") from None
    if not isinstance(state, dict) or not {"config", "model", "epoch"} <= set(state):
        raise ConfigError(f"{path}: not a swarmgen checkpoint (no config/model/epoch); pass a file written by "
                          "`swarmgen train`")
    config = state["config"]
    if isinstance(config, dict) and isinstance(config.get("data"), dict) and "pose_scale" not in config["data"]:
        # written before edge features were scaled: its model was trained on metres
        config = {**config, "data": {**config["data"], "pose_scale": 1.0}}
    return state, from_dict(TrainConfig, config, f"{path}:config")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def resume_changes(saved: TrainConfig, cfg: TrainConfig) -> list[str]:
    """``key: saved -> new`` for every TrainConfig key that differs and may not change on resume."""
    old, new = _flat(to_dict(saved)), _flat(to_dict(cfg))
    return [f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in sorted(old.keys() | new.keys())
            if k not in RESUMABLE and old.get(k) != new.get(k)]


def check_resume(out: Path, saved: dict, saved_cfg: TrainConfig, cfg: TrainConfig, data: list[dict],
                 world: int) -> None:
    """Raise ConfigError (one line, naming what differs) unless the run saved in ``out``
    (checkpoint ``saved`` of config ``saved_cfg``) can continue under ``cfg`` on the
    datasets ``data`` ({"path", "config_hash"} each) with ``world`` processes."""
    changed = resume_changes(saved_cfg, cfg)
    if changed:
        raise ConfigError(f"{out}: holds a run with another config ({'; '.join(changed)}); pass a new --out, or "
                          f"the run's options to resume it (only {', '.join(sorted(RESUMABLE))} may change)")
    if saved.get("data") != data:
        was = ", ".join(f"{d['path']} ({d['config_hash'][:12]})" for d in saved.get("data") or [])
        now = ", ".join(f"{d['path']} ({d['config_hash'][:12]})" for d in data)
        raise ConfigError(f"{out}: was trained on other datasets ({was}; now {now}); pass a new --out, or the "
                          "run's datasets to resume it")
    if len(saved["rng"]) != world:
        raise ConfigError(f"{out}: was trained with {len(saved['rng'])} processes; resume it with as many")
