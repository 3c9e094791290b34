"""swarmgen render --condition/--visibility, scene conditions, plot conditions: the CLI side."""

from __future__ import annotations

import pytest

from swarmgen.config import SceneConfig
from tests.support import run_cli as run_main

NAMES = list(SceneConfig().condition_table())


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarmgen: error: "), err
    return lines[0]


def test_an_unknown_condition_lists_the_names_exit_2_nothing_written(tmp_path, capsys):
    out = tmp_path / "d"
    rc, _, err = run_main(capsys, "render", "--out", str(out), "--condition", "night", "--frames", "2")
    assert rc == 2
    assert one_line(err) == f"swarmgen: error: condition: unknown 'night'; valid: {', '.join(NAMES)}"
    assert not out.exists()


def test_a_scene_file_adds_conditions_that_render_and_scene_conditions_accept(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text("conditions:\n  - {name: dusk, sun_elevation: 4, visibility: 3000}\n")
    rc, out, _ = run_main(capsys, "scene", "conditions", "--scene", str(spec))
    assert rc == 0
    rows = {line.replace("*", " ").split()[0]: line for line in out.splitlines()[1:] if not line.startswith("(")}
    assert all(n in rows for n in NAMES + ["dusk"]), out
    assert "3000" in rows["dusk"] and "0.0013" in rows["dusk"]  # beta = 3.912 / 3000
    rc, _, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--scene", str(spec), "--condition", "dawn")
    assert rc == 2 and "valid: " + ", ".join(NAMES + ["dusk"]) in one_line(err)


def test_scene_conditions_marks_the_chosen_one(capsys):
    rc, out, _ = run_main(capsys, "scene", "conditions")
    assert rc == 0
    marked = [line.split()[1] for line in out.splitlines() if line.startswith("*")]
    assert marked == ["clear_noon"]


@pytest.mark.parametrize("value", ["0", "-5", "fog", "nan"])
def test_bad_visibility_is_a_one_line_error(tmp_path, capsys, value):
    out = tmp_path / "d"
    rc, _, err = run_main(capsys, "render", "--out", str(out), "--visibility", value)
    assert rc == 2 and "--visibility" in one_line(err) and not out.exists()


def test_render_flags_reach_the_config():
    from swarmgen.cli.main import build_parser, render_config

    args = build_parser().parse_args(["render", "--out", "x", "--condition", "hazy", "--visibility", "inf"])
    c = render_config(args).scene
    assert (c.condition, c.condition_spec().beta) == ("hazy", 0.0)
    args = build_parser().parse_args(["render", "--out", "x", "--visibility", "500"])
    assert render_config(args).scene.condition_spec().visibility == 500.0


@pytest.mark.parametrize("argv,message", [
    (["plot", "conditions"], "give a dataset directory DIR or --scene FILE"),
    (["plot", "conditions", "d", "--scene", "s.yaml"], "give a dataset directory DIR or --scene FILE"),
])
def test_plot_conditions_needs_one_source(tmp_path, capsys, argv, message):
    rc, _, err = run_main(capsys, *argv)
    assert rc == 2 and message in one_line(err)


def test_plot_conditions_of_a_scene(gl_platform, tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text("neighborhood: {size: [120.0, 120.0]}\nconditions:\n  - {name: dusk, sun_elevation: 4}\n")
    png = tmp_path / "c.png"
    rc, out, err = run_main(capsys, "plot", "conditions", "--scene", str(spec), "--out", str(png), "--frame", "3")
    assert rc == 0, err
    assert out.strip() == str(png) and png.stat().st_size > 10_000
    import matplotlib.image

    img = matplotlib.image.imread(png)
    tile = 224  # the default camera: 224 x 224 views, tiles of that size (tools.sheet.tile_size)
    assert img.shape[0] > 3 * tile and 3 * tile < img.shape[1] < 4 * tile  # 7 views, 3 per row: 3 rows
