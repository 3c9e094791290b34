"""``swarmgen campaign status``: done/missing shards per run of a campaign directory."""

from __future__ import annotations

import os

from ..store import verify_shards
from .ids import canonical_params
from .manifest import load_runs


def status_text(out: str | os.PathLike, verify: bool = False) -> tuple[str, bool]:
    """A table of the campaign's runs (id, parameters, shards done/total, state) and
    whether every run is complete (and, with ``verify``, every shard's sha256 matches
    its run's manifest)."""
    runs = load_runs(out)
    rows, problems = [], []
    for r in runs:
        state = "complete" if r.complete else ("missing" if r.shards_done == 0 else "partial")
        if verify and r.complete:
            bad = verify_shards(r.path)
            if bad:
                state = f"damaged ({len(bad)} shards)"
                problems.extend(bad)
        rows.append((r.id, canonical_params(r.params), f"{r.shards_done}/{r.n_shards}",
                     f"{r.views}", state))
    head = ("run id", "parameters", "shards", "views", "state")
    widths = [max(len(x[i]) for x in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:{'>' if i in (2, 3) else '<'}{w}}}" for i, w in enumerate(widths))
    lines = [fmt.format(*head), *(fmt.format(*x) for x in rows)]
    done = sum(r.complete for r in runs)
    shards = sum(r.shards_done for r in runs), sum(r.n_shards for r in runs)
    lines.append(f"{done}/{len(runs)} runs complete, {shards[0]}/{shards[1]} shards"
                 + (f"; {len(problems)} damaged shards (rerun `swarmgen campaign run` after deleting them)"
                    if problems else "")
                 + ("" if done == len(runs) else "; rerun `swarmgen campaign run FILE --out OUT` to finish"))
    lines.extend(problems)
    return "\n".join(lines), done == len(runs) and not problems
