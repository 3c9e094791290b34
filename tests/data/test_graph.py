"""Swarm graphs on hand-placed drones: threshold / kNN edges, relative pose in the
target's camera frame (checked by moving a point), rigid-motion invariance, and
PyG batching offsets with the dense attention mask."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch_geometric.data import Batch, Data
from torch_geometric.loader import DataLoader

from swarmgen.data import EDGE_DIM, attention_mask, dense_mask, edge_features, knn_graph, radius_graph
from tests.data._batching import assert_block_diagonal

# Five drones at integer coordinates: pair distances are exact (3-4-5 triangles), so
# a pair lying exactly on a threshold (25 m) is decided without rounding.
HAND = np.array([
    [0.0, 0.0, 0.0],
    [15.0, 20.0, 0.0],   # 25 m from drone 0 (exactly the threshold 25)
    [6.0, 8.0, 0.0],     # 10 m from 0, 15 m from 1
    [0.0, 0.0, 48.0],    # 48 m from 0
    [-30.0, -40.0, 0.0],  # 50 m from 0 (exactly the threshold 50), 60 m from 2
])


def brute_pairs(p, thr, self_loops=False):
    """{(j, i)}: j sends to i when |p_i - p_j| <= thr (independent double loop)."""
    out = set()
    for i, j in itertools.product(range(len(p)), repeat=2):
        if i == j:
            if self_loops:
                out.add((j, i))
            continue
        if np.sqrt(sum((a - b) ** 2 for a, b in zip(p[i], p[j]))) <= thr:
            out.add((j, i))
    return out


def pairs(ei):
    return {(int(a), int(b)) for a, b in ei.T}


def random_poses(n, rng):
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    T[:, :3, 3] = rng.uniform(-40, 40, (n, 3))
    return T


@pytest.mark.parametrize("thr", [12.0, 25.0, 50.0, np.inf])
def test_radius_graph_is_exactly_the_pairs_within_the_threshold(thr):
    ei = radius_graph(HAND, thr)
    assert ei.dtype == np.int64 and ei.shape[0] == 2
    assert ei.shape[1] == len(pairs(ei)), "duplicate edges"
    assert pairs(ei) == brute_pairs(HAND, thr)
    assert not np.any(ei[0] == ei[1]), "self loops without self_loops=True"
    # documented order: sorted by target, then source
    assert list(map(tuple, ei.T[:, ::-1])) == sorted(map(tuple, ei.T[:, ::-1]))


def test_radius_graph_hand_checked_edges():
    # spelled out, not brute-forced: 0-2 (10 m) only at 12 m; 0-1 exactly 25 m is in at 25
    assert pairs(radius_graph(HAND, 12.0)) == {(0, 2), (2, 0)}
    assert pairs(radius_graph(HAND, 25.0)) == {(0, 2), (2, 0), (0, 1), (1, 0), (1, 2), (2, 1)}
    assert (0, 1) not in pairs(radius_graph(HAND, 24.999))
    assert len(pairs(radius_graph(HAND, np.inf))) == 5 * 4  # fully connected, directed


def test_self_loops_only_when_asked():
    for thr in (12.0, np.inf):
        ei = radius_graph(HAND, thr, self_loops=True)
        assert pairs(ei) == brute_pairs(HAND, thr, self_loops=True)
        assert np.sum(ei[0] == ei[1]) == len(HAND)  # each drone exactly once
    ek = knn_graph(HAND, 2, self_loops=True)
    assert np.sum(ek[0] == ek[1]) == len(HAND)
    assert not np.any(knn_graph(HAND, 2)[0] == knn_graph(HAND, 2)[1])


@pytest.mark.parametrize("k", [1, 2, 3, 4, 9])
def test_knn_picks_the_k_nearest_senders_of_each_drone(k):
    rng = np.random.default_rng(k)
    p = rng.uniform(-50, 50, (9, 3))  # distinct distances almost surely
    ei = knn_graph(p, k)
    kk = min(k, len(p) - 1)
    assert ei.shape == (2, len(p) * kk)
    for i in range(len(p)):
        d = [(np.linalg.norm(p[i] - p[j]), j) for j in range(len(p)) if j != i]
        want = {j for _, j in sorted(d)[:kk]}
        assert set(ei[0, ei[1] == i].tolist()) == want, i


def test_knn_on_a_line_and_ties_broken_by_index():
    line = np.array([[0, 0, 0], [1, 0, 0], [3, 0, 0], [7, 0, 0], [15, 0, 0]], float)
    ei = knn_graph(line, 2)
    got = {i: sorted(ei[0, ei[1] == i].tolist()) for i in range(5)}
    assert got == {0: [1, 2], 1: [0, 2], 2: [0, 1], 3: [1, 2], 4: [2, 3]}
    # drone 0 between 1 and 2 at equal distance, 3 farther: k=1 picks the lower index
    tie = np.array([[0, 0, 0], [-2, 0, 0], [0, 2, 0], [0, 0, 5]], float)
    assert knn_graph(tie, 1)[0, 0] == 1


def test_edge_attr_of_a_hand_made_pair_is_the_source_in_the_target_camera_frame():
    # camera i at the origin looking along world +x (OpenCV: z forward, x right, y down)
    Ri = np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float)  # columns: its x, y, z in world
    assert np.allclose(Ri @ [0, 0, 1], [1, 0, 0]) and np.isclose(np.linalg.det(Ri), 1)
    Ti = np.eye(4)
    Ti[:3, :3] = Ri
    Tj = np.eye(4)
    Tj[:3, 3] = [10, 0, 0]       # 10 m ahead of i, world-aligned
    T = np.stack([Ti, Tj])
    ei = np.array([[1], [0]])    # j=1 sends to i=0
    a = edge_features(T, ei)[0]
    assert a.shape == (EDGE_DIM,) and a.dtype == np.float32
    np.testing.assert_allclose(a[:3], [0, 0, 10], atol=1e-6)  # straight ahead of i
    np.testing.assert_allclose(a[9], 10, atol=1e-6)
    R = np.column_stack([a[3:6], a[6:9], np.cross(a[3:6], a[6:9])])
    np.testing.assert_allclose(R, Ri.T, atol=1e-6)
    # the reverse edge: i seen from j is 10 m behind it (world -x = j's -x axis)
    b = edge_features(T, np.array([[0], [1]]))[0]
    np.testing.assert_allclose(b[:3], [-10, 0, 0], atol=1e-6)


def test_edge_attr_maps_points_like_inv_Ti_Tj():
    rng = np.random.default_rng(7)
    T = random_poses(7, rng)
    ei = radius_graph(T[:, :3, 3], np.inf, self_loops=True)
    attr = edge_features(T, ei).astype(np.float64)
    assert attr.shape == (ei.shape[1], EDGE_DIM)
    pts = rng.uniform(-20, 20, (5, 3))  # points in the source camera's frame
    for (j, i), a in zip(ei.T, attr):
        t, r1, r2 = a[:3], a[3:6], a[6:9]
        R = np.column_stack([r1, r2, np.cross(r1, r2)])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-5)
        assert np.linalg.det(R) == pytest.approx(1, abs=1e-5)
        ref = (np.linalg.inv(T[i]) @ T[j] @ np.c_[pts, np.ones(5)].T).T[:, :3]
        np.testing.assert_allclose(pts @ R.T + t, ref, atol=1e-3, err_msg=f"edge {j}->{i}")
        assert a[9] == pytest.approx(np.linalg.norm(T[i][:3, 3] - T[j][:3, 3]), abs=1e-4)
        if i == j:
            np.testing.assert_allclose(a[:9], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-6)


def test_edge_attr_and_graph_are_invariant_to_a_rigid_motion_of_the_swarm():
    rng = np.random.default_rng(3)
    T = random_poses(8, rng)
    G = random_poses(1, rng)[0]
    G[:3, 3] = [500.0, -300.0, 80.0]
    T2 = G @ T
    for ei in (radius_graph(T[:, :3, 3], 40.0), knn_graph(T[:, :3, 3], 3)):
        assert ei.shape[1] > 0
        np.testing.assert_allclose(edge_features(T2, ei), edge_features(T, ei), atol=1e-4)
        # a naive world-frame difference would change: the motion is not trivial
        assert not np.allclose(T2[ei[0], :3, 3] - T2[ei[1], :3, 3], T[ei[0], :3, 3] - T[ei[1], :3, 3], atol=1)
    np.testing.assert_array_equal(radius_graph(T2[:, :3, 3], 40.0), radius_graph(T[:, :3, 3], 40.0))
    np.testing.assert_array_equal(knn_graph(T2[:, :3, 3], 3), knn_graph(T[:, :3, 3], 3))


def test_dense_mask_is_receiver_by_sender():
    ei = knn_graph(HAND, 1)  # asymmetric
    m = dense_mask(ei, 5)
    assert m.dtype == bool and m.sum() == ei.shape[1]
    for i, j in itertools.product(range(5), repeat=2):
        assert m[i, j] == ((j, i) in pairs(ei))


def _data(rng, n, thr):
    T = random_poses(n, rng)
    ei = radius_graph(T[:, :3, 3], thr)
    return Data(num_nodes=n, pose=torch.from_numpy(T), position=torch.from_numpy(T[:, :3, 3]),
                edge_index=torch.from_numpy(ei), edge_attr=torch.from_numpy(edge_features(T, ei)),
                frame=torch.tensor([int(rng.integers(1000))]))


@pytest.mark.parametrize("use_loader", [False, True])
def test_batching_offsets_edges_by_b_times_n_and_mask_matches(use_loader):
    rng = np.random.default_rng(11)
    n = 6
    samples = [_data(rng, n, thr) for thr in (40.0, 0.01, 70.0, np.inf, 25.0)]  # one with no edges
    assert samples[1].edge_index.shape[1] == 0
    if use_loader:
        batches = list(DataLoader(samples, batch_size=5, shuffle=False))
        assert len(batches) == 1
        batch = batches[0]
    else:
        batch = Batch.from_data_list(samples)
    assert batch.num_graphs == 5 and batch.num_nodes == 5 * n
    np.testing.assert_array_equal(batch.batch.numpy(), np.repeat(np.arange(5), n))
    assert_block_diagonal(batch, samples, n, keys=("edge_attr", "pose"))
    assert not attention_mask(batch)[1].any()  # the sample with no edges
