"""The relative-pose edge feature convention, as far as the models need it.

An edge (j, i) carries the pose of the source drone j in the target drone i's camera
frame: ``[t (3, metres), r1 (3), r2 (3), |t| (1)]`` where r1, r2 are the first two
columns of the relative rotation (the producer is ``swarmgen.data.graph``; models may
not import it, so the two constants are restated here and a test checks they agree).
"""

from __future__ import annotations

EDGE_DIM = 10

#: A drone's pose relative to itself: zero translation, identity rotation, zero distance.
IDENTITY_EDGE: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
