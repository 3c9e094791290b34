"""`swarmgen plot overlap DIR`: the (N, N) matrix drawn is the overlap of the stored
depth and poses (visibility.covisibility, itself tested against a ray cast in
tests/render/test_covisibility.py), the graph draws exactly the pairs over the
threshold, and bad options are one-line errors."""

from __future__ import annotations

import numpy as np
from PIL import Image

from swarmgen.render.truth import covisibility
from swarmgen.tools.plots.overlap import overlap_figure
from swarmgen.tools.views import read_frame
from tests.cli.test_tools_cli import run
from tests.tools import _data

dataset = _data.dataset


def test_plot_overlap_writes_the_stored_frames_overlap(dataset, tmp_path, capsys):
    out = tmp_path / "ov.png"
    rc, printed, err = run(capsys, "plot", "overlap", dataset, "--frame", "3", "--out", out)
    assert rc == 0, err
    assert printed.strip() == str(out) and Image.open(out).size[0] > 500
    fv = read_frame(dataset, 3)
    _, ov = covisibility(fv.depth, fv.world_from_camera, fv.K, with_bits=False)
    assert ov.shape == (fv.n_drones, fv.n_drones) and np.all((ov >= 0) & (ov <= 1))
    fig = overlap_figure(ov, fv.position, threshold=0.4)
    matrix = [a for ax in fig.axes for a in ax.get_images() if a.get_gid() == "matrix"][0]
    np.testing.assert_array_equal(np.asarray(matrix.get_array()), ov)
    edges = [c for ax in fig.axes for c in ax.collections if c.get_gid() == "edges"]
    mutual = (ov + ov.T) / 2
    want = int(np.triu(mutual >= 0.4, 1).sum())
    assert (len(edges[0].get_segments()) if edges else 0) == want


def test_plot_overlap_bad_options(dataset, tmp_path, capsys):
    for argv in (["--min-overlap", "1.5"], ["--frame", "999"]):
        rc, _, err = run(capsys, "plot", "overlap", dataset, *argv, "--out", tmp_path / "x.png")
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("swarmgen: error: "), err
    assert not (tmp_path / "x.png").exists()
