"""One meaning per word across the commands (docs/cli.md, Conventions): positional
arguments anywhere, one ``--workers`` default, one-line Ctrl-C and error exits."""

from __future__ import annotations

import argparse

import pytest

from swarmgen.cli.main import build_parser, main
from swarmgen.config import SwarmgenError
from swarmgen.pipeline.pool import default_workers
from tests.support import leaf_parsers


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarmgen: "), err
    return lines[0]


@pytest.mark.parametrize("argv, attr, want", [
    (["export", "d", "--format", "airsim", "o"], "old_out", "o"),                 # the README's older form
    (["export", "d", "--format", "airsim", "o", "--image-paths", "names"], "old_out", "o"),
    (["train", "a", "--out", "r", "b"], "data", ["a", "b"]),
    (["eval", "ck", "--scenario", "none", "d1"], "data", ["d1"]),
    (["corrupt", "--types", "mb", "d"], "dir", "d"),
    (["campaign", "run", "--out", "o", "c.yaml"], "file", "c.yaml"),
])
def test_positional_arguments_stand_anywhere_among_the_options(argv, attr, want):
    got = getattr(build_parser().parse_args(argv), attr)
    assert (list(map(str, got)) if isinstance(got, list) else str(got)) == want


def test_an_unknown_trailing_word_is_still_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["inspect", "d", "extra"])
    assert e.value.code == 2 and "unrecognized arguments: extra" in one_line(capsys.readouterr().err)


def test_every_workers_flag_has_one_default():
    """No --workers hides a number of its own: each defaults to None, resolved to the CPUs
    this process may use (train/eval: unless a --config file sets data.workers)."""
    flags = {words: a for words, p in leaf_parsers() for a in p._actions if "--workers" in a.option_strings}
    assert {("render",), ("corrupt",), ("train",), ("eval",), ("campaign", "run")} <= set(flags)
    assert all(a.default is None for a in flags.values()), {w: a.default for w, a in flags.items()}
    import os

    assert default_workers() == len(os.sched_getaffinity(0))


class Stop(Exception):
    pass


def test_the_workers_default_reaches_the_library(monkeypatch, tmp_path):
    import swarmgen.cli.main as cli_main
    import swarmgen.cli.train as cli_train
    import swarmgen.pipeline.corrupt as corrupt
    import swarmgen.train as train

    seen = {}

    def grab(key, value):
        seen[key] = value
        raise Stop

    monkeypatch.setattr(cli_main, "default_workers", lambda: 7)
    monkeypatch.setattr(cli_train, "default_workers", lambda: 5)
    monkeypatch.setattr(corrupt, "corrupt_dataset", lambda *a, **k: grab("corrupt", k["workers"]))
    monkeypatch.setattr(train, "train", lambda cfg, data, out: grab("train", cfg.data.workers))
    config = tmp_path / "t.yaml"
    config.write_text("data: {workers: 3}\n")
    plain = tmp_path / "plain.yaml"
    plain.write_text("epochs: 2\n")
    run = ["train", str(tmp_path), "--out", str(tmp_path / "r")]
    for argv, want in [(["corrupt", str(tmp_path), "--types", "mb"], {"corrupt": 7}),
                       (["corrupt", str(tmp_path), "--types", "mb", "--workers", "1"], {"corrupt": 1}),
                       (run, {"train": 5}),
                       (run + ["--config", str(plain)], {"train": 5}),      # the file does not set it
                       (run + ["--config", str(config)], {"train": 3}),     # the file's own value
                       (run + ["--config", str(config), "--workers", "0"], {"train": 0})]:  # the flag beats it
        seen.clear()
        with pytest.raises(Stop):
            main(argv)
        assert seen == want, argv


def test_size_has_one_meaning():
    """--size is HxW wherever it is listed by --help; scene preview's map side is --map-size."""
    for words, p in leaf_parsers():
        for a in p._actions:
            if "--size" in a.option_strings and a.help != argparse.SUPPRESS:
                assert a.type(("64x96")) == (64, 96), words
    a = build_parser().parse_args(["scene", "preview", "--out", "p", "--map-size", "64"])
    assert a.map_size == 64


def test_scene_commands_take_scene():
    for words in (("scene", "export"), ("scene", "preview"), ("scene", "conditions"), ("render",)):
        assert any("--scene" in a.option_strings for a in dict(leaf_parsers())[words]._actions), words


def test_intensities_is_the_one_word_and_severities_its_hidden_older_spelling():
    p = dict(leaf_parsers())[("corrupt",)]
    shown = p.format_help()
    assert "--intensities" in shown and "--severities" not in shown and "severit" not in shown


def test_scene_export_refuses_a_seed_the_spec_fixes(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text("seed: 3\nneighborhood: {size: [120.0, 120.0]}\n")
    out = tmp_path / "x.glb"
    assert main(["scene", "export", "--scene", str(spec), "--seed", "4", "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "--seed 4" in line and "fixes the scene's seed (3)" in line and not out.exists()


def test_scene_export_honours_the_seed(tmp_path, capsys):
    """--seed picks the scene (a spec without its own seed): another seed, another scene."""
    import trimesh

    spec = tmp_path / "s.yaml"
    spec.write_text("neighborhood: {size: [120.0, 120.0]}\n")
    tri = {}
    for seed in ("1", "2"):
        out = tmp_path / f"s{seed}.glb"
        assert main(["scene", "export", "--scene", str(spec), "--seed", seed, "--out", str(out)]) == 0
        assert f"seed {seed}:" in capsys.readouterr().out
        tri[seed] = sorted(len(g.faces) for g in trimesh.load(out).geometry.values())
    from swarmgen.config import SceneConfig, load_yaml, rng_for
    from swarmgen.scene import build_scene

    for seed in ("1", "2"):
        scene = build_scene(load_yaml(SceneConfig, spec), rng_for(int(seed), "scene"))
        assert sum(tri[seed]) == scene.n_triangles
    assert tri["1"] != tri["2"]


# --- exits ---------------------------------------------------------------------------------------

class MachineError(SwarmgenError):
    """Stands in for an error of the machine, not the input (a full disk)."""
    exit_code = 1


@pytest.mark.parametrize("error, code", [(SwarmgenError("bad input; fix it"), 2),
                                         (MachineError("disk full in /x; free 3 GB and rerun"), 1)])
def test_a_swarmgen_error_exits_with_its_exit_code_and_one_line(monkeypatch, capsys, tmp_path, error, code):
    import swarmgen.tools.inspect as inspect

    def fail(*a, **k):
        raise error

    monkeypatch.setattr(inspect, "inspect_dataset", fail)
    assert main(["inspect", str(tmp_path)]) == code
    assert one_line(capsys.readouterr().err) == f"swarmgen: error: {error}"


@pytest.mark.parametrize("argv, module, name, words", [
    (["render", "--out", "{t}/d", "--frames", "2"], "swarmgen.pipeline.render", "render_dataset",
     "finished shards are kept; rerun the same command to resume"),
    (["corrupt", "{t}", "--types", "mb"], "swarmgen.pipeline.corrupt", "corrupt_dataset",
     "finished shards are kept; rerun the same command to resume"),
    (["export", "{t}", "--format", "png", "--out", "{t}-png"], "swarmgen.tools.export", "export_dataset",
     "finished files are kept; rerun the same command to resume"),
    (["train", "{t}", "--out", "{t}/run"], "swarmgen.train", "train",
     "finished epochs are kept in {t}/run/last.pt; rerun the same command to resume"),
    (["eval", "{t}/best.pt"], "swarmgen.train", "evaluate",
     "nothing was written; rerun the same command to evaluate again"),
    (["inspect", "{t}"], "swarmgen.tools.inspect", "inspect_dataset", "nothing was half-written"),
])
def test_ctrl_c_is_one_line_saying_how_to_continue_exit_130(monkeypatch, capsys, tmp_path, argv, module, name,
                                                            words):
    import importlib

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module(module), name, interrupted)
    assert main([a.format(t=tmp_path) for a in argv]) == 130
    line = one_line(capsys.readouterr().err)
    assert line.startswith("swarmgen: interrupted; ") and words.format(t=tmp_path) in line
