"""The communication model: pose-error statistics, latency delivers frame t - k exactly,
drop rates within sampling error (independent and bursty, range-dependent), edge
features from what drones know, identical draws across workers and paths, new draws
each epoch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch_geometric.data import Batch

from swarmgen.config import ConfigError
from swarmgen.data import (
    CommModel,
    EvalPolicy,
    SwarmDataset,
    SwarmLoader,
    TrainPolicy,
    collate,
    edge_features,
    radius_graph,
)
from swarmgen.data import transforms as T
from swarmgen.data.comm import hash_uniform
from swarmgen.pipeline.render import render_dataset
from tests.data._chain import chain
from tests.data.test_dataset import ALL, F, N, batches_equal, config


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("comm") / "d"
    render_dataset(config(), out, progress=False)
    return out


def test_pose_errors_have_the_configured_statistics():
    m = CommModel(xyz_std=0.3, rpy_std=2.0)
    e = np.concatenate([m.pose_noise(f, f * 0.1, np.arange(16), 16, 0, 7) for f in range(600)])  # 9600 draws
    w, n = e[:, :3], e[:, 3:]
    assert np.all(np.abs(n.mean(0)) < 4 * 0.3 / np.sqrt(len(n)))
    np.testing.assert_allclose(n.std(0), 0.3, rtol=0.05)
    np.testing.assert_allclose(np.degrees(w.std(0)), 2.0, rtol=0.05)
    assert np.all(np.abs(np.degrees(w.mean(0))) < 4 * 2.0 / np.sqrt(len(w)))
    # the bias drifts slowly (a function of time): std over time as configured, tiny change per frame
    b = CommModel(xyz_bias=0.5, bias_period=10.0)
    ts = np.arange(0, 600, 0.05)
    tr = np.stack([b.pose_noise(0, t, [3], 16, 0, 7)[0, 3:] for t in ts[::20]])
    np.testing.assert_allclose(tr.std(0), 0.5, rtol=0.25)
    step = np.abs(np.diff(np.stack([b.pose_noise(0, t, [3], 16, 0, 7)[0, 3:] for t in ts[:50]]), axis=0))
    assert step.max() < 0.05


def test_communicated_poses_are_the_true_ones_with_that_error(root):
    m = CommModel(xyz_std=0.5, rpy_std=3.0, seed=4)
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3, comm=m))
    raw = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3))
    errs, angles = [], []
    for i in range(F):
        s, r = ds[i], raw[i]
        torch.testing.assert_close(s.pose, r.pose)  # the truth stays
        dp = (s.pose_est[:, :3, 3] - s.pose[:, :3, 3]).double().numpy()
        dR = s.pose_est[:, :3, :3].double().numpy() @ np.swapaxes(s.pose[:, :3, :3].double().numpy(), 1, 2)
        errs.append(dp)
        angles.append(Rotation.from_matrix(dR).as_rotvec())
        # no latency: what j sent is its own estimate now
        torch.testing.assert_close(s.pose_comm, s.pose_est)
    errs, angles = np.concatenate(errs), np.concatenate(angles)
    np.testing.assert_allclose(errs.std(0), 0.5, rtol=0.2)
    np.testing.assert_allclose(np.degrees(angles.std(0)), 3.0, rtol=0.2)
    # edge features describe sender j's communicated pose in receiver i's estimate, written out here
    s = ds[5]
    Ti, Tj = s.pose_est.double().numpy(), s.pose_comm.double().numpy()
    for e in range(0, s.edge_index.shape[1], 7):
        j, i = s.edge_index[:, e].tolist()
        rel = np.linalg.inv(Ti[i]) @ Tj[j]
        np.testing.assert_allclose(s.edge_attr[e, :3].numpy(), rel[:3, 3], atol=1e-4)
        np.testing.assert_allclose(s.edge_attr[e, 3:6].numpy(), rel[:3, 0], atol=1e-5)
        np.testing.assert_allclose(s.edge_attr[e, 6:9].numpy(), rel[:3, 1], atol=1e-5)
    # a perfect link gives today's features
    perfect = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3, comm=CommModel()))[5]
    np.testing.assert_allclose(perfect.edge_attr.numpy(), edge_features(perfect.pose.double().numpy(),
                                                                        perfect.edge_index.numpy()), atol=1e-5)


@pytest.mark.parametrize("k", [1, 3])
def test_latency_delivers_exactly_the_observation_of_frame_t_minus_k(root, k):
    pol = TrainPolicy(seed=5)
    ds = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), transform=chain(threshold=1e3, comm=CommModel(latency=k), dtype="uint8"))
    plain = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), transform=chain(threshold=1e3, dtype="uint8"))
    est = SwarmDataset(root, split="all", modalities=("rgb",), transform=chain(threshold=1e3, comm=CommModel(xyz_std=0.2), dtype="uint8"))
    noisy = SwarmDataset(root, split="all", modalities=("rgb",), transform=chain(threshold=1e3, comm=CommModel(xyz_std=0.2, latency=k), dtype="uint8"))
    for t in (k, k + 4, F - 1):
        s = ds[t]
        assert int(s.comm_frame) == t - k
        torch.testing.assert_close(s.rgb_comm, plain[t - k].rgb, rtol=0, atol=0)  # corrupted as frame t-k was
        torch.testing.assert_close(s.rgb, plain[t].rgb, rtol=0, atol=0)            # own view: now
        torch.testing.assert_close(noisy[t].pose_comm, est[t - k].pose_est)        # the pose it had then
        torch.testing.assert_close(noisy[t].pose_est, est[t].pose_est)
        assert s.edge_index.shape[1] == N * (N - 1)
    # before anything was sent: no neighbour edges, own views kept
    for t in range(k):
        s = ds[t]
        assert int(s.comm_frame) == -1 and s.edge_index.shape[1] == 0
    loops = SwarmDataset(root, split="all", modalities=("rgb",), transform=chain(threshold=1e3, self_loops=True, comm=CommModel(latency=k)))[0]
    assert loops.edge_index.shape[1] == N and bool((loops.edge_index[0] == loops.edge_index[1]).all())


def test_latency_in_milliseconds_is_rounded_at_the_frame_rate(root):
    # the test flight: 24 frames over 30 s -> 1.25 s per frame
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(comm=CommModel(latency_ms=2600.0)))
    assert int(ds[10].comm_frame) == 8


def count_edges(ds, epochs=(0,)):
    kept = total = 0
    for e in epochs:
        ds.set_epoch(e)
        for i in range(len(ds)):
            kept += ds[i].edge_index.shape[1]
            total += N * (N - 1)
    return kept, total


@pytest.mark.parametrize("burst", [None, 4])
def test_drop_rate_matches_within_sampling_error(root, burst):
    p = 0.3
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3, comm=CommModel(drop=p, burst=burst, seed=1)))
    kept, total = count_edges(ds, epochs=range(6))
    rate = 1 - kept / total
    # bursts correlate losses over 4 frames: fewer independent draws
    sigma = np.sqrt(p * (1 - p) / (total / (burst or 1)))
    assert abs(rate - p) < 4 * sigma, (rate, sigma)
    if burst:  # a lost link stays lost for runs of frames: consecutive frames agree more often than chance
        same = diff = 0
        for i in range(F - 1):
            a = {tuple(x) for x in ds[i].edge_index.T.tolist()}
            b = {tuple(x) for x in ds[i + 1].edge_index.T.tolist()}
            allp = {(j, k) for j in range(N) for k in range(N) if j != k}
            same += sum((e in a) == (e in b) for e in allp)
            diff += sum((e in a) != (e in b) for e in allp)
        assert diff / (same + diff) < 2 * p * (1 - p) * 0.6


def test_range_loss_drops_far_links_more(root):
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3, comm=CommModel(range_loss=(12.0, 1.0))))
    raw = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=1e3))
    near = far = near_kept = far_kept = 0
    for i in range(F):
        s, r = ds[i], raw[i]
        kept = {tuple(x) for x in s.edge_index.T.tolist()}
        pos = r.position.double().numpy()
        for j, k in r.edge_index.T.tolist():
            d = np.linalg.norm(pos[j] - pos[k])
            if d < 9:
                near += 1
                near_kept += (j, k) in kept
            elif d > 15:
                far += 1
                far_kept += (j, k) in kept
    assert near and far
    assert near_kept / near > 0.9 and far_kept / far < 0.1


def test_draws_are_pure_functions_equal_across_paths_and_workers_and_new_each_epoch(root):
    m = CommModel(xyz_std=0.2, rpy_std=0.5, drop=0.25, latency=1)
    ds = SwarmDataset(root, split="all", corruption=TrainPolicy(seed=2), modalities=ALL, transform=chain(threshold=20.0, comm=m, dtype="uint8"))
    idx = [7, 2, 19, 11]
    got = collate(ds.__getitems__(idx))
    ref = Batch.from_data_list([ds[i] for i in idx])
    batches_equal(got, ref)
    for b in range(len(idx)):
        batches_equal(got.get_example(b), ref.get_example(b))
    a = list(SwarmLoader(ds, batch_size=4, num_workers=0))
    b = list(SwarmLoader(ds, batch_size=4, num_workers=2))
    for x, y in zip(a, b):
        batches_equal(x, y)
    e0 = [ds[i].edge_index for i in range(F)]
    ds.set_epoch(1)
    e1 = [ds[i].edge_index for i in range(F)]
    assert any(x.shape != y.shape or not torch.equal(x, y) for x, y in zip(e0, e1))
    ds.set_epoch(0)
    for i in range(F):
        torch.testing.assert_close(ds[i].edge_index, e0[i])
    # a drone subset sees the same link decisions and errors for the drones it keeps
    sub = SwarmDataset(root, split="all", drones=[1, 3, 4], modalities=("segmentation",), transform=chain(threshold=20.0, comm=m))
    full = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=20.0, comm=m))
    for i in (3, 9):
        s, f = sub[i], full[i]
        torch.testing.assert_close(s.pose_est, f.pose_est[[1, 3, 4]])
        fe = {tuple(x) for x in f.edge_index.T.tolist()}
        ids = [1, 3, 4]
        for j, k in s.edge_index.T.tolist():
            assert (ids[j], ids[k]) in fe
        pos = f.position.double().numpy()[ids]
        for j, k in radius_graph(pos, 20.0).T.tolist():
            assert ((j, k) in {tuple(x) for x in s.edge_index.T.tolist()}) == ((ids[j], ids[k]) in fe)


def test_the_hash_is_uniform_and_keyed():
    u = hash_uniform(np.arange(200_000), 5)
    assert 0 <= u.min() and u.max() < 1
    assert abs(u.mean() - 0.5) < 0.003 and abs(u.std() - np.sqrt(1 / 12)) < 0.003
    assert not np.array_equal(hash_uniform(np.arange(10), 5), hash_uniform(np.arange(10), 6))
    np.testing.assert_array_equal(hash_uniform(np.arange(10), 5), hash_uniform(np.arange(10), 5))


def test_bad_settings_and_places_are_errors(root):
    for kw in (dict(xyz_std=-1), dict(drop=1.5), dict(latency=-1), dict(latency=1, latency_ms=10.0),
               dict(burst=0), dict(range_loss=(10.0, 0.0)), dict(rpy_std=float("nan"))):
        with pytest.raises(ConfigError, match="CommModel"):
            CommModel(**kw)
    with pytest.raises(ConfigError, match="put a graph transform"):
        SwarmDataset(root, split="all", transform=T.Compose([CommModel(), T.PoseFeatures()]))[0]
    with pytest.raises(ConfigError, match="'lossy' is not callable"):
        SwarmDataset(root, split="all", transform=chain(comm="lossy"))
    text = repr(SwarmDataset(root, split="all", corruption=EvalPolicy("partial"), transform=chain(comm=CommModel(drop=0.5))))
    assert "CommModel(drop=0.5)" in text
