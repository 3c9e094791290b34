"""The tools commands through ``swarmgen.cli.main.main``: each picture command prints the
path it wrote, verify's exit status, inspect --json, export, and one-line errors (exit 2)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from PIL import Image

from tests.support import run_cli as run
from tests.tools import _data

dataset, fresh_copy = _data.dataset, _data.fresh_copy  # the tools tests' fixtures


@pytest.mark.parametrize("argv,suffix", [
    (["preview", "{d}", "--frame", "3"], "-preview-f00003.png"),
    (["preview", "{d}", "--variant", "mb/3"], "-preview-mb-3-f00006.png"),
    (["plot", "trajectory", "{d}", "--snapshots", "3"], "-trajectory.png"),
    (["plot", "graph", "{d}", "--threshold", "10,25,50"], "-graph-f00006.png"),
    (["plot", "corruptions", "{d}", "--drone", "2"], "-corruptions-d2.png"),
    (["video", "{d}", "--drone", "all", "--stride", "3"], "-video-swarm.gif"),
    (["video", "{d}", "--drone", "1"], "-video-d1.gif"),
])
def test_picture_commands_print_the_path(dataset, tmp_path, capsys, monkeypatch, argv, suffix):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, *[a.format(d=dataset) for a in argv])
    assert rc == 0, err
    path = Path(out.strip())
    assert path.name == dataset.name + suffix and path.exists()
    with Image.open(path) as im:
        assert im.size[0] > 100 and im.size[1] > 100
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left


def test_out_option(dataset, tmp_path, capsys):
    rc, out, _ = run(capsys, "preview", dataset, "--out", tmp_path / "sub" / "x.png")
    assert rc == 0 and out.strip() == str(tmp_path / "sub" / "x.png") and (tmp_path / "sub" / "x.png").exists()


def test_inspect_json_and_table(dataset, capsys):
    rc, out, _ = run(capsys, "inspect", dataset, "--json", "--sample", "0")
    info = json.loads(out)
    assert rc == 0 and info["drones"] == 6 and info["sample"]["all"] is True
    rc, out, _ = run(capsys, "inspect", dataset)
    assert rc == 0 and "class vegetation" in out and "size on disk" in out


def test_verify_exit_status(fresh_copy, capsys):
    rc, out, _ = run(capsys, "verify", fresh_copy)
    assert rc == 0 and out.startswith("ok: 15 files")
    victim = fresh_copy / "shard-00001.h5"
    os.truncate(victim, 1000)
    (fresh_copy / "shard-00002.h5").unlink()
    rc, out, _ = run(capsys, "verify", fresh_copy)
    lines = out.strip().splitlines()
    assert rc == 1 and len(lines) == 3
    assert lines[0].startswith(f"{victim}: truncated") and "shard-00002.h5: missing" in lines[1]
    assert lines[2] == "2 problem(s) in 14 files checked"


def test_export_command(dataset, tmp_path, capsys):
    rc, out, _ = run(capsys, "export", dataset, "--format", "png", "--out", tmp_path / "o", "--no-progress")
    assert rc == 0 and out.startswith(f"wrote {tmp_path / 'o'} (png):")
    rc, out, _ = run(capsys, "export", dataset, tmp_path / "o", "--format", "png", "--no-progress")
    assert rc == 0 and "nothing to do" in out


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarmgen: error: "), err
    return lines[0]


@pytest.mark.parametrize("argv,needle", [
    (["preview", "{d}", "--frame", "999"], "out of range"),
    (["preview", "{d}", "--variant", "fog"], "CORRUPTION/INTENSITY"),
    (["preview", "{d}", "--variant", "fog/1"], "not stored"),
    (["preview", "{t}/nothing"], "not a swarmgen dataset"),
    (["preview", "{d}", "--out", "{t}/x.jpg"], "PNG"),
    (["plot", "graph", "{d}", "--threshold", "-3"], "--threshold"),
    (["plot", "graph", "{d}", "--threshold", "a,b"], "--threshold"),
    (["plot", "corruptions", "{d}", "--drone", "9"], "--drone 9 out of range"),
    (["plot", "wiggle", "{d}"], "invalid choice"),
    (["video", "{d}", "--drone", "x"], "--drone"),
    (["video", "{d}", "--fps", "0"], "--fps"),
    (["video", "{d}", "--out", "{t}/v.avi"], ".gif or .mp4"),
    (["inspect", "{d}", "--sample", "-1"], "--sample"),
    (["export", "{d}", "{t}/o", "--format", "tiff"], "--format"),
    (["export", "{d}", "{d}/inside", "--format", "png"], "inside the dataset directory"),
])
def test_bad_input_is_one_line_exit_2(dataset, tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, *[a.format(d=dataset, t=tmp_path) for a in argv])
    assert rc == 2
    assert needle in one_line(err)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]  # nothing written
    assert not (dataset / "inside").exists()
