"""The sample record: one frame of the swarm as a PyG ``Data`` (:class:`SwarmData`).

Keys as the reader delivers them (N drones, H x W pixels at the stored size; node-level
tensors have N first, so PyG's ``Batch`` concatenates B frames into one graph of B*N
nodes).  Transforms (swarmgen.data.transforms) change dtypes and sizes and add keys:

    rgb               (N, 3, H, W)  uint8 (a channels-last view of the stored H x W x 3
                                    bytes); float32 after ``Normalize``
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

the detection labels (``modalities=("boxes", "bev")``, ``classes="fine"``; rendered with
``swarmgen render --modalities segmentation_fine,boxes,bev``; V = the scene's vehicles in
the order of the shard's vehicle table, every one of them in every frame, also those no
drone sees; 2-D boxes (x0, y0, x1, y1) in the image coordinates of ``intrinsics``: pixel
(r, c) centred at (c, r), the image spans -0.5 .. W - 0.5; NaN = undefined):

    segmentation      (N, H, W)     with ``classes="fine"``: the fine class ids (the
                                    dataset's ``classes`` table; ``coarse`` column = the
                                    paper's 5)
    box2d             (N, V, 4)     float32 tight box of the vehicle's visible pixels
                                    (NaN: this drone does not see it)
    box2d_projected   (N, V, 4)     float32 bounds of the projected 3-D box (clipped at
                                    the near plane, not to the image; NaN: behind)
    box_visible       (N, V)        bool visible_pixels > 0 (the drone sees the vehicle);
                                    ``.sum(1)`` = vehicles each drone sees
    visible_pixels    (N, V)        int32 pixels showing the vehicle; silhouette_pixels
                                    (N, V) int32 its unoccluded silhouette's pixels
    visible_fraction  (N, V)        float32 visible / silhouette (occlusion; 0 = unseen)
    truncation        (N, V)        float32 share of the silhouette outside the image
    vehicle_id        (V,)          int64 instance id (as in ``instance``)
    vehicle_class     (V,)          int64 class in the dataset's table (coarse: vehicle;
                                    fine: car / truck ...); -1 = padding
    vehicle_moving    (V,)          bool driven by the traffic simulation
    vehicle_valid     (V,)          bool a real vehicle (False: ``pad_vehicles`` rows)
    box3d             (V, 7)        float32 world box: centre x, y, z, size l, w, h
                                    (metres), yaw of the length axis (rad CCW from +x)
    vehicle_velocity  (V, 3)        float32 m/s of the box centre, world
    num_vehicles      (1,)          int64 V as served (rows per frame of the V keys)
    bev               (Y, X)        uint8 class id (in the dataset's table) of the top
                                    surface at each BEV cell; rows north, columns east
    bev_vehicle       (Y, X)        int64 instance id of the vehicle on top (0 = none)
    bev_origin        (1, 2)        float64 world (x, y) of the map's south-west corner,
                                    metres: cell (i, j) is centred at origin + ((j + 0.5)
                                    c, (i + 0.5) c)
    bev_cell          (1,)          float64 c, the cell size in metres

    The (N, V, ...) keys are node-level (a Batch of B frames holds (B*N, V, ...), so the
    frames of one batch need one V: ``pad_vehicles=`` or one scene per batch); the
    (V, ...) keys are per frame and stack as (B*V, ...), the BEV maps as (B*Y, X);
    ``frame_stack(batch, key)`` / ``bev_maps(batch)`` give (B, V, ...) / (B, Y, X).

the physical flight's records (``modalities=("body", "gnss")``, datasets rendered with
``--dynamics quadrotor``; docs/format.md):

    body_pose         (N, 4, 4)     float32 world_from_body: the drone body's pose (the
                                    camera is on a mount or gimbal, ``pose`` is its pose)
    wind              (N, 3)        float32 m/s, air velocity at the drone, world
    gnss_error        (N, 3)        float32 metres, world: the GNSS fix interpolated at the
                                    frame's time minus the true position

added by the graph transforms:

    edge_index        (2, E)        int64, column (j, i) = message from j to i
    edge_attr         (E, 10)       float32 pose of j in i's camera frame (``PoseFeatures``)
    edge_weight       (E,)          float32 overlap[i, j] of edge j -> i (``OverlapGraph``,
                                    ``OverlapWeight``)
"""

from __future__ import annotations

import torch
from torch_geometric.data import Data

from .transforms import IMAGENET_MEAN, IMAGENET_STD

# the per-frame (V, ...) keys of the boxes (a Batch stacks them as (B*V, ...); frame_stack)
VEHICLE_KEYS = ("vehicle_id", "vehicle_class", "vehicle_moving", "vehicle_valid", "box3d", "vehicle_velocity")
# keys with one entry (or map) per frame, not one row per drone; every other key is node-level
FRAME_KEYS = frozenset(("frame", "time", "source", "num_vehicles", "bev", "bev_vehicle", "bev_origin", "bev_cell",
                        "comm_frame", "comm_stream", "frame_period") + VEHICLE_KEYS)


class SwarmData(Data):
    """One frame of the swarm: a ``torch_geometric.data.Data`` with the keys above."""


def normalize(images: torch.Tensor, mean=IMAGENET_MEAN, std=IMAGENET_STD) -> torch.Tensor:
    """uint8 (..., 3, H, W) -> float32 normalised, on whatever device ``images`` is."""
    m = torch.tensor(mean, device=images.device, dtype=torch.float32).view(3, 1, 1) * 255.0
    s = torch.tensor(std, device=images.device, dtype=torch.float32).view(3, 1, 1) * 255.0
    return (images.float() - m) / s


def attention_mask(batch) -> torch.Tensor:
    """(B, N, N) bool dense mask of a batched graph: mask[b, i, j] = j sends to i."""
    from torch_geometric.utils import to_dense_adj

    adj = to_dense_adj(batch.edge_index, batch.batch)  # adj[b, src, dst]
    return adj.transpose(1, 2).bool()


def overlap_matrices(data) -> torch.Tensor:
    """(B, N, N) float32 per-frame overlap of a batch (B = 1 for one frame):
    ``[b, i, j]`` = fraction of drone i's valid pixels that drone j sees, from the
    ``overlap`` key's (B*N, N) node rows; ``[b] * attention_mask(batch)[b]`` weighs
    attention by it."""
    ov = data.overlap
    return ov.reshape(-1, ov.shape[1], ov.shape[1])


def frame_stack(data, key: str, per_frame: int | None = None) -> torch.Tensor:
    """(B, K, ...) of a per-frame key that a Batch stacks as (B*K, ...) rows (B = 1 for
    one frame): ``bev``/``bev_vehicle`` (B*Y, X) -> (B, Y, X), the vehicle keys
    ``box3d`` (B*V, 7), ``vehicle_velocity``, ``vehicle_id``, ... -> (B, V, ...).
    ``per_frame`` = K; default: from ``num_vehicles`` for the vehicle keys, from
    ``bev_origin`` (one row per frame) for the BEV maps."""
    x = data[key]
    if per_frame is None:
        if key in VEHICLE_KEYS:
            n = data.num_vehicles
            per_frame = int(n[0]) if len(n) else 0
        else:
            per_frame = x.shape[0] // data.bev_origin.shape[0]
    b = data.bev_origin.shape[0] if key not in VEHICLE_KEYS else len(data.num_vehicles)
    return x.reshape((b, per_frame) + tuple(x.shape[1:]))


def bev_maps(data, key: str = "bev") -> torch.Tensor:
    """(B, Y, X) BEV maps of a frame or batch (``bev``: class ids in the dataset's table,
    ``bev_vehicle``: instance ids); the Batch holds them as (B*Y, X) rows."""
    return frame_stack(data, key)
