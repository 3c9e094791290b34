"""Fine class ids per pixel (pure NumPy).

A pixel's fine class is that of the face it hit (``Part.fine``, table
:data:`swarmgen.config.scene.FINE_CLASSES`); 0 (``none``) where nothing was hit.  Most
parts carry one fine class on every face (a road, a lawn, a car): their pixels need
only the instance id.  The faces of the others (a house: wall and roof; a tree: trunk
and crown; a sidewalk slab: top and kerb) come from :func:`..faces.hit_faces`, asked
only for those parts' pixels.
"""

from __future__ import annotations

import numpy as np


class FineLookup:
    """Per-scene tables from (instance id, face) to fine id.

    part        : (max instance + 1,) int64 part index of every instance id (-1 none)
    uniform     : (n_parts,) int16 the part's fine id when all its faces share one, else -1
    face_fine   : (T_total,) uint8 fine id of every face, parts concatenated
    offsets     : (n_parts + 1,) int64 each part's first face in ``face_fine``
    """

    def __init__(self, scene):
        self.face_fine = scene.face_fine()
        self.offsets = scene.face_offsets()
        self.part = np.full(max(p.instance_id for p in scene.parts) + 1, -1, np.int64)
        for i, p in enumerate(scene.parts):
            self.part[p.instance_id] = i
        self.uniform = np.full(len(scene.parts), -1, np.int16)
        for i, p in enumerate(scene.parts):
            f = np.unique(p.fine)
            if len(f) == 1:
                self.uniform[i] = f[0]
        # the most frequent fine id of each part (for a pixel whose face was not found)
        self.majority = np.array([np.bincount(p.fine).argmax() for p in scene.parts], np.uint8)
        mixed = np.flatnonzero(self.uniform < 0)
        self.mixed_instance = np.zeros(len(self.part), bool)
        self.mixed_instance[[scene.parts[i].instance_id for i in mixed]] = True

    def needs_faces(self, instance: np.ndarray) -> np.ndarray:
        """(...) bool: pixels whose part has more than one fine class."""
        inst = np.asarray(instance, np.int64)
        return self.mixed_instance[np.minimum(inst, len(self.part) - 1)] & (inst < len(self.part))

    def fine(self, instance: np.ndarray, face: np.ndarray | None = None) -> np.ndarray:
        """(...) uint8 fine ids of pixels with ``instance`` ids (0 = none) and, for the
        pixels of mixed parts, ``face`` (the index into the part's faces, -1 unknown;
        the part's most frequent fine id is used there, and everywhere when None)."""
        inst = np.asarray(instance, np.int64)
        part = np.where(inst < len(self.part), self.part[np.minimum(inst, len(self.part) - 1)], -1)
        known = part >= 0
        p = np.where(known, part, 0)
        uni = self.uniform[p]
        out = np.where(known, np.where(uni >= 0, uni, self.majority[p]), 0).astype(np.uint8)
        if face is not None:
            face = np.asarray(face, np.int64)
            sel = known & (uni < 0) & (face >= 0)
            out[sel] = self.face_fine[self.offsets[p[sel]] + face[sel]]
        return out
