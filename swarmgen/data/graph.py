"""Communication graphs of a swarm and relative-pose edge features (pure NumPy).

Edges follow PyTorch Geometric's ``source_to_target`` flow: column e of
``edge_index`` is ``(j, i)`` = a message from drone j (source) to drone i (target).
The edge feature describes the SOURCE in the TARGET's camera frame (OpenCV axes:
x right, y down, z forward), i.e. ``T_ij = inv(world_from_camera_i) @ world_from_camera_j``:

    edge_attr[e] = [t_ij (3, metres), r1 (3), r2 (3), |t_ij| (1)]     (10 floats)

where r1, r2 are the first two columns of R_ij (the continuous 6D rotation
representation of Zhou et al., CVPR 2019; R_ij = [r1, r2, r1 x r2]).  Unlike world-frame
differences or Euler-angle differences this is invariant to where the swarm is and
how it is turned, and has no angle wrap-around.

The view-overlap graph (:func:`overlap_graph`) uses the same convention: the stored
``overlap[i, j]`` is the fraction of drone i's valid pixels whose surface point drone j
sees, i.e. how much of i's view j can tell i about, so it is indexed [target, source]
like :func:`dense_mask`, and edge j -> i exists when ``overlap[i, j] >= threshold``
with weight ``overlap[i, j]`` (:func:`overlap_weights`).
"""

from __future__ import annotations

import numpy as np

EDGE_DIM = 10


def relative_poses(world_from_camera: np.ndarray, src: np.ndarray, dst: np.ndarray,
                   sender_poses: np.ndarray | None = None) -> np.ndarray:
    """Pose of each source camera in its target camera's frame.

    world_from_camera : (N, 4, 4) float64, the targets' poses
    src, dst          : (E,) int drone indices
    sender_poses      : (N, 4, 4) the sources' poses when they differ from the targets'
                        (what each drone communicated, swarmgen.data.CommModel); None = the same
    Returns (E, 4, 4) float64: inv(T[dst]) @ S[src].
    """
    T = np.asarray(world_from_camera, np.float64)
    S = T if sender_poses is None else np.asarray(sender_poses, np.float64)
    Rd, td = T[dst, :3, :3], T[dst, :3, 3]
    out = np.zeros((len(src), 4, 4))
    out[:, :3, :3] = np.swapaxes(Rd, 1, 2) @ S[src, :3, :3]
    out[:, :3, 3] = np.einsum("eji,ej->ei", Rd, S[src, :3, 3] - td)
    out[:, 3, 3] = 1.0
    return out


def edge_features(world_from_camera: np.ndarray, edge_index: np.ndarray,
                  sender_poses: np.ndarray | None = None) -> np.ndarray:
    """(E, EDGE_DIM) float32 features of ``edge_index`` (2, E) (see module doc);
    ``sender_poses`` as in :func:`relative_poses`."""
    rel = relative_poses(world_from_camera, edge_index[0], edge_index[1], sender_poses)
    t = rel[:, :3, 3]
    return np.concatenate([t, rel[:, :3, 0], rel[:, :3, 1], np.linalg.norm(t, axis=1, keepdims=True)],
                          axis=1).astype(np.float32)


def radius_graph(positions: np.ndarray, threshold: float, self_loops: bool = False) -> np.ndarray:
    """Directed edges j -> i for every pair within ``threshold`` metres (inf = complete).

    positions : (N, 3) metres.  Returns edge_index (2, E) int64, sorted by target
    then source.
    """
    p = np.asarray(positions, np.float64)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)  # d[i, j]
    adj = d <= threshold
    if not self_loops:
        np.fill_diagonal(adj, False)
    else:
        np.fill_diagonal(adj, True)
    i, j = np.nonzero(adj)
    return np.stack([j, i]).astype(np.int64)


def knn_graph(positions: np.ndarray, k: int, self_loops: bool = False) -> np.ndarray:
    """Each drone i receives from its k nearest other drones (ties broken by index)."""
    p = np.asarray(positions, np.float64)
    n = len(p)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    k = min(k, n - 1)
    nbr = np.argsort(d, axis=1, kind="stable")[:, :k]  # (N, k) sources of each target
    i = np.repeat(np.arange(n), k)
    j = nbr.ravel()
    if self_loops:
        i, j = np.concatenate([i, np.arange(n)]), np.concatenate([j, np.arange(n)])
    order = np.lexsort((j, i))
    return np.stack([j[order], i[order]]).astype(np.int64)


def overlap_graph(overlap: np.ndarray, threshold: float, self_loops: bool = False) -> np.ndarray:
    """Directed edges j -> i where drone j sees at least ``threshold`` of drone i's view.

    overlap   : (N, N) fractions in [0, 1], ``overlap[i, j]`` = share of i's valid
                pixels that j sees (the shard's ``overlap`` of one frame; diagonal 1)
    threshold : fraction in [0, 1]; an edge needs ``overlap[i, j] >= threshold``
    Returns edge_index (2, E) int64, sorted by target then source (as :func:`radius_graph`).
    """
    adj = np.asarray(overlap, np.float64) >= threshold
    np.fill_diagonal(adj, bool(self_loops))
    i, j = np.nonzero(adj)
    return np.stack([j, i]).astype(np.int64)


def overlap_weights(overlap: np.ndarray, edge_index: np.ndarray) -> np.ndarray:
    """(E,) float32 weight of each edge j -> i of ``edge_index`` (2, E): ``overlap[i, j]``,
    the fraction of the target's valid pixels that the source sees."""
    ei = np.asarray(edge_index, np.int64)
    return np.asarray(overlap, np.float32)[ei[1], ei[0]]


def dense_mask(edge_index: np.ndarray, n: int) -> np.ndarray:
    """(N, N) bool: mask[i, j] is True when j sends to i (attention of i over j)."""
    m = np.zeros((n, n), bool)
    m[edge_index[1], edge_index[0]] = True
    return m
