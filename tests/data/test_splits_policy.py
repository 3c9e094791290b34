"""Leak-free block splits and the corruption policies (pure functions; the
dataset-level checks of both live in test_dataset.py)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

from swarmgen.config import ConfigError
from swarmgen.data import EvalPolicy, TrainPolicy, block_splits

CASES = [(1400, 50, 2), (1000, 50, 2), (5000, 50, 3), (3000, 25, 1), (437, 20, 1), (24, 4, 1), (60, 5, 2)]


@pytest.mark.parametrize("n,block,gap", CASES)
def test_no_frame_nor_its_neighbours_in_two_splits(n, block, gap):
    s = block_splits(n, block=block, gap=gap)
    assert sorted(s) == ["test", "train", "val"]
    label = np.full(n, -1)
    for k, name in enumerate(("train", "val", "test")):
        f = s[name]
        assert f.dtype.kind == "i" and np.all(np.diff(f) > 0) and (f.size == 0 or (f[0] >= 0 and f[-1] < n))
        assert np.all(label[f] == -1), f"{name} overlaps another split"
        label[f] = k
    # no frame has a neighbour f-1 / f+1 (nor anything within 2*gap) in another split
    kept = np.flatnonzero(label >= 0)
    for a, b in zip(kept[:-1], kept[1:]):
        if label[a] != label[b]:
            assert b - a >= 2 * gap + 1 >= 3, (a, b)
    for f in kept:
        for nb in (f - 1, f + 1):
            if 0 <= nb < n and label[nb] >= 0:
                assert label[nb] == label[f]
    # only the gaps are dropped: each run of dropped frames is exactly 2*gap long and
    # sits between kept frames of two different splits (blocks here are > 2*gap long)
    dropped = label < 0
    edges = np.flatnonzero(np.diff(np.r_[0, dropped.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        assert stop - start == 2 * gap and start > 0 and stop < n, (start, stop)
        assert label[start - 1] != label[stop]
    changes = int(np.sum(label[kept][1:] != label[kept][:-1]))
    assert dropped.sum() == 2 * gap * changes
    assert kept.size >= n * 0.6


@pytest.mark.parametrize("n,block,gap", [(1400, 50, 2), (1000, 50, 2), (5000, 50, 3), (3000, 25, 1)])
def test_fractions_close_to_75_15_10(n, block, gap):
    s = block_splits(n, block=block, gap=gap)
    total = sum(len(v) for v in s.values())
    for name, want in (("train", 0.75), ("val", 0.15), ("test", 0.10)):
        assert abs(len(s[name]) / total - want) < 0.02, (name, len(s[name]) / total)
    # frames come in contiguous blocks, not scattered (a random frame split would leak)
    runs = 1 + int(np.sum(np.diff(s["val"]) > 1))
    assert runs <= -(-n // block) * 0.25


def test_splits_are_deterministic_and_overridable():
    a = block_splits(1400)
    b = block_splits(1400)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = block_splits(1400, seed=1)
    assert any(not np.array_equal(a[k], c[k]) for k in a)
    d = block_splits(1400, fractions=(0.5, 0.5, 0.0), block=100, gap=3)
    assert d["test"].size == 0 and abs(d["train"].size - d["val"].size) <= 100
    # deterministic across processes (no hash randomisation, no global RNG)
    code = ("from swarmgen.data.splits import block_splits; import sys; "
            "sys.stdout.write(','.join(map(str, block_splits(1400)['val'])))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out == ",".join(map(str, a["val"]))
    with pytest.raises(ValueError):
        block_splits(100, fractions=(0.5, 0.2, 0.2))


@pytest.mark.parametrize("n", [4, 6, 16])
def test_train_policy_corrupts_0_to_50_percent_with_types_and_levels_from_the_sets(n):
    pol = TrainPolicy(types=("mb", "mb+sn"), levels=(1, 3, 5), seed=5)
    counts = Counter()
    kinds, levels = Counter(), Counter()
    for frame in range(3000):
        kind, level = pol.assign(n, frame, epoch=0)
        assert kind.shape == level.shape == (n,) and kind.dtype == level.dtype == np.int64
        np.testing.assert_array_equal(kind == -1, level == 0)
        m = int((kind >= 0).sum())
        assert 0 <= m <= n // 2
        counts[m] += 1
        kinds.update(kind[kind >= 0].tolist())
        levels.update(level[level > 0].tolist())
    # the number corrupted is uniform over 0..floor(n/2): every value appears about equally
    assert sorted(counts) == list(range(n // 2 + 1))
    expect = 3000 / (n // 2 + 1)
    assert all(abs(c - expect) < 0.2 * expect for c in counts.values()), counts
    assert set(kinds) == {0, 1} and set(levels) == {1, 3, 5}
    tot = sum(kinds.values())
    assert all(abs(c / tot - 1 / 2) < 0.05 for c in kinds.values())
    tot = sum(levels.values())
    assert all(abs(c / tot - 1 / 3) < 0.05 for c in levels.values())
    # which drones: every drone is hit about equally often
    hits = np.zeros(n)
    for frame in range(3000):
        hits += pol.assign(n, frame, 0)[0] >= 0
    assert hits.min() > 0.7 * hits.mean()


def test_train_policy_changes_with_epoch_and_is_reproducible():
    pol = TrainPolicy(seed=1)
    n = 16
    same = sum(np.array_equal(pol.assign(n, f, 0)[0], pol.assign(n, f, 1)[0]) for f in range(200))
    assert same < 30, "epochs should draw new corruptions"
    rerun = TrainPolicy(seed=1)
    for f in range(0, 200, 7):
        for e in (0, 1, 5):
            for a, b in zip(pol.assign(n, f, e), rerun.assign(n, f, e)):
                np.testing.assert_array_equal(a, b)
    other = TrainPolicy(seed=2)
    assert sum(np.array_equal(pol.assign(n, f, 0)[0], other.assign(n, f, 0)[0]) for f in range(200)) < 30
    # frames differ from each other within an epoch
    assert len({pol.assign(n, f, 0)[0].tobytes() for f in range(100)}) > 80
    # and across processes
    code = ("from swarmgen.data import TrainPolicy; import sys; k, l = TrainPolicy(seed=1).assign(16, 37, 3); "
            "sys.stdout.write(repr((k.tolist(), l.tolist())))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    k, lab = pol.assign(16, 37, 3)
    assert out == repr((k.tolist(), lab.tolist()))


@pytest.mark.parametrize("n", [3, 4, 6, 16])
def test_eval_policy_scenarios(n):
    none, part, full = (EvalPolicy(s, seed=4) for s in ("none", "partial", "full"))
    chosen = set()
    for frame in range(300):
        k0, l0 = none.assign(n, frame)
        assert np.all(k0 == -1) and np.all(l0 == 0)
        kp, lp = part.assign(n, frame)
        assert int((kp >= 0).sum()) == round(n / 3)
        np.testing.assert_array_equal(kp == -1, lp == 0)
        assert set(lp[lp > 0].tolist()) <= {1, 3, 5} and set(kp[kp >= 0].tolist()) <= {0, 1}
        chosen.add(tuple(np.flatnonzero(kp >= 0)))
        kf, lf = full.assign(n, frame)
        assert np.all(kf >= 0) and np.all(np.isin(lf, [1, 3, 5]))
        # fixed: independent of the epoch and of the policy object
        for e in (1, 7):
            np.testing.assert_array_equal(part.assign(n, frame, e)[0], kp)
            np.testing.assert_array_equal(full.assign(n, frame, e)[1], lf)
        np.testing.assert_array_equal(EvalPolicy("partial", seed=4).assign(n, frame)[1], lp)
    assert len(chosen) > 1, "the partial set should vary across frames (seeded per frame)"


def test_eval_policy_fraction_and_bad_scenario():
    assert int((EvalPolicy("partial", fraction=0.5).assign(16, 3)[0] >= 0).sum()) == 8
    with pytest.raises(ConfigError, match="scenario"):
        EvalPolicy("most")
