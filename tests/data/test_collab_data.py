"""The data side of the collaboration study: the ``blind`` evaluation scenario (one blind
drone in 8, ``blackout`` at 5, the same drones for every model), ``blackout`` in the
loader (stored and on the fly equal, in a training policy), and the ``ShufflePoses``
control (a seeded derangement of the sent poses; the receiver's own estimate kept;
edge features checked against relative poses computed here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from swarmgen.config import ConfigError
from swarmgen.corrupt import corrupt_view
from swarmgen.data import CommModel, EvalPolicy, SwarmData, SwarmDataset, TrainPolicy
from swarmgen.data import transforms as T
from swarmgen.pipeline.corrupt import corrupt_dataset
from swarmgen.pipeline.render import render_dataset
from tests.data._truths import F, N, config

SEED = 5  # the dataset seed of tests/data/_truths.config


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """6 drones x 8 frames at 48x40 in 2 shards, blackout 5 and 2 stored."""
    out = tmp_path_factory.mktemp("collab") / "d"
    render_dataset(config(), out, progress=False)
    corrupt_dataset(out, ["blackout"], [2, 5], progress=False)
    return out


def clean_views(root) -> list[np.ndarray]:
    ds = SwarmDataset(root, split="all", modalities=("rgb",))
    return [ds[i].rgb.permute(0, 2, 3, 1).numpy().copy() for i in range(len(ds))]


# --- the blind scenario ---------------------------------------------------------------------

@pytest.mark.parametrize("n, blind", [(1, 1), (2, 1), (4, 1), (8, 1), (11, 1), (12, 2), (16, 2), (20, 3), (64, 8)])
def test_blind_count_is_one_in_eight_at_least_one(n, blind):
    assert EvalPolicy.blind_count(n) == blind
    kind, level = EvalPolicy("blind", seed=3).assign(n, frame=9)
    assert int((kind >= 0).sum()) == blind and set(level[kind >= 0]) == {5} and not level[kind < 0].any()


def test_blind_ignores_the_runs_corruptions_and_is_the_same_for_every_model():
    a = EvalPolicy("blind", types=("mb", "sn"), levels=(1, 3), seed=2)
    assert a.types == ("blackout",) and a.levels == (5,)
    b = EvalPolicy("blind", seed=2)
    chosen = []
    for frame in range(40):
        ka, la = a.assign(16, frame, epoch=0, stream=SEED)
        kb, lb = b.assign(16, frame, epoch=7, stream=SEED)          # another model, another epoch
        np.testing.assert_array_equal(ka, kb)
        np.testing.assert_array_equal(la, lb)
        chosen.append(tuple(np.flatnonzero(ka >= 0)))
    assert len(set(chosen)) > 20                                     # a new choice per frame
    other = [tuple(np.flatnonzero(EvalPolicy("blind", seed=3).assign(16, f, 0, SEED)[0] >= 0)) for f in range(40)]
    assert other != chosen                                           # the policy seed chooses


def test_blind_views_are_black_and_the_others_clean(root):
    clean = clean_views(root)
    pol = EvalPolicy("blind", seed=1)
    for variants in ("stored", "on_the_fly"):
        ds = SwarmDataset(root, split="all", modalities=("rgb",), corruption=pol, variants=variants)
        assert ds.corruption_types == ("blackout",)
        for i in range(F):
            s = ds[i]
            rgb = s.rgb.permute(0, 2, 3, 1).numpy()
            blind = s.corruption.numpy() >= 0
            assert blind.sum() == 1 and s.intensity.numpy()[blind].tolist() == [5]
            np.testing.assert_array_equal(blind, pol.assign(N, i, 0, SEED)[0] >= 0)
            assert not rgb[blind].any()
            np.testing.assert_array_equal(rgb[~blind], clean[i][~blind])


def test_blackout_in_a_training_policy_stored_equals_on_the_fly(root):
    pol = TrainPolicy(types=("blackout",), levels=(2,), max_fraction=0.5, seed=4)
    a = SwarmDataset(root, split="all", modalities=("rgb",), corruption=pol, variants="stored")
    b = SwarmDataset(root, split="all", modalities=("rgb",), corruption=pol, variants="on_the_fly")
    clean = clean_views(root)
    hit = 0
    for epoch in (0, 1):
        a.set_epoch(epoch)
        b.set_epoch(epoch)
        for i in range(F):
            x, y = a[i], b[i]
            torch.testing.assert_close(x.rgb, y.rgb, rtol=0, atol=0)
            for d in np.flatnonzero(x.corruption.numpy() >= 0):
                ref = corrupt_view(clean[i][d], "blackout", 2, SEED, i, int(d))[0]
                np.testing.assert_array_equal(x.rgb[d].permute(1, 2, 0).numpy(), ref)
                hit += 1
    assert hit > 0


# --- ShufflePoses ---------------------------------------------------------------------------

def test_derangements_have_no_fixed_point_and_cover_every_derangement():
    rng = np.random.default_rng(0)
    for n in range(2, 12):
        for _ in range(50):
            p = T.derangement(n, rng)
            assert sorted(p.tolist()) == list(range(n)) and not np.any(p == np.arange(n))
    seen = {tuple(T.derangement(4, rng)) for _ in range(400)}
    assert len(seen) == 9                                            # !4 = 9 derangements of 4
    assert T.derangement(1, rng).tolist() == [0] and T.derangement(0, rng).tolist() == []


def frame(n=5, frame_index=3, source=0, seed=0) -> SwarmData:
    rng = np.random.default_rng(seed)
    from scipy.spatial.transform import Rotation

    pose = np.tile(np.eye(4), (n, 1, 1))
    pose[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    pose[:, :3, 3] = rng.normal(0, 20, (n, 3))
    return SwarmData(num_nodes=n, pose=torch.tensor(pose, dtype=torch.float32),
                     position=torch.tensor(pose[:, :3, 3], dtype=torch.float32),
                     frame=torch.tensor([frame_index]), source=torch.tensor([source]))


def test_shuffle_poses_without_a_comm_model():
    s = frame()
    pose = s.pose.clone()
    out = T.ShufflePoses(seed=2)(s)
    perm = T.ShufflePoses(seed=2).permutation(5, 3, 0)
    torch.testing.assert_close(out.pose, pose, rtol=0, atol=0)        # the truth untouched
    torch.testing.assert_close(out.pose_est, pose, rtol=0, atol=0)    # the receivers know their own pose
    torch.testing.assert_close(out.pose_comm, pose[perm], rtol=0, atol=0)
    assert not np.any(perm == np.arange(5))
    for j in range(5):                                               # each sent pose is another drone's
        assert not torch.equal(out.pose_comm[j], pose[j])


def test_shuffle_is_seeded_per_frame_and_dataset():
    t = T.ShufflePoses(seed=1)
    assert np.array_equal(t.permutation(8, 4, 0), T.ShufflePoses(seed=1).permutation(8, 4, 0))
    perms = {tuple(t.permutation(8, f, 0)) for f in range(20)}
    assert len(perms) > 15
    assert any(not np.array_equal(t.permutation(8, f, 0), t.permutation(8, f, 1)) for f in range(5))
    assert any(not np.array_equal(t.permutation(8, f, 0), T.ShufflePoses(seed=2).permutation(8, f, 0))
               for f in range(5))
    with pytest.raises(ConfigError, match="seed"):
        T.ShufflePoses(seed=-1)


def rel_features(own: np.ndarray, sent: np.ndarray, edge_index: np.ndarray) -> np.ndarray:
    """[t, R[:, 0], R[:, 1], |t|] of inv(own[i]) @ sent[j] for every edge j -> i (np.linalg.inv)."""
    rows = []
    for j, i in edge_index.T:
        rel = np.linalg.inv(own[i].astype(np.float64)) @ sent[j].astype(np.float64)
        t = rel[:3, 3]
        rows.append(np.concatenate([t, rel[:3, 0], rel[:3, 1], [np.linalg.norm(t)]]))
    return np.array(rows)


def test_shuffle_after_the_comm_model_in_the_loader(root):
    comm = CommModel(xyz_std=0.5, rpy_std=1.0, latency=1, seed=3)
    plain = SwarmDataset(root, split="all", modalities=("rgb",),
                         transform=T.Compose([T.CompleteGraph(), comm, T.PoseFeatures()]))
    shuf = SwarmDataset(root, split="all", modalities=("rgb",),
                        transform=T.Compose([T.CompleteGraph(), comm, T.ShufflePoses(seed=7), T.PoseFeatures()]))
    for i in range(1, F):
        a, b = plain[i], shuf[i]
        perm = T.ShufflePoses(seed=7).permutation(N, i, 0)
        torch.testing.assert_close(b.pose_est, a.pose_est, rtol=0, atol=0)          # own estimates kept
        torch.testing.assert_close(b.pose_comm, a.pose_comm[perm], rtol=0, atol=0)  # sent poses permuted
        torch.testing.assert_close(b.rgb_comm, a.rgb_comm, rtol=0, atol=0)          # the views are not
        assert torch.equal(b.edge_index, a.edge_index)
        ref = rel_features(a.pose_est.numpy(), a.pose_comm.numpy()[perm], b.edge_index.numpy())
        np.testing.assert_allclose(b.edge_attr.numpy(), ref, atol=2e-3)
        assert not np.allclose(a.edge_attr.numpy(), b.edge_attr.numpy(), atol=1e-2)
