"""torchrun support: process group, DDP wrapping and the few collectives the loop needs.

Under ``torchrun --nproc_per_node K -m swarmgen.cli.main train ...`` the environment
holds RANK / WORLD_SIZE / LOCAL_RANK; the backend is NCCL on CUDA and gloo on the CPU
(tested here with two CPU processes).  Without torchrun everything is a no-op.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass

import torch
import torch.distributed as tdist

from ..config import ConfigError


@dataclass
class Dist:
    rank: int
    world: int
    device: torch.device

    @classmethod
    def from_env(cls, device: str) -> "Dist":
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if device.startswith("cuda"):
            if not torch.cuda.is_available():
                raise ConfigError("device cuda: no CUDA GPU is visible to PyTorch here; use --device cpu")
            dev = torch.device(f"cuda:{local}") if world > 1 else torch.device(device)
            torch.cuda.set_device(dev)
        else:
            dev = torch.device("cpu")
        if world > 1 and not tdist.is_initialized():
            # rank 0 validates while the others wait: allow a long validation
            tdist.init_process_group("nccl" if dev.type == "cuda" else "gloo", rank=rank, world_size=world,
                                     timeout=datetime.timedelta(hours=2))
        return cls(rank, world, dev)

    def wrap(self, net: torch.nn.Module) -> torch.nn.Module:
        if self.world == 1:
            return net
        ids = [self.device.index] if self.device.type == "cuda" else None
        return torch.nn.parallel.DistributedDataParallel(net, device_ids=ids)

    def sum(self, value: float) -> float:
        if self.world == 1:
            return float(value)
        t = torch.tensor([float(value)], dtype=torch.float64, device=self.device)
        tdist.all_reduce(t)
        return float(t)

    def gather(self, obj) -> list:
        if self.world == 1:
            return [obj]
        out = [None] * self.world
        tdist.all_gather_object(out, obj)
        return out

    def barrier(self) -> None:
        if self.world > 1:
            tdist.barrier()

    def close(self) -> None:
        if self.world > 1 and tdist.is_initialized():
            tdist.destroy_process_group()
