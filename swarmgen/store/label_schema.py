"""Optional per-frame / per-view label arrays of the detection truths (issue 14).

Merged into :data:`swarmgen.store.shard.EXTRA_SCHEMA`; same form: name -> (allowed
dtypes, shape template, description).  Templates bind F, N, H, W with the shard's
arrays; other symbols (e.g. V vehicles, Y/X BEV cells) are bound by the first array
that uses them.  Arrays whose template starts with (F, N, H, W) are chunked one view
per chunk.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (entries use numpy dtypes)

LABEL_SCHEMA: dict[str, tuple[tuple, tuple, str]] = {}
