"""Bad input: one-line error, exit status 2, nothing written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmgen.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def run_main(capsys, *argv):
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse errors
        rc = e.code
    return rc, capsys.readouterr().err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarmgen: error: "), err
    return lines[0]


@pytest.mark.parametrize("flag,value", [("--drones", "0"), ("--frames", "-3"), ("--width", "0"),
                                        ("--frames-per-shard", "x"), ("--workers", "0"), ("--seed", "-1"),
                                        ("--backend", "blender"), ("--gl", "wgl")])
def test_bad_numbers_and_choices(tmp_path, capsys, flag, value):
    out = tmp_path / "d"
    rc, err = run_main(capsys, "render", "--out", str(out), flag, value)
    assert rc == 2
    assert flag in one_line_error(err)
    assert not out.exists()


def test_impossible_resolution(tmp_path, capsys):
    out = tmp_path / "d"
    rc, err = run_main(capsys, "render", "--out", str(out), "--width", "100000", "--height", "64")
    assert rc == 2 and "resolution 100000x64 is too large" in one_line_error(err)
    assert not out.exists()


@pytest.mark.parametrize("text,expect", [
    ("drones: 4\nbogus: 1\n", "unknown key 'bogus'"),
    ("camera: {width: wide}\n", "camera.width: expected an integer"),
    ("drones: [1\n", "not valid YAML"),
    ("formation: {rows: 2, cols: 2}\n", "grid holds fewer than 16 drones"),
    ("duration: .inf\n", "duration: expected a finite number"),
    ("formation: {rotation_rate: .nan}\n", "rotation_rate: expected a finite number"),
    ("1: 2\nbogus: 3\n", "unknown key"),
])
def test_bad_trajectory_yaml(tmp_path, capsys, text, expect):
    spec = tmp_path / "t.yaml"
    spec.write_text(text)
    out = tmp_path / "d"
    rc, err = run_main(capsys, "render", "--out", str(out), "--trajectory", str(spec))
    assert rc == 2 and expect in one_line_error(err) and str(spec) in err
    assert not out.exists()


def test_bad_scene_yaml_and_missing_file(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text("neighborhood: {road_width: -1}\n")
    rc, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--scene", str(spec))
    assert rc == 2 and "road/sidewalk widths must be positive" in one_line_error(err)
    rc, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--scene", str(tmp_path / "none.yaml"))
    assert rc == 2 and "no such file" in one_line_error(err)
    spec.write_text("seed: 1\n")
    spec.chmod(0)
    if os.geteuid() != 0:  # root reads anything
        rc, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--scene", str(spec))
        assert rc == 2 and "cannot read" in one_line_error(err)
    assert not (tmp_path / "d").exists()


def test_non_utf8_and_bad_scene_seed(tmp_path, capsys):
    spec = tmp_path / "t.yaml"
    spec.write_bytes(b"drones: \xff\xfe\n")
    rc, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--trajectory", str(spec))
    assert rc == 2 and "not a UTF-8 text file" in one_line_error(err)
    spec.write_text("seed: -1\n")
    rc, err = run_main(capsys, "render", "--out", str(tmp_path / "d"), "--scene", str(spec))
    assert rc == 2 and "seed: must be null or an integer >= 0" in one_line_error(err)
    assert not (tmp_path / "d").exists()


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    rc, err = run_main(capsys, "render", "--out", str(f), "--frames", "2", "--drones", "1")
    assert rc == 2 and "not a directory" in one_line_error(err)
    assert f.read_text() == "x"


def test_no_working_gl_names_the_packages(tmp_path):
    """With every GL platform failing, one error line naming the packages; nothing written."""
    code = ("import swarmgen.render.gl as g; g.probe = lambda *a, **k: None\n"
            "from swarmgen.cli.main import main\n"
            f"raise SystemExit(main(['render', '--out', {str(tmp_path / 'd')!r}, '--frames', '2']))")
    env = {k: v for k, v in os.environ.items() if k not in ("SWARMGEN_GL", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert res.returncode == 2
    line = one_line_error(res.stderr)
    assert "no offscreen OpenGL" in line and "libosmesa6" in line and "libegl1" in line
    assert not (tmp_path / "d").exists()


def test_scene_export_gltf_round_trip(tmp_path, capsys):
    import trimesh

    spec = tmp_path / "s.yaml"
    spec.write_text("neighborhood: {size: [120.0, 120.0]}\n")
    out = tmp_path / "scene.glb"
    rc = main(["scene", "export", "--scene", str(spec), "--out", str(out)])
    assert rc == 0 and "wrote" in capsys.readouterr().out
    loaded = trimesh.load(out)
    from swarmgen.config import SceneConfig, load_yaml, rng_for
    from swarmgen.scene import build_scene

    scene = build_scene(load_yaml(SceneConfig, spec), rng_for(0, "scene"))
    assert sum(len(g.faces) for g in loaded.geometry.values()) == scene.n_triangles
    names = {c.name for c in scene.classes}
    assert {n.rsplit("_", 1)[0] for n in loaded.geometry} <= names
    assert all(g.visual.uv is not None for g in loaded.geometry.values())
