"""Optional per-frame / per-view label arrays of the detection truths.

Merged into :data:`swarmgen.store.shard.EXTRA_SCHEMA`; same form: name -> (allowed
dtypes, shape template, description).  Templates bind F, N, H, W with the shard's
arrays; other symbols (e.g. V vehicles, Y/X BEV cells) are bound by the first array
that uses them.  Arrays whose template starts with (F, N, H, W) are chunked one view
per chunk.

V is the scene's vehicles in the order of the vehicle table (group ``vehicles``), the
same in every frame and shard; 2-D boxes are (x0, y0, x1, y1) in the image
coordinates of the intrinsics (pixel (r, c) centred at (c, r), covering c - 0.5 ..
c + 0.5), NaN where undefined (swarmgen.render.truth.boxes says how each is computed).
The 3-D boxes are the vehicle table's (position = centre, size, heading), not repeated.
BEV cell (i, j) of frame f is centred at world (bev_origin[f, 0] + (j + 0.5) c,
bev_origin[f, 1] + (i + 0.5) c), c = the cell size (the config's
``render.labels.bev_cell``, default 0.25 m), rows north, columns east.
"""

from __future__ import annotations

import numpy as np

_U8, _U16, _I32, _F32, _F64 = (np.dtype(t) for t in (np.uint8, np.uint16, np.int32, np.float32, np.float64))

LABEL_SCHEMA: dict[str, tuple[tuple, tuple, str]] = {
    "segmentation_fine": ((_U8,), ("F", "N", "H", "W"),
                          "fine class id per pixel (attrs fine_classes; coarse column = segmentation's id); 0 = none"),
    "box2d": ((_F32,), ("F", "N", "V", 4),
              "tight box (x0, y0, x1, y1) of the vehicle's visible pixels, pixel edges; NaN = not visible"),
    "box2d_projected": ((_F32,), ("F", "N", "V", 4),
                        "bounds (x0, y0, x1, y1) of the projected 3-D box clipped at the near plane, not clipped "
                        "to the image; NaN = wholly behind the camera"),
    "visible_pixels": ((_I32,), ("F", "N", "V"), "pixels showing the vehicle (instance id); 0 = this drone does not see it"),
    "silhouette_pixels": ((_I32,), ("F", "N", "V"),
                          "image pixels the vehicle would cover with nothing in front of it (unoccluded silhouette)"),
    "visible_fraction": ((_F32,), ("F", "N", "V"),
                         "visible / silhouette pixels (1 = unoccluded, 0 = hidden or out of view)"),
    "truncation": ((_F32,), ("F", "N", "V"), "fraction of the silhouette outside the image (1 = none inside)"),
    "bev_fine": ((_U8,), ("F", "Y", "X"), "fine class id of the topmost surface at each BEV cell centre; 0 = none"),
    "bev_vehicle": ((_U16,), ("F", "Y", "X"), "instance id of the vehicle on top at each BEV cell; 0 = none"),
    "bev_origin": ((_F64,), ("F", 2), "world (x, y) of the BEV map's south-west corner, metres"),
}
