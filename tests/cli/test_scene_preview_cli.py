"""swarmgen scene preview: the CLI side (the pictures themselves: tests/tools/test_scene_preview.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.support import run_cli as run_main


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarmgen: error: "), err
    return lines[0]


def test_an_unknown_generator_lists_the_registry_exit_2_nothing_written(tmp_path, capsys):
    out = tmp_path / "p"
    rc, _, err = run_main(capsys, "scene", "preview", "--generator", "moon", "--out", str(out))
    assert rc == 2
    line = one_line(err)
    valid = line.split("valid: ")[1].split(", ")
    assert "'moon'" in line and {"neighborhood", "downtown", "rural"} <= set(valid) and valid == sorted(valid)
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["--relief", "500"], "terrain.relief: must be in [0, 200]"),
    (["--relief", "-1"], "--relief"),
    (["--colors", "300"], "colors: a palette has 2..256 colours"),
    (["--scene", "{tmp}/none.yaml"], "no such file"),
    (["{tmp}/none.yaml"], "no such file"),                       # the older positional spelling
    (["--size", "320"], "--size is now --map-size (the map side in pixels): --map-size 320"),
    (["{tmp}/a.yaml", "--scene", "{tmp}/b.yaml"], "give only --scene FILE"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, args, words):
    out = tmp_path / "p"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    rc, _, err = run_main(capsys, "scene", "preview", *args, "--out", str(out))
    assert rc == 2 and words in one_line(err)
    assert not out.exists()


def test_the_command_prints_the_paths_and_one_summary_line(gl_platform, tmp_path, capsys):
    from PIL import Image

    from swarmgen.config import SceneConfig, load_yaml, rng_for
    from swarmgen.scene import build_scene

    spec = tmp_path / "small.yaml"
    spec.write_text("neighborhood:\n  size: [120.0, 120.0]\n")
    out = tmp_path / "p"
    rc, stdout, _ = run_main(capsys, "scene", "preview", "--scene", str(spec), "--seed", "5", "--out", str(out),
                             "--map-size", "48", "--view-size", "40", "--colors", "64")
    assert rc == 0
    lines = stdout.strip().splitlines()
    names = ["map", "map-classes", "oblique", "oblique-classes"]  # flat: no height map
    assert lines[:-1] == [str(out / f"neighborhood-small-s5-{n}.png") for n in names]
    for path in lines[:-1]:
        im = Image.open(path)
        assert im.mode == "P" and len(im.getcolors()) <= 64
    assert np.asarray(Image.open(lines[0]).convert("RGB")).shape == (48, 48, 3)
    assert np.asarray(Image.open(lines[2]).convert("RGB")).shape == (60, 80, 3)
    m = re.fullmatch(r"neighborhood: seed 5, (\d+) parts, (\d+) triangles, built in (\d+\.\d) s", lines[-1])
    assert m, lines[-1]
    scene = build_scene(load_yaml(SceneConfig, spec), rng_for(5, "scene"))
    assert (int(m[1]), int(m[2])) == (len(scene.parts), scene.n_triangles)


def test_a_seed_the_spec_overrides_is_refused_not_ignored(tmp_path, capsys):
    spec = tmp_path / "seeded.yaml"
    spec.write_text("seed: 3\n")
    out = tmp_path / "p"
    rc, _, err = run_main(capsys, "scene", "preview", "--scene", str(spec), "--seed", "5", "--out", str(out))
    assert rc == 2 and "--seed 5" in one_line(err) and "fixes the scene's seed (3)" in err
    assert not out.exists()
