"""What a receiving drone knows besides the images: the inputs of spatial fusions.

A vector fusion (``gat``, ``ca``, ...) sees node vectors and edge features only.  A
spatial fusion needs geometry: where each neighbour's camera was when it sent its
message, the receiver's own pose, both cameras' intrinsics.  :class:`SwarmContext`
carries them for the M = B*N drone images of a batch.

Conventions (``swarmgen.flight.camera``): CAMERA axes are OpenCV (x right, y down, z
forward), ``world_from_camera`` (4, 4) maps camera to world coordinates, pixel (row r,
col c) has its centre at (u, v) = (c, r), K = [[f, 0, cx], [0, f, cy], [0, 0, 1]] at
the input image resolution (H, W).  At a feature stride s (a map of H/s x W/s), pixel
centres follow the rule ``u' + 0.5 = (u + 0.5) / s`` (:func:`scaled_intrinsics`), the
one ``swarmgen.data.transforms.Resize`` uses.

Poses are the *communicated* ones, so a ``CommModel`` acts on every spatial fusion:

- ``pose_own`` (M, 4, 4): each drone's estimate of its own pose at the frame
  (``pose_est`` of a CommModel batch; the true ``pose`` without one);
- ``pose_sent`` (M, 4, 4): the pose each drone sent with its message (``pose_comm``: its
  estimate at the frame it sent, latency included; else ``pose_est``; else ``pose``).

A receiver i combines its ``pose_own[i]`` with ``pose_sent[j]`` of each neighbour j; the
true poses never enter a non-oracle fusion.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class SwarmContext:
    """Geometry and graph of a batch of M drone images (see the module docstring).

    edge_index : (2, E) int64, column (j, i) = drone j sends to drone i (block-diagonal over frames)
    batch      : (M,) int64, frame of each image
    pose_own   : (M, 4, 4) float32, world_from_camera, each drone's own estimate
    pose_sent  : (M, 4, 4) float32, world_from_camera, what each drone sent
    intrinsics : (M, 3, 3) float32, K at the input resolution ``image_size``
    image_size : (H, W) of the network input
    depth_true : (M, 1, H, W) float32 metres (0 = no surface) or None: for oracles only
    depth_valid: (M, 1, H, W) bool or None, with ``depth_true``
    overlap    : (E,) float32 in [0, 1] or None: the stored fraction of receiver i's
                 pixels that sender j sees (``T.OverlapWeight``'s edge weight), the
                 supervision of a learned neighbour gate
    edge_attr  : (E, 10) float or None: the edge features (``swarmgen.models.pose``);
                 SwarmNet fills it in from its ``edge_attr`` argument
    """

    edge_index: torch.Tensor
    batch: torch.Tensor
    pose_own: torch.Tensor
    pose_sent: torch.Tensor
    intrinsics: torch.Tensor
    image_size: tuple[int, int]
    depth_true: torch.Tensor | None = None
    depth_valid: torch.Tensor | None = None
    overlap: torch.Tensor | None = None
    edge_attr: torch.Tensor | None = None

    def to(self, device) -> "SwarmContext":
        def move(t):
            return None if t is None else t.to(device, non_blocking=True)

        return SwarmContext(move(self.edge_index), move(self.batch), move(self.pose_own), move(self.pose_sent),
                            move(self.intrinsics), self.image_size, move(self.depth_true), move(self.depth_valid),
                            move(self.overlap), move(self.edge_attr))


def scaled_intrinsics(K: torch.Tensor, stride: int | float) -> torch.Tensor:
    """K (..., 3, 3) at the input resolution -> K at a feature map of stride ``stride``
    (``u' + 0.5 = (u + 0.5) / s``: f' = f / s, c' = (c + 0.5) / s - 0.5)."""
    out = K.clone()
    s = float(stride)
    out[..., 0, 0] = K[..., 0, 0] / s
    out[..., 1, 1] = K[..., 1, 1] / s
    out[..., 0, 2] = (K[..., 0, 2] + 0.5) / s - 0.5
    out[..., 1, 2] = (K[..., 1, 2] + 0.5) / s - 0.5
    return out


def context_from_batch(batch, *, oracle: bool = False) -> SwarmContext:
    """The :class:`SwarmContext` of a PyG batch of swarm frames (keys of
    swarmgen/data/sample.py; a CommModel's ``pose_est`` / ``pose_comm`` when present).
    ``oracle``: also the true depth (for ``early_oracle``)."""
    pose = batch.pose.float()
    own = batch.pose_est.float() if "pose_est" in batch else pose
    sent = batch.pose_comm.float() if "pose_comm" in batch else own
    h, w = batch.rgb.shape[-2:]
    overlap = batch.edge_weight.float() if "edge_weight" in batch else None
    return SwarmContext(batch.edge_index, batch.batch, own, sent, batch.intrinsics.float(), (int(h), int(w)),
                        batch.depth.float() if oracle else None, batch.depth_valid if oracle else None, overlap)
