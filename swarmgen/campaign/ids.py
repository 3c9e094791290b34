"""Stable run ids and run seeds.

A run id is a readable prefix (its parameters, shortened) and 12 hex digits of the
sha256 of the canonical JSON of its parameters (sorted keys, canonical value types):
it depends on the run's varied values only, never on its position in the product, so
adding a value to an axis adds runs and changes no existing id.

A run's dataset seed derives from the campaign seed and the run id through numpy's
SeedSequence (the id's digest as spawn key), so it is the same on every machine and
Python version (Python's ``hash()`` is salted per process and is never used).
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any

import numpy as np

HASH_DIGITS = 12
PREFIX_CHARS = 40


def canonical_params(params: dict[str, Any]) -> str:
    """Canonical JSON text of a run's parameters (sorted keys, no spaces)."""
    return json.dumps(params, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _short(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "x".join(_short(v) for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def run_id(params: dict[str, Any]) -> str:
    """``"drones4-scene_seed1-3f9a0c2b7d11"``: readable prefix + hash of the parameters.

    The prefix names each axis by its last dotted component, in sorted order, with
    characters outside ``[A-Za-z0-9._]`` dropped, cut to 40 characters; only the hash
    makes the id unique.
    """
    digest = hashlib.sha256(canonical_params(params).encode()).hexdigest()[:HASH_DIGITS]
    prefix = "-".join(f"{k.rsplit('.', 1)[-1]}{_short(v)}" for k, v in sorted(params.items()))
    prefix = re.sub(r"[^A-Za-z0-9._-]", "", prefix)[:PREFIX_CHARS].strip("-.")
    return f"{prefix}-{digest}" if prefix else f"run-{digest}"


def run_seed(campaign_seed: int, rid: str) -> int:
    """The dataset seed of run ``rid``: a child of ``campaign_seed`` keyed by the id's
    sha256 (four 32-bit words as SeedSequence spawn key), below 2**63."""
    words = np.frombuffer(hashlib.sha256(rid.encode()).digest()[:16], dtype="<u4")
    ss = np.random.SeedSequence(campaign_seed, spawn_key=tuple(int(w) for w in words))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
