r"""What a drone sends its neighbours, how it is compressed, and how many bytes that is.

**A message** is what one drone j transmits to one neighbour i for one frame (one
directed edge j -> i of the frame's graph, self-loops excluded: a drone's own features
never leave it).  Every fusion here is two layers, and each layer is one
communication round: in round r the sender transmits the vector its layer-r input
holds (weights are shared by all drones, so the receiver computes keys, values,
projections and attention logits itself from it; sending ``ca``'s keys and values
instead would cost twice the bytes for the same result).  So, per directed message::

    bytes = sum over rounds r of  feature_bytes(width_r, compression)
            + POSE_BYTES          (pose-aware fusions: gat, gatv2, ca)
            + EXTRA_BYTES         (gcn: the sender's degree for the 1/sqrt(d_i d_j) weight)

    feature_bytes(w, "none") = 4 w         float32
    feature_bytes(w, "fp16") = 2 w         float16
    feature_bytes(w, "int8") = w + 4       int8 codes + one float32 scale per vector

``POSE_BYTES`` = 28: the sender's pose estimate as position (3) and unit quaternion (4)
in float32 (the receiver forms the 10-float edge feature from it and its own
estimate); it is never compressed.  ``none`` sends nothing (0 bytes).  With the
defaults (hidden 128): round 1 sends 128 floats, round 2 the 128-wide first-layer
output, so a ``gat`` or ``ca`` message is 2 x 512 + 28 = 1052 bytes uncompressed,
2 x 256 + 28 = 540 in fp16, 2 x 132 + 28 = 292 in int8.

**Feature-map messages** (fusion kind ``map``: ``sweep``): one round, the sender's
projected skip map of C_msg channels at h x w (stride s), sent as one row of
C_msg * h * w elements, so ``bytes = feature_bytes(C_msg * h * w, compression) +
POSE_BYTES`` (:func:`map_bytes`): with the defaults (C_msg 16, stride 8) at 96 x 96
input that is 16 x 12 x 12 x 4 + 28 = 9244 bytes, 4636 in fp16.  A fusion with a
learned gate exposes ``last_edge_mask`` (E,) bool after an eval forward: the edges
whose message was really sent; the others cost nothing.

The byte counts are taken from the tensors a fusion really sends
(:meth:`MessageLog.send` encodes them, records ``element_size() x numel`` per row, and
returns the decoded floats the receivers compute with, so compression changes the
outputs exactly as a real link would).  **Bytes per frame** = bytes per message x the
directed non-self edges of that frame's graph: the messages *delivered* (a
``CommModel`` drop removes its edge first).  The trainer averages it over the frames
it evaluates (``swarmgen.train.loop.evaluate_loader``).

Quantisation, per sent vector: ``fp16`` rounds to float16; ``int8`` is symmetric,
``scale = max|v| / 127``, ``code = round(v / scale)`` clamped to [-127, 127], decoded
``code x scale``.  Gradients pass straight through (the decoded value's gradient is
the identity), so a model can be trained with the compression it will run under.
"""

from __future__ import annotations

import torch

COMPRESSIONS = ("none", "fp16", "int8")
#: bytes of one float32 element
FP32_BYTES = 4
#: bytes of the sender's pose estimate in a message: position (3) + unit quaternion (4), float32
POSE_BYTES = 7 * 4


def check_compression(mode: str) -> str:
    if mode not in COMPRESSIONS:
        raise ValueError(f"unknown message compression {mode!r}: choose one of {', '.join(COMPRESSIONS)}")
    return mode


def feature_bytes(width: int, mode: str) -> int:
    """Bytes of one sent feature vector of ``width`` elements under ``mode`` (module docstring)."""
    check_compression(mode)
    return {"none": 4 * width, "fp16": 2 * width, "int8": width + 4}[mode]


def encode(x: torch.Tensor, mode: str) -> tuple[torch.Tensor, int]:
    """(decoded x (same shape and dtype as ``x``, straight-through gradient), bytes per row of
    the encoded tensors).  ``x``: (N, W)."""
    check_compression(mode)
    if mode == "none":
        sent = x.float()
        return x, sent.element_size() * sent.shape[1]
    if mode == "fp16":
        sent = x.detach().to(torch.float16)
        dec = sent.to(x.dtype)
        return x + (dec - x).detach(), sent.element_size() * sent.shape[1]
    xd = x.detach().float()
    scale = (xd.abs().amax(dim=1, keepdim=True) / 127.0).clamp_min(torch.finfo(torch.float32).tiny)  # (N, 1) f32
    codes = torch.round(xd / scale).clamp_(-127, 127).to(torch.int8)                                # (N, W) int8
    dec = (codes.float() * scale).to(x.dtype)
    return x + (dec - x).detach(), codes.element_size() * codes.shape[1] + scale.element_size() * scale.shape[1]


def map_bytes(channels: int, height: int, width: int, mode: str) -> int:
    """Bytes of one feature-map message: ``channels x height x width`` elements under
    ``mode`` + POSE_BYTES (module docstring)."""
    return feature_bytes(int(channels) * int(height) * int(width), mode) + POSE_BYTES


class MessageLog:
    """The rounds a fusion sent in its last forward: bytes per row of each sent tensor."""

    def __init__(self) -> None:
        self.rounds: list[int] = []

    def clear(self) -> None:
        self.rounds = []

    def send(self, x: torch.Tensor, mode: str) -> torch.Tensor:
        """Encode ``x`` (N, W) as sent under ``mode``, record its size, return what arrives."""
        out, per_row = encode(x, mode)
        self.rounds.append(int(per_row))
        return out

    def note(self, x: torch.Tensor) -> None:
        """Record an uncompressed float32 round of width ``x.shape[1]`` (no copy made)."""
        self.rounds.append(4 * int(x.shape[1]))


class Messaging:
    """Mixin of every fusion: ``compression`` (settable), ``log``, ``message_bytes()``.

    ``sends_pose``: the receiver needs the sender's pose (POSE_BYTES per message);
    ``extra_bytes``: other per-message scalars; ``communicates``: False for ``none``.

    The fusion interface (``swarmgen.models.model.SwarmNet`` reads these):
    ``kind`` -- ``"vector"`` (node vectors over the graph), ``"map"`` (``fuse_map`` on an
    encoder skip), ``"late"`` (``merge`` of the decoded outputs) or ``"early"``
    (``prepare`` of the input images); ``oracle`` -- needs the true depth in its
    context; ``options`` -- the keyword arguments beyond the common ones its constructor
    takes (``build_model(..., options=)`` passes only those); ``last_edge_mask`` -- (E,)
    bool of the edges whose message was sent in the last forward, None = all;
    ``aux_loss()`` -- an auxiliary training loss of the last forward, or None.
    """

    sends_pose = True
    extra_bytes = 0
    communicates = True
    compression = "none"
    kind = "vector"
    oracle = False
    options: tuple[str, ...] = ()
    last_edge_mask = None

    def aux_loss(self):
        """Auxiliary loss (scalar tensor) of the last forward, or None (none here)."""
        return None

    def _log(self) -> MessageLog:
        log = self.__dict__.get("_message_log")
        if log is None:
            log = self.__dict__["_message_log"] = MessageLog()
        return log

    @property
    def log(self) -> MessageLog:
        return self._log()

    def set_compression(self, mode: str) -> None:
        self.compression = check_compression(mode)

    def message_bytes(self) -> int:
        """Bytes of one directed message in the last forward (module docstring); 0 if it sent nothing."""
        rounds = self.log.rounds
        if not self.communicates or not rounds:
            return 0
        return int(sum(rounds)) + (POSE_BYTES if self.sends_pose else 0) + int(self.extra_bytes)


def message_edges(edge_index: torch.Tensor, batch: torch.Tensor | None, n_graphs: int) -> torch.Tensor:
    """(n_graphs,) int64: directed non-self edges (= messages) of each frame of a block-diagonal batch."""
    src, dst = edge_index
    keep = src != dst
    if batch is None:
        return torch.tensor([int(keep.sum())], dtype=torch.int64)
    return torch.bincount(batch[dst[keep]].cpu(), minlength=n_graphs).to(torch.int64)
