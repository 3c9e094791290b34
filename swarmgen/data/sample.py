"""The sample record: one frame of the swarm as a PyG ``Data`` (:class:`SwarmData`).

Keys as the reader delivers them (N drones, H x W pixels at the stored size; node-level
tensors have N first, so PyG's ``Batch`` concatenates B frames into one graph of B*N
nodes).  Transforms (swarmgen.data.transforms) change dtypes and sizes and add keys:

    rgb               (N, 3, H, W)  uint8 (a channels-last view of the stored H x W x 3
                                    bytes); float32 after ``Normalize``.  Also readable
                                    as ``images`` (the name before 0.2; an alias, not a
                                    second tensor)
    depth             (N, 1, H, W)  float32 metres, 0 where invalid
    depth_valid       (N, 1, H, W)  bool: a rendered surface (and within ``DepthCap``)
    segmentation      (N, H, W)     uint8 class ids; int64 after ``LongLabels``
    instance          (N, H, W)     int64 instance ids
    pose              (N, 4, 4)     float32 world_from_camera (OpenCV camera axes)
    position          (N, 3)        float32 metres, world
    quaternion        (N, 4)        float32 (w, x, y, z)
    intrinsics        (N, 3, 3)     float32 K of the image as delivered (Resize scales it)
    corruption        (N,)          int64 index into the dataset's ``corruption_types``
                                    (-1 = clean); intensity (N,) int64 1..5 (0 = clean)
    drone             (N,)          int64 drone index in the flight
    frame, time, source  (1,)       frame index, seconds, index of the dataset directory

the optional truths (``modalities=``; stored only when rendered with
``swarmgen render --modalities``, docs/format.md defines them):

    normals           (N, 3, H, W)  float16 (as stored; ``.float()`` for float32) unit
                                    normal of the visible surface, camera frame (OpenCV
                                    axes), 0 where nothing was hit; a channels-last view
    flow_forward      (N, 2, H, W)  float32 pixels (du, dv), u right (column), v down
                                    (row): pixel (u, v) of frame t is at (u + du, v + dv)
                                    in frame t + 1; ``flow_backward`` the same to t - 1
    flow_valid        (N, 2, H, W)  uint8 bit flags, [:, 0] forward, [:, 1] backward:
                                    1 real surface, 2 inside the other frame's image,
                                    4 not occluded there; 7 = valid
    covisibility      (N, H, W)     int64 bit k set: the sample's k-th drone (node k of
                                    the frame; = flight drone k without ``drones=``)
                                    sees this pixel's surface point.  int64 whatever the
                                    stored width (uint8..uint64: torch has no uint16/32/64
                                    arithmetic); a uint64 bit 63 is the sign bit, so test
                                    bits as ``(c >> k) & 1``
    overlap           (N, N)        float32 overlap[i, j] = fraction of drone i's valid
                                    pixels that drone j sees (diagonal 1), rows and
                                    columns in the sample's drone order.  Stored as N
                                    node rows: a Batch of B frames holds (B*N, N), frame
                                    b's matrix at rows ptr[b]:ptr[b+1] (``overlap_matrices``
                                    gives (B, N, N)); so frames of one batch need equal N

added by the graph transforms:

    edge_index        (2, E)        int64, column (j, i) = message from j to i
    edge_attr         (E, 10)       float32 pose of j in i's camera frame (``PoseFeatures``)
    edge_weight       (E,)          float32 overlap[i, j] of edge j -> i (``OverlapGraph``,
                                    ``OverlapWeight``)
"""

from __future__ import annotations

from torch_geometric.data import Data


class SwarmData(Data):
    """A ``torch_geometric.data.Data`` with the ``images`` alias of ``rgb``.

    Batches of it (``Batch.from_data_list``, the loader's in-place batches) inherit the
    alias, so code written for the ``images`` key keeps working."""

    ALIASES = {"images": "rgb"}

    def __getitem__(self, key):
        return super().__getitem__(self.ALIASES.get(key, key) if isinstance(key, str) else key)

    def __setitem__(self, key, value):
        super().__setitem__(self.ALIASES.get(key, key) if isinstance(key, str) else key, value)

    def __contains__(self, key) -> bool:
        return super().__contains__(self.ALIASES.get(key, key) if isinstance(key, str) else key)

    @property
    def images(self):
        """The ``rgb`` tensor (alias kept for code written before the key was ``rgb``)."""
        return self["rgb"]

    @images.setter
    def images(self, value):
        self["rgb"] = value
