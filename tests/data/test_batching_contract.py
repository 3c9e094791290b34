"""collate builds the batch PyG's Batch.from_data_list builds, with public PyG calls only,
and without copying node tensors that are consecutive rows of one buffer; a worker's
Packed batch unpickles to the same batch."""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import torch
from torch_geometric.data import Batch, Data

from swarmgen.data import collate
from swarmgen.data.batching import Packed, SharedPool, arena


def frames(shared_rows: bool):
    g = torch.Generator().manual_seed(0)
    counts = (3, 5, 2)
    x = torch.rand(sum(counts), 2, 4, 4, generator=g)
    out, r0 = [], 0
    for n, e in zip(counts, (4, 7, 1)):
        xs = x[r0:r0 + n] if shared_rows else x[r0:r0 + n].clone()
        out.append(Data(num_nodes=n, x=xs, pose=torch.rand(n, 4, 4, generator=g),
                        edge_index=torch.randint(0, n, (2, e), generator=g), edge_attr=torch.rand(e, 10, generator=g),
                        frame=torch.tensor([len(out)])))
        r0 += n
    return out, x


def same(a, b) -> None:
    assert set(a.keys()) == set(b.keys())
    for k in b.keys():
        if torch.is_tensor(b[k]):
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
        else:
            assert a[k] == b[k], k


def test_collate_equals_from_data_list_and_keeps_the_buffer():
    for shared in (True, False):
        data, x = frames(shared)
        ref = Batch.from_data_list([d.clone() for d in data])
        got = collate(data)
        same(got, ref)
        assert (got.x.data_ptr() == x.data_ptr()) == shared  # rows of one buffer: no copy
        for b in range(3):  # PyG's own readers of the batch give the frames back
            same(got.get_example(b), ref.get_example(b))
        assert [d.num_nodes for d in got.to_data_list()] == [3, 5, 2]


def test_rows_out_of_order_or_with_gaps_are_copied():
    data, x = frames(True)
    swapped = [data[1], data[0], data[2]]
    got = collate(swapped)
    assert got.x.data_ptr() != x.data_ptr()
    same(got, Batch.from_data_list([d.clone() for d in swapped]))


def test_a_packed_batch_unpickles_to_the_same_batch_with_few_storages():
    data, _ = frames(True)
    batch = collate(data)
    packed = Packed(batch)
    storages = {t.untyped_storage().data_ptr() for t in packed.tensors}
    assert len(storages) <= 2  # the buffer (x >= 64 KiB? no: all small here) and the arena
    same(pickle.loads(pickle.dumps(packed)).unpack(), batch)


def test_arena_tensors_are_aligned_views_of_one_storage():
    a, b, c = arena([((3, 5), torch.uint8), ((2, 2), torch.float64), ((7,), torch.int64)], shared=False)
    assert len({t.untyped_storage().data_ptr() for t in (a, b, c)}) == 1
    assert all(t.data_ptr() % 64 == 0 for t in (a, b, c))
    b.fill_(1.5)
    c.fill_(-1)
    assert float(b.sum()) == 6.0 and int(c.sum()) == -7


def test_swarmgen_data_touches_no_private_pyg_attribute():
    pkg = Path(__file__).parents[2] / "swarmgen" / "data"
    for path in pkg.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("_slice_dict", "_inc_dict", "_store", "_num_graphs"):
                raise AssertionError(f"{path.name}:{node.lineno} uses PyG's private {node.attr}")


# --- the workers' shared-memory pool --------------------------------------------------------

class _Buffers(torch.utils.data.Dataset):
    """Frames whose node tensor is a worker's pooled buffer, filled with the frame's index;
    ``where`` records the buffer's address in the worker (to see segments reused)."""

    def __len__(self):
        return 24

    def __getitem__(self, i):
        from swarmgen.data.batching import empty, in_worker

        x = empty((4, 64, 64), torch.float32, in_worker())  # 64 KiB: pooled, not copied
        x.fill_(float(i))
        return Data(num_nodes=4, x=x, where=torch.tensor([x.untyped_storage().data_ptr()]))


def test_a_held_batch_is_never_overwritten_and_a_dropped_one_is_reused():
    from swarmgen.data import SwarmLoader

    loader = SwarmLoader(_Buffers(), batch_size=1, num_workers=2)
    held = list(loader)  # every batch kept: no segment may be refilled under it
    assert [float(b.x.mean()) for b in held] == [float(i) for i in range(24)]
    assert all(bool((b.x == i).all()) for i, b in enumerate(held))
    assert len({(int(b.where), i % 2) for i, b in enumerate(held)}) == 24  # all distinct segments
    del held
    seen = set()
    for i, b in enumerate(loader):  # each batch dropped before the next: segments come back
        assert bool((b.x == i).all())
        seen.add(int(b.where))
        del b
    assert len(seen) < 24
    # the main process keeps each segment it received mapped (a descriptor crosses once)
    assert 0 < len(loader._pools.segments) <= 2 * SharedPool.SLOTS
    assert int(loader._controls[:, 0].count_nonzero()) == 0  # everything released (row 0: lend flags)


def test_a_late_release_of_an_earlier_lend_clears_nothing():
    from swarmgen.data.batching import _release

    control = torch.tensor([7, 9], dtype=torch.int64)  # a worker's lend flags
    _release(control, 0, 6)  # an earlier worker's lend of slot 0
    assert control.tolist() == [7, 9]
    _release(control, 0, 7)
    assert control.tolist() == [0, 9]
