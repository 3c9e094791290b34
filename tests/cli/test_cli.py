"""Bad input: one-line error, exit status 2, nothing written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmgen.cli.main import main
from tests.support import leaf_parsers, run_cli

ROOT = Path(__file__).resolve().parents[2]


def run_main(capsys, *argv):
    rc, _, err = run_cli(capsys, *argv)
    return rc, err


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


# --- missing extras: one line naming the extra, exit 2, nothing written ------------------------

# Runs swarmgen's main() with the listed top-level modules made uninstallable (as in an
# environment without their extra); argv[1] = comma-separated modules, the rest = swarmgen's.
BLOCKED = """
import importlib.abc, sys
blocked = set(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Block())
from swarmgen.cli.main import main
raise SystemExit(main(sys.argv[2:]))
"""
CORE = {"numpy", "h5py", "hdf5plugin", "yaml"}
EVERY_EXTRA = "cv2,tqdm,scipy,torch,torch_geometric,torchvision,blosc,mujoco,OpenGL,trimesh,matplotlib,PIL,pyrender,ray"


def run_blocked(modules: str, *argv, cwd=ROOT):
    return subprocess.run([sys.executable, "-c", BLOCKED, modules, *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("modules, argv, line", [
    ("mujoco", ["render", "--out", "{o}"], "render needs mujoco; install it with pip install 'swarmgen[render]'"),
    ("OpenGL", ["render", "--out", "{o}"], "render needs OpenGL; install it with pip install 'swarmgen[render]'"),
    ("pyrender", ["render", "--out", "{o}", "--backend", "pyrender"],
     "render needs pyrender; install it with pip install 'swarmgen[pyrender]' && pip install --no-deps "
     "pyrender==0.1.45"),
    ("trimesh", ["scene", "export", "--out", "{o}/s.glb"],
     "scene export needs trimesh; install it with pip install 'swarmgen[render]'"),
    ("cv2", ["corrupt", "{o}", "--types", "mb"], "corrupt needs cv2; install it with pip install 'swarmgen[render]'"),
    ("torchvision", ["train", "{o}/data", "--out", "{o}"],
     "train needs torchvision; install it with pip install 'swarmgen[train]'"),
    ("torch", ["eval", "{o}/best.pt"], "eval needs torch; install it with pip install 'swarmgen[train]'"),
    ("matplotlib", ["eval", "{o}/best.pt", "--visualize", "2"],
     "eval needs matplotlib; install it with pip install 'swarmgen[tools]'"),
    ("trimesh", ["reproduce", "table1", "--quick", "--out", "{o}"],
     "reproduce table1 needs trimesh; install it with pip install 'swarmgen[render]'"),
    ("ray", ["campaign", "run", "campaigns/generalisation.yaml", "--out", "{o}", "--executor", "ray"],
     "campaign run needs ray; install it with pip install 'swarmgen[campaign]'"),
])
def test_a_missing_extra_is_one_line_naming_it(tmp_path, modules, argv, line):
    out = tmp_path / "o"
    res = run_blocked(modules, *[a.format(o=out) for a in argv])
    assert res.returncode == 2, res.stderr[-2000:]
    assert one_line_error(res.stderr) == f"swarmgen: error: {line}"
    assert not out.exists()


def test_the_parser_and_core_commands_need_no_extra(tmp_path):
    """With every extra's modules missing, --help works (the corruption names say what lists
    them) and the commands that only read manifests run."""
    res = run_blocked(EVERY_EXTRA, "corrupt", "--help")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "--intensities" in res.stdout and "pip install 'swarmgen[render]'" in " ".join(res.stdout.split())
    res = run_blocked(EVERY_EXTRA, "campaign", "plan", "campaigns/generalisation.yaml")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "runs" in res.stdout


def test_a_missing_core_module_is_a_bug_not_an_install_hint(tmp_path):
    """Only the extras' modules become the one-line hint; anything else keeps its traceback."""
    res = run_blocked("h5py", "render", "--out", tmp_path / "o")
    assert res.returncode == 1 and "Traceback" in res.stderr and "No module named 'h5py'" in res.stderr


def _pyproject_extras() -> dict:
    import tomllib

    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]


def _dist(requirement: str) -> str:
    """The distribution name of a requirement string, normalised (an independent parse)."""
    import re

    return re.split(r"[\s;\[<>=!~]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-")


def test_every_extra_named_exists_in_pyproject():
    from swarmgen.cli.extras import IMPORT_NAMES, UNLISTED
    from swarmgen.cli.main import COMMAND_EXTRAS

    extras = _pyproject_extras()
    assert set(COMMAND_EXTRAS.values()) <= set(extras), set(COMMAND_EXTRAS.values()) - set(extras)
    listed = {_dist(r) for reqs in extras.values() for r in reqs}
    assert set(IMPORT_NAMES) <= listed, set(IMPORT_NAMES) - listed  # no stale spelling
    assert all(e in extras for es in UNLISTED.values() for e in es)
    core = [_dist(r) for r in tomllib_project()["dependencies"]]
    assert {"mujoco", "pyopengl", "trimesh", "matplotlib", "torch"}.isdisjoint(core)


def tomllib_project() -> dict:
    import tomllib

    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_module_extras_follow_pyproject():
    """Each module's extras are the ones whose requirements (nested swarmgen[X] included)
    list its distribution, read from pyproject by hand here."""
    from swarmgen.cli.extras import IMPORT_NAMES, extras_from_pyproject, module_extras

    extras = _pyproject_extras()

    def flat(extra):
        out = []
        for r in extras[extra]:
            if _dist(r) == "swarmgen":
                for inner in r.split("[")[1].split("]")[0].split(","):
                    out += flat(inner.strip())
            else:
                out.append(_dist(r))
        return out

    got = module_extras(extras_from_pyproject())
    for extra in extras:
        if extra in ("test", "docs"):
            continue
        for dist in flat(extra):
            assert extra in got[IMPORT_NAMES.get(dist, dist.replace("-", "_"))], (extra, dist)
    assert got["torch"][:2] == ("data", "train") and got["mujoco"][0] == "render"
    assert got["pyrender"] == ("pyrender",)  # installed --no-deps, beside its extra


def test_module_extras_read_the_installed_metadata_else_the_checkout(monkeypatch):
    import importlib.metadata

    from swarmgen.cli import extras as ex

    meta = ['numpy>=1.26', 'torch>=2.4; extra == "data"', 'swarmgen[data]; extra == "train"',
            'torchvision>=0.19; extra == "train"', 'PyOpenGL==3.1.10; extra == "render"',
            'pytest>=7; extra == "test"']
    monkeypatch.setattr(importlib.metadata, "requires", lambda name: meta)
    ex.declared_extras.cache_clear()
    try:
        got = ex.module_extras()
        assert got == {"torch": ("data", "train"), "torchvision": ("train",), "OpenGL": ("render",),
                       "pyrender": ("pyrender",)}

        def missing(name):
            raise importlib.metadata.PackageNotFoundError(name)

        monkeypatch.setattr(importlib.metadata, "requires", missing)
        ex.declared_extras.cache_clear()
        assert ex.declared_extras() == _pyproject_extras()
    finally:
        ex.declared_extras.cache_clear()


# --- conventions: inputs positional, outputs --out --------------------------------------------

def test_inputs_are_positional_and_no_option_but_out_is_required():
    required = {(" ".join(words), s) for words, p in leaf_parsers() for a in p._actions
                if a.required and a.option_strings for s in a.option_strings[:1]}
    assert {r for r in required if r[1] != "--out"} == {("export", "--format")}  # a layout, not an input
    for words, p in leaf_parsers():
        positional = [a.metavar or a.dest for a in p._actions if not a.option_strings and a.dest != "help"]
        assert all(m in ("DIR", "FILE", "CHECKPOINT", "OUT") for m in positional), (words, positional)


@pytest.mark.parametrize("words", [("render",), ("scene", "export"), ("scene", "preview"), ("export",), ("preview",), ("plot", "trajectory"),
                                   ("plot", "graph"), ("plot", "corruptions"), ("video",), ("train",), ("eval",),
                                   ("reproduce", "table1"), ("campaign", "run")])
def test_commands_that_write_take_out(words):
    parsers = dict(leaf_parsers())
    assert any("--out" in a.option_strings for a in parsers[words]._actions), words


def test_severities_is_intensities():
    from swarmgen.cli.main import build_parser

    p = build_parser()
    a = p.parse_args(["corrupt", "d", "--severities", "5,1"])
    b = p.parse_args(["corrupt", "d", "--intensities", "1,5"])
    assert a.intensities == b.intensities == [1, 5]


def test_severities_out_of_range_is_one_line(capsys, tmp_path):
    rc, err = run_main(capsys, "corrupt", str(tmp_path), "--severities", "0,6")
    assert rc == 2 and "--severities" in one_line_error(err) and "1..5" in err


class Called(Exception):
    """Raised by the stand-ins below with the arguments they got (main() does not catch it)."""


def record(*args, **kwargs):
    raise Called(args, kwargs)


@pytest.mark.parametrize("argv, checkpoint, data", [
    (["eval", "r/best.pt"], "r/best.pt", []),
    (["eval", "r/best.pt", "d1", "d2"], "r/best.pt", ["d1", "d2"]),
    (["eval", "--checkpoint", "r/best.pt", "d1"], "r/best.pt", ["d1"]),           # the older form
    (["eval", "--checkpoint", "r/best.pt", "--data", "d1", "d2"], "r/best.pt", ["d1", "d2"]),
])
def test_eval_takes_the_checkpoint_and_datasets_positionally(monkeypatch, argv, checkpoint, data):
    import swarmgen.train as train

    monkeypatch.setattr(train, "evaluate", record)
    with pytest.raises(Called) as e:
        main(argv)
    (ck, roots, _), kw = e.value.args
    assert str(ck) == checkpoint and [str(r) for r in roots or []] == data and kw["vis_dir"] is None


@pytest.mark.parametrize("flag", ["--out", "--sweep-dir"])
def test_eval_out_is_the_results_directory(monkeypatch, tmp_path, flag):
    import swarmgen.train as train

    monkeypatch.setattr(train, "evaluate", record)
    with pytest.raises(Called) as e:
        main(["eval", "r/best.pt", flag, str(tmp_path / "ev")])
    assert e.value.args[1]["vis_dir"] == tmp_path / "ev"  # the --visualize sheets go into it


@pytest.mark.parametrize("argv, words", [
    (["--out", "{t}/e.json"], "--out is a directory (it receives eval.json, the sheets and sweep tables): give "
                              "--out {t}/e"),
    (["--json", "{t}/e.json"], "the results go into a directory now: --out {t}/e (writes {t}/e/eval.json)"),
    (["--out", "{t}/afile"], "--out is a directory"),
])
def test_eval_refuses_a_results_file_naming_the_directory_form(capsys, tmp_path, argv, words):
    (tmp_path / "afile").write_text("x")
    rc, err = run_main(capsys, "eval", str(tmp_path / "best.pt"), *[a.format(t=tmp_path) for a in argv])
    assert rc == 2 and words.format(t=tmp_path) in one_line_error(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.parametrize("argv, data", [
    (["train", "d1", "d2", "--out", "o"], ["d1", "d2"]),
    (["train", "--data", "d1", "d2", "--out", "o"], ["d1", "d2"]),     # the older form
    (["train", "d1", "--out", "o", "--data", "d2"], ["d1", "d2"]),
])
def test_train_takes_the_datasets_positionally(monkeypatch, argv, data):
    import swarmgen.train as train

    monkeypatch.setattr(train, "train", record)
    with pytest.raises(Called) as e:
        main(argv)
    (_, roots, out), _ = e.value.args
    assert [str(r) for r in roots] == data and str(out) == "o"


def test_train_without_datasets_is_one_line(capsys, tmp_path):
    rc, err = run_main(capsys, "train", "--out", str(tmp_path / "o"))
    assert rc == 2 and "swarmgen train DIR" in one_line_error(err)
    assert not (tmp_path / "o").exists()


def test_export_takes_out_and_refuses_two_or_no_outputs(capsys, tmp_path):
    p = __import__("swarmgen.cli.main", fromlist=["build_parser"]).build_parser()
    a = p.parse_args(["export", "d", "--format", "png", "--out", "o"])
    assert str(a.out_dir) == "o" and a.old_out is None
    rc, err = run_main(capsys, "export", str(tmp_path), str(tmp_path / "b"), "--format", "png", "--out",
                       str(tmp_path / "a"))
    assert rc == 2 and "give only --out" in one_line_error(err)
    rc, err = run_main(capsys, "export", str(tmp_path), "--format", "png")
    assert rc == 2 and "--out OUT" in one_line_error(err)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
