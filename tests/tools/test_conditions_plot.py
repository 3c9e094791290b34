"""plot conditions: the pure sheet of views (arrays in, PNG out; no renderer)."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.tools.plots.conditions import conditions_sheet, plot_conditions


def _views(n, h=40, w=56):
    return [(f"c{k}", np.full((h, w, 3), 30 * k, np.uint8),
             {"visibility": "inf" if k % 2 else 500.0, "sun": {"elevation": 10.0 * k}}) for k in range(n)]


def test_views_sit_side_by_side_in_rows_of_three(tmp_path):
    sheet = conditions_sheet(_views(5))
    assert (sheet.n_rows, sheet.n_cols) == (2, 3)
    path = plot_conditions(_views(5), tmp_path / "c.png", "title")
    import matplotlib.image

    img = (matplotlib.image.imread(path)[..., :3] * 255).round().astype(int)
    for k in range(5):  # each view's flat colour is in its tile
        top, left = sheet.tile_origin(*divmod(k, 3))
        th, tw = sheet.tile
        assert (img[top + th // 2, left + tw // 2] == 30 * k).all()


def test_captions_name_the_condition_and_its_air():
    sheet = conditions_sheet(_views(2))
    texts = [t.get_text() for t in sheet.fig.texts]
    assert "c0: sun 0° up, visibility 500 m" in texts and "c1: sun 10° up, clear air" in texts


def test_no_views_and_a_wrong_suffix_are_refused(tmp_path):
    from swarmgen.config import SwarmgenError

    with pytest.raises(ValueError, match="no views"):
        conditions_sheet([])
    with pytest.raises(SwarmgenError, match="give a path ending in .png"):
        plot_conditions(_views(1), tmp_path / "c.jpg")
