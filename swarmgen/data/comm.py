"""The communication model: what a drone really knows of its neighbours.

    from swarmgen.data import CommModel, SwarmDataset
    comm = CommModel(xyz_std=0.2, rpy_std=0.2, latency=2, drop=0.1)
    ds = SwarmDataset("data/nh16", split="test",
                      transform=T.Compose([T.RadiusGraph(25.0), comm, T.PoseFeatures(scale=25.0)]))

Every drone localises itself with error and broadcasts its observation and its pose
estimate; a neighbour receives the message ``latency`` frames later, or not at all.
Per sample (frame t, N drones):

- ``pose`` (N, 4, 4) stays the true world_from_camera at t (the ground truth);
- ``pose_est`` (N, 4, 4): each drone's own estimate at t,
  ``R_est = Exp(w) R``, ``w ~ N(0, (rpy_std deg)^2 I3)`` (a rotation vector in the world
  frame, radians), ``p_est = p + n + b(t)``, ``n ~ N(0, xyz_std^2 I3)`` metres, and
  ``b(t)`` a slowly drifting bias per drone (``xyz_bias`` metres std per axis, a sum of
  three sinusoids of periods ``bias_period * (1, 1.7, 2.9)`` seconds with seeded
  phases: a pure function of time, so no history is needed);
  With ``position_error="gnss"`` the position error is instead the one of the
  drone's own GNSS fixes stored in the shards (a physical flight, ``swarmgen render
  --dynamics quadrotor``): ``p_est = p + e_gnss(t)``, ``e_gnss(t)`` = the GNSS position
  linearly interpolated at the frame's time minus the true position
  (:meth:`SwarmDataset.gnss_error <swarmgen.data.SwarmDataset.gnss_error>`; white
  error of the configured ``sensors.gnss_sigma`` at the fixes, its variance reduced by
  (1 - u)^2 + u^2 at a fraction u between two fixes); ``xyz_std`` and ``xyz_bias``
  must then be 0, the attitude error stays ``rpy_std``;
- ``pose_comm`` (N, 4, 4): what drone j sent, its estimate at frame ``t - k``;
- ``rgb_comm`` (N, 3, H, W) with ``latency > 0``: the observation j sent, the view of
  frame ``t - k`` (corrupted as the corruption policy made frame ``t - k``); the model
  encodes ``rgb`` for a drone's own view and ``rgb_comm`` for what it receives;
- ``comm_frame`` (1,): ``t - k`` (-1: nothing sent yet, every neighbour edge is dropped).

The latency is ``latency`` frames, or ``latency_ms`` milliseconds rounded to frames at
the flight's frame rate (``duration / frames``).  Messages are lost independently per
directed link (j -> i) and frame with probability ``drop``; ``burst=L`` loses them in
runs instead: time is cut into blocks of L frames (at a seeded phase per link) and a
block is lost or delivered whole, so the rate stays ``drop``.  ``range_loss=(d50, w)``
adds distance-dependent loss, ``p(d) = 1 / (1 + exp(-(d - d50) / w))`` at the true
distance d, combined as ``1 - (1 - drop)(1 - p(d))``.  A lost message removes its edge;
a drone never loses its own observation (self-loops stay).

Every draw is a pure function of (``seed``, dataset seed, epoch, frame, drone or link)
like the corruption policies: equal across DataLoader workers and reruns, new each
epoch (``SwarmDataset.set_epoch``), identical for drone subsets.  Link losses use a
counter-based hash (SplitMix64 of the key, written here because NumPy's generators are
sequential: one per edge would cost ~10 us each) so they vectorise over edges.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
import torch

from ..config import ConfigError
from .transforms import BaseTransform

_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)
POSITION_ERRORS = ("gaussian", "gnss")


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (Steele et al. 2014) of uint64 ``x``, elementwise."""
    with np.errstate(over="ignore"):
        z = (x + np.uint64(0x9E3779B97F4A7C15)) & _MASK
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK
        return z ^ (z >> np.uint64(31))


def hash_uniform(*keys) -> np.ndarray:
    """Uniform [0, 1) floats, a pure function of the integer key arrays (broadcast)."""
    h = np.uint64(0x243F6A8885A308D3)
    for k in keys:
        h = splitmix64(h ^ np.asarray(k).astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * 2.0 ** -53


def _rng(*key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(list(key))))


@dataclass(frozen=True)
class CommModel(BaseTransform):
    """Pose error, latency and message loss between drones (see module docstring).

    xyz_std : metres, std of each position coordinate's error (white, per frame)
    rpy_std : degrees, std of each component of the attitude error rotation vector
    xyz_bias, bias_period : metres std and seconds of the drifting position bias
    latency : frames; latency_ms : milliseconds (rounded to frames; not both)
    drop : probability a message (directed link, frame) is lost
    burst : frames per loss block (None: independent per frame)
    range_loss : (d50 metres, width metres) or None
    seed : the model's own seed (independent of the corruption policy's)
    position_error : "gaussian" (xyz_std, xyz_bias) or "gnss" (the stored GNSS error of
        a physical flight; the loader reads the ``gnss`` modality for it)
    """

    xyz_std: float = 0.0
    rpy_std: float = 0.0
    xyz_bias: float = 0.0
    bias_period: float = 20.0
    latency: int = 0
    latency_ms: float | None = None
    drop: float = 0.0
    burst: int | None = None
    range_loss: tuple[float, float] | None = None
    seed: int = 0
    position_error: str = "gaussian"

    def __post_init__(self):
        def need(ok, msg):
            if not ok:
                raise ConfigError(f"CommModel: {msg}")

        for name in ("xyz_std", "rpy_std", "xyz_bias"):
            v = getattr(self, name)
            need(math.isfinite(v) and v >= 0, f"{name} must be a finite number >= 0, got {v}")
        need(self.bias_period > 0, f"bias_period must be > 0 seconds, got {self.bias_period}")
        need(int(self.latency) == self.latency and self.latency >= 0, f"latency must be frames >= 0, got {self.latency}")
        need(self.latency_ms is None or (self.latency_ms >= 0 and math.isfinite(self.latency_ms)),
             f"latency_ms must be >= 0, got {self.latency_ms}")
        need(self.latency_ms is None or self.latency == 0, "give latency (frames) or latency_ms, not both")
        need(0.0 <= self.drop <= 1.0, f"drop must be a probability in [0, 1], got {self.drop}")
        need(self.burst is None or (int(self.burst) == self.burst and self.burst >= 1),
             f"burst must be None or frames >= 1, got {self.burst}")
        need(self.range_loss is None or (len(self.range_loss) == 2 and self.range_loss[1] > 0),
             f"range_loss must be (d50 metres, width metres > 0), got {self.range_loss}")
        need(self.position_error in POSITION_ERRORS,
             f"position_error must be one of {', '.join(POSITION_ERRORS)}, got {self.position_error!r}")
        need(self.position_error != "gnss" or (self.xyz_std == 0 and self.xyz_bias == 0),
             "position_error='gnss' takes the position error from the stored GNSS fixes; set xyz_std and "
             "xyz_bias to 0 (or use position_error='gaussian')")

    @property
    def requires(self) -> tuple[str, ...]:
        """Modalities the loader must read: ``gnss`` for ``position_error="gnss"``."""
        return ("gnss",) if self.position_error == "gnss" else ()

    # --- what it draws ------------------------------------------------------------------
    def latency_frames(self, frame_period: float) -> int:
        if self.latency_ms is None:
            return int(self.latency)
        return int(round(self.latency_ms / 1000.0 / frame_period))

    def pose_noise(self, frame: int, time: float, drones: np.ndarray, n_flight: int, epoch: int,
                   stream: int) -> np.ndarray:
        """(N, 6): rotation vector (radians, world frame) and position offset (metres)
        of each drone's estimate at ``frame`` (seconds ``time``); drawn for all
        ``n_flight`` drones and indexed, so subsets see the same errors."""
        g = _rng(self.seed, zlib.crc32(b"comm-pose"), epoch, frame, stream)
        w = g.standard_normal((n_flight, 3)) * np.radians(self.rpy_std)
        n = g.standard_normal((n_flight, 3)) * self.xyz_std
        if self.xyz_bias > 0:  # phases per drone, fixed for the flight (not per epoch)
            ph = _rng(self.seed, zlib.crc32(b"comm-bias"), stream).uniform(0, 2 * np.pi, (n_flight, 3, 3))
            periods = self.bias_period * np.array([1.0, 1.7, 2.9])
            # each axis: sqrt(2/3) * sum of 3 unit sinusoids -> std xyz_bias over time
            n = n + self.xyz_bias * np.sqrt(2.0 / 3.0) * np.sin(2 * np.pi * time / periods[None, None] + ph).sum(-1)
        return np.concatenate([w, n], axis=1)[np.asarray(drones, np.int64)]

    def delivered(self, key: np.ndarray, frame: np.ndarray, src: np.ndarray, dst: np.ndarray,
                  distance: np.ndarray) -> np.ndarray:
        """(E,) bool: is the message j -> i of ``frame`` delivered?

        key : (E, 3) int (model seed, dataset seed, epoch); frame, src, dst (drone indices
        of the flight) and distance (metres): (E,) per edge."""
        p = np.full(len(src), self.drop, np.float64)
        if self.range_loss is not None:
            d50, width = self.range_loss
            p = 1.0 - (1.0 - p) * (1.0 - 1.0 / (1.0 + np.exp(-(distance - d50) / width)))
        if self.burst is None:
            u = hash_uniform(key[:, 0], key[:, 1], key[:, 2], frame, src, dst, 1)
        else:
            phase = np.floor(hash_uniform(key[:, 0], key[:, 1], key[:, 2], src, dst, 2) * self.burst).astype(np.int64)
            block = (frame + phase) // self.burst
            u = hash_uniform(key[:, 0], key[:, 1], key[:, 2], block, src, dst, 3)
        return u >= p

    # --- the transform ------------------------------------------------------------------
    # SwarmDataset reads what the drones sent when the chain holds a CommModel: the
    # frame t - latency_frames(frame period) (``comm_frame``), its true poses
    # (``pose_sent``), views (``rgb_comm``, with a latency) and GNSS errors, and the
    # frame's stream (``comm_stream`` = dataset seed, epoch, flight drone count;
    # ``frame_period``) from which every draw below is made.
    def reads_views(self) -> bool:
        """Whether neighbours receive views of an earlier frame (``rgb_comm``)."""
        return self.latency > 0 or self.latency_ms is not None

    def forward(self, data):
        if "edge_index" not in data:
            raise ConfigError("CommModel drops edges: put a graph transform (T.RadiusGraph, T.KNNGraph, "
                              "T.CompleteGraph) before it")
        if "comm_stream" not in data or "pose_sent" not in data:
            raise ConfigError("CommModel works inside SwarmDataset (it reads what the drones sent)")
        stream, epoch, n_flight = (int(v) for v in data.comm_stream.reshape(-1)[:3])
        period = float(data.frame_period[0])
        frame, sent = int(data.frame[0]), int(data.comm_frame[0])
        drones = data.drone.numpy()
        noise = torch.from_numpy(self.pose_noise(frame, frame * period, drones, n_flight, epoch, stream))
        tk = max(sent, 0)
        sent_noise = torch.from_numpy(self.pose_noise(tk, tk * period, drones, n_flight, epoch, stream))
        if self.position_error == "gnss":
            if "gnss_error" not in data or "gnss_error_sent" not in data:
                raise ConfigError("CommModel(position_error='gnss') needs the loader's 'gnss' modality "
                                  "(SwarmDataset reads it for this model: use the model inside SwarmDataset)")
            noise[:, 3:] += data.gnss_error.to(noise.dtype)
            sent_noise[:, 3:] += data.gnss_error_sent.to(noise.dtype)
        data.pose_est = _apply(data.pose, noise)
        data.pose_comm = _apply(data.pose_sent, sent_noise)
        src, dst = data.edge_index.numpy()
        key = np.broadcast_to(np.array([[self.seed, stream, epoch]], np.int64), (len(src), 3))
        pos = data.position.double().numpy()
        dist = np.linalg.norm(pos[src] - pos[dst], axis=1)
        ok = self.delivered(key, np.full(len(src), frame), drones[src], drones[dst], dist)
        ok &= sent >= 0
        ok |= src == dst  # a drone never loses its own observation
        keep = torch.from_numpy(ok)
        data.edge_index = data.edge_index[:, keep]
        if "edge_weight" in data:  # e.g. OverlapGraph's weights: one per kept edge
            data.edge_weight = data.edge_weight[keep]
        for name in ("comm_stream", "frame_period", "pose_sent", "gnss_error_sent"):
            if name in data:
                del data[name]
        return data

    def _args(self) -> str:
        parts = [f"{f}={getattr(self, f)!r}" for f in ("xyz_std", "rpy_std", "xyz_bias", "latency", "latency_ms",
                                                        "drop", "burst", "range_loss", "seed", "position_error")
                 if getattr(self, f) != type(self).__dataclass_fields__[f].default]
        return ", ".join(parts)

    def __repr__(self) -> str:
        return f"CommModel({self._args()})"


def _apply(pose: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """(N, 4, 4) poses with (N, 6) errors [rotation vector (world), offset (m)] applied."""
    from scipy.spatial.transform import Rotation

    T = pose.double().numpy().copy()
    e = noise.double().numpy()
    if np.any(e[:, :3]):
        T[:, :3, :3] = Rotation.from_rotvec(e[:, :3]).as_matrix() @ T[:, :3, :3]
    T[:, :3, 3] += e[:, 3:]
    return torch.from_numpy(T.astype(np.float32))
