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
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..config import ConfigError, TrainConfig, from_dict
from ..store.atomic import atomic_write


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
