"""preview draws the optional truths a dataset holds (normals, forward flow, co-visibility
count) as extra rows; the flow colours are torchvision's reference colour wheel."""

from __future__ import annotations

import numpy as np

from swarmgen.store import load_manifest, read_shard
from swarmgen.tools.palette import colorize_count, colorize_flow, colorize_normals
from swarmgen.tools.preview import contact_sheet, preview
from swarmgen.tools.sheet import fit_tile
from swarmgen.tools.views import read_frame
from tests.support import requires_module
from tests.tools.test_pictures import png, tile
from tests.tools.test_verify_truths import DRONES, FPS, truths_dataset  # noqa: F401  (fixture)


def test_flow_colours_equal_torchvision():
    torch = requires_module("torch", "the data extra: pip install 'swarmgen[data]'")
    from torchvision.utils import flow_to_image

    rng = np.random.default_rng(0)
    flow = (rng.normal(size=(2, 40, 50, 2)) * 3).astype(np.float32)
    for f in flow:
        ref = flow_to_image(torch.from_numpy(f).permute(2, 0, 1)).permute(1, 2, 0).numpy()
        assert np.array_equal(colorize_flow(f), ref)
    # hand value: flow to the right at full length is the wheel's first colour, red
    right = colorize_flow(np.array([[[1.0, 0.0]]]), 1.0)
    assert right[0, 0].tolist() == [255, 0, 0]


def test_normals_and_count_colours():
    n = np.array([[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    assert colorize_normals(n)[0].tolist() == [[128, 128, 0], [255, 128, 128], [255, 255, 255]]
    c = colorize_count(np.array([[0, 3]]), 3, invalid=np.array([[False, True]]))
    assert c[0, 1].tolist() == [255, 255, 255]


def test_preview_rows_are_the_stored_truths(truths_dataset, tmp_path):  # noqa: F811
    frame = 1
    path = preview(truths_dataset, frame, out=tmp_path / "p.png")
    img = png(path)
    views = read_frame(truths_dataset, frame)
    sheet = contact_sheet(views)
    assert sheet.n_rows == 6 and img.shape == (sheet.height, sheet.width, 3)
    m = load_manifest(truths_dataset)
    d = read_shard(truths_dataset / m.shards[0]["file"], frames=[frame])
    normals, flow = d.extras["normals"][0], d.extras["flow_forward"][0]
    valid = d.extras["flow_valid"][0, ..., 0] == 7
    top = float(np.linalg.norm(np.where(valid[..., None], flow, 0), axis=-1).max())
    bits = d.extras["covisibility"][0]
    count = sum((bits >> j) & 1 for j in range(DRONES))
    for k in range(DRONES):
        assert np.array_equal(tile(img, sheet, 3, k), fit_tile(colorize_normals(normals[k]), sheet.tile))
        want = colorize_flow(np.where(valid[k][..., None], flow[k], 0), top, invalid=~valid[k])
        assert np.array_equal(tile(img, sheet, 4, k), fit_tile(want, sheet.tile))
        want = colorize_count(count[k], DRONES - 1, invalid=d.depth[0, k] <= 0)
        assert np.array_equal(tile(img, sheet, 5, k), fit_tile(want, sheet.tile))
    texts = [t.get_text() for t in sheet.fig.texts]
    assert "normals" in texts and any(t.startswith("flow to t+1") for t in texts)
    assert top > 0 and valid.mean() > 0.5
