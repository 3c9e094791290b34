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

added by the graph transforms:

    edge_index        (2, E)        int64, column (j, i) = message from j to i
    edge_attr         (E, 10)       float32 pose of j in i's camera frame (``PoseFeatures``)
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
