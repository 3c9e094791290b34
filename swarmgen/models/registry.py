"""The fusion registry: one name per communication module, errors list the valid names.

Every fusion is built ``cls(in_dim, hidden, out_dim, heads=, dropout=, edge_dim=, **options)``
and has a ``kind`` (``swarmgen.models.model``).  A ``vector`` fusion maps per-drone node
vectors to fused vectors over the swarm's graph::

    forward(x (N, D), edge_index (2, E), edge_attr (E, 10), batch (N,)) -> (N, out_dim)

a ``map`` fusion also fuses feature maps aligned by pose (``fuse_map``), a ``late`` one
merges decoded outputs (``merge``), an ``early`` one prepares the input images
(``prepare``).

Classes register themselves with ``@register_fusion("name", rank=k)``; ``fusion_names()``
lists them by rank: the paper's comparison first (gat, ca, none), then the alternatives
its future work asks for (gatv2, gcn, sage), then the spatial fusions (sweep ...),
whatever order their modules load in.
"""

from __future__ import annotations

from collections.abc import Callable

from torch import nn

FUSIONS: dict[str, type[nn.Module]] = {}
_RANK: dict[str, int] = {}


def register_fusion(name: str, *, rank: int) -> Callable[[type[nn.Module]], type[nn.Module]]:
    """Class decorator adding a fusion module under ``name``; ``rank`` orders ``fusion_names()``."""

    def add(cls: type[nn.Module]) -> type[nn.Module]:
        if name in FUSIONS:
            raise ValueError(f"fusion {name!r} is registered twice ({FUSIONS[name].__name__}, {cls.__name__})")
        _RANK[name] = rank
        FUSIONS[name] = cls
        # keep the dict itself in rank order too, so iterating FUSIONS agrees with fusion_names()
        ordered = sorted(FUSIONS.items(), key=lambda kv: _RANK[kv[0]])
        FUSIONS.clear()
        FUSIONS.update(ordered)
        cls.fusion_name = name
        return cls

    return add


def fusion_names() -> tuple[str, ...]:
    """Registered fusion names, by rank (stable whatever the import order)."""
    return tuple(FUSIONS)


def fusion_class(name: str) -> type[nn.Module]:
    """The fusion class registered as ``name``; ValueError listing the valid names otherwise."""
    try:
        return FUSIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown fusion {name!r}: choose one of {', '.join(FUSIONS)}") from None
