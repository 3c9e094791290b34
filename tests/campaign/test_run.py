"""Campaigns rendered with the local executor: each run an ordinary dataset, load_runs,
status, growing a campaign, kill + resume, and bad input through the CLI."""

from __future__ import annotations

import copy
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from swarmgen.campaign import campaign_from_dict, load_runs, run_campaign, run_seed
from swarmgen.cli.main import main
from swarmgen.config import SwarmgenError
from swarmgen.pipeline.render import identity, render_shard_data
from swarmgen.store import load_manifest, read_shard, verify_shards
from tests.campaign._helpers import ROOT, TINY, assert_same_campaign_arrays

TINY_DICT = yaml.safe_load(TINY.read_text())


def _spec(data: dict):
    return campaign_from_dict(data, str(TINY), TINY.parent)


def test_every_run_is_an_ordinary_dataset_equal_to_a_direct_render(tiny_local, tiny_spec):
    runs = load_runs(tiny_local)
    assert [r.id for r in runs] == [r.id for r in tiny_spec.runs]  # the manifest's order is the file's
    for run, want in zip(runs, tiny_spec.runs):
        assert run.path == tiny_local / "runs" / want.id and run.params == want.params
        assert run.complete and (run.shards_done, run.n_shards) == (2, 2)
        assert (run.n_drones, run.n_frames, run.views) == (want.params["drones"], 4, 4 * want.params["drones"])
        m = load_manifest(run.path)
        assert m.config == json.loads(json.dumps(identity(want.config)))
        assert m.seed == run_seed(11, run.id) and m.n_drones == want.params["drones"]
        assert verify_shards(run.path) == []
        for i in range(2):  # arrays equal to rendering the run's config directly, in this process
            got, ref = read_shard(run.path / f"shard-{i:05d}.h5"), render_shard_data(want.config, i)
            for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera", "frame_index", "intrinsics"):
                np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=f"{run.id} {i} {k}")
            cfg = json.loads(got.attrs["config"])
            assert cfg["scene"]["seed"] == want.params["scene_seed"]
            assert (cfg["trajectory"]["camera"]["width"], cfg["trajectory"]["camera"]["height"]) == (32, 24)
    # the two scenes differ and the two swarm sizes of one scene share it
    seg = {r.params["scene_seed"]: read_shard(r.path / "shard-00000.h5").attrs["instance_classes"] for r in runs}
    assert seg[0] != seg[1]
    c = json.loads((tiny_local / "campaign.json").read_text())
    assert c["format"] == "swarmgen-campaign" and c["name"] == "tiny" and c["seed"] == 11
    assert [r["params"] for r in c["runs"]] == [r.params for r in tiny_spec.runs]
    assert not list(tiny_local.rglob(".*.tmp-*")) and not list(tiny_local.rglob(".*.claim"))


def test_status_shows_done_and_missing_per_run(tiny_local, tmp_path, capsys):
    out = tmp_path / "c"
    shutil.copytree(tiny_local, out)
    assert main(["campaign", "status", str(out), "--verify"]) == 0
    text = capsys.readouterr().out
    assert "4/4 runs complete, 8/8 shards" in text and text.count("complete") == 5
    victim = load_runs(out)[1]
    (victim.path / "shard-00001.h5").unlink()
    assert main(["campaign", "status", str(out)]) == 1
    lines = capsys.readouterr().out.splitlines()
    row = [ln for ln in lines if ln.startswith(victim.id)][0]
    assert "1/2" in row and row.rstrip().endswith("partial")
    assert "3/4 runs complete, 7/8 shards" in lines[-1]
    assert [r.complete for r in load_runs(out)] == [True, False, True, True]
    # a damaged (same size, other bytes) shard is found by --verify only
    good = load_runs(out)[0].path / "shard-00000.h5"
    data = bytearray(good.read_bytes())
    data[-100] ^= 0xFF
    good.write_bytes(bytes(data))
    assert main(["campaign", "status", str(out), "--verify"]) == 1
    assert "damaged (1 shards)" in capsys.readouterr().out


def test_grown_campaign_renders_only_the_new_runs_and_keeps_ids_and_order(tiny_local, tmp_path):
    out = tmp_path / "c"
    shutil.copytree(tiny_local, out)
    before = load_runs(out)
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("shard-*.h5")}
    grown = copy.deepcopy(TINY_DICT)
    grown["vary"][0]["product"]["drones"] = [2, 3, 4]  # a new value first: positions in the product move
    s = run_campaign(_spec(grown), out, workers=1, progress=False)
    assert (s.shards_rendered, s.views, s.runs_complete, s.runs_total) == (4, 2 * 2 * 4, 6, 6)
    after = load_runs(out)
    assert [(r.id, r.params) for r in after[:4]] == [(r.id, r.params) for r in before]
    assert sorted(r.params["drones"] for r in after[4:]) == [2, 2] and all(r.complete for r in after)
    assert all(p.stat().st_mtime_ns == ns for p, ns in stamps.items())  # nothing re-rendered
    # rerunning the original (smaller) file renders nothing and still lists every run
    s = run_campaign(_spec(TINY_DICT), out, workers=1, progress=False)
    assert s.shards_rendered == 0 and len(load_runs(out)) == 6


def _slow_campaign(tmp_path: Path) -> Path:
    """The tiny campaign with 10 shards per run (40 in all): long enough to be killed mid-way."""
    d = copy.deepcopy(TINY_DICT)
    d["base"]["frames"] = 20
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "swarmgen.cli.main", "campaign", *args]


def test_killed_campaign_resumes_rendering_only_what_is_missing(tmp_path):
    camp, out = _slow_campaign(tmp_path), tmp_path / "out"
    proc = subprocess.Popen(_cli("run", str(camp), "--out", str(out), "--workers", "2", "--no-progress"),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("runs/*/shard-*.h5"))) < 3:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, as a crash would
    proc.wait()
    done = sorted(out.glob("runs/*/shard-*.h5"))
    assert 3 <= len(done) < 40, "the kill should land mid-campaign"
    for p in done:  # every file under a final name is complete
        read_shard(p)
    stamps = {p: p.stat().st_mtime_ns for p in done}
    res = subprocess.run(_cli("run", str(camp), "--out", str(out), "--workers", "2", "--no-progress"),
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    # only the missing shards were rendered (a file killed before it was recorded is adopted)
    views = int(res.stdout.split(" views in ")[0].split()[-1])
    drones = {p.parent: int(p.parent.name.split("-")[0].removeprefix("drones")) for p in done}
    assert views == 40 * 2 * 3.5 - sum(2 * drones[p.parent] for p in done)
    assert all(p.stat().st_mtime_ns == ns for p, ns in stamps.items())
    runs = load_runs(out)
    assert len(runs) == 4 and all(r.complete and verify_shards(r.path) == [] for r in runs)
    assert not list(out.rglob(".*.tmp-*")) and not list(out.rglob(".*.claim"))
    spec = _spec(yaml.safe_load(camp.read_text()))
    for r, want in zip(runs, spec.runs):  # the resumed campaign holds the arrays of a direct render
        for i in (0, 9):
            got, ref = read_shard(r.path / f"shard-{i:05d}.h5"), render_shard_data(want.config, i)
            for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera"):
                np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=f"{r.id} {i} {k}")


def _write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _bad(**change):
    d = copy.deepcopy(TINY_DICT)
    d.update(change)
    return d


@pytest.mark.parametrize("data, message", [
    (_bad(vary=[{"product": {"scene_seed": [0], "dron": [3]}}]), "unknown axis 'dron'"),
    (_bad(vary=[{"product": {"scene_seed": [0], "drones": []}}]), "empty list, so the product has no runs"),
    (_bad(vary=[]), "no runs"),
    (_bad(render={"frames_per_shard": 0}), "frames_per_shard: must be >= 1"),
])
def test_bad_campaign_files_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, data, message):
    camp, out = _write(tmp_path, data), tmp_path / "out"
    for cmd in (["plan", str(camp)], ["run", str(camp), "--out", str(out)]):
        assert main(["campaign", *cmd]) == 2
        err = capsys.readouterr().err
        assert err.startswith("swarmgen: error: ") and message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_unwritable_or_foreign_out_exits_2_and_writes_nothing(tmp_path, tiny_local, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    for out, message in ((blocker / "out", "is not a directory"), (blocker, "exists and is not a directory"),
                         (foreign, "not empty and not a campaign directory")):
        assert main(["campaign", "run", str(TINY), "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert blocker.read_text() == "x" and sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    # another base into an existing campaign: refused, the campaign untouched
    other = tmp_path / "c"
    shutil.copytree(tiny_local, other)
    before = {p: p.stat().st_mtime_ns for p in other.rglob("*")}
    camp = _write(tmp_path, _bad(seed=12))
    assert main(["campaign", "run", str(camp), "--out", str(other), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "holds a campaign with a different base (campaign_seed: 11 != 12)" in err and err.count("\n") == 1
    assert {p: p.stat().st_mtime_ns for p in other.rglob("*")} == before
    assert main(["campaign", "run", str(TINY), "--out", str(other), "--executor", "local",
                 "--address", "auto"]) == 2
    assert "--address is for --executor ray" in capsys.readouterr().err
    # a Ray address where nothing listens: refused at once, before anything is written
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed
    fresh = tmp_path / "fresh"
    t0 = time.time()
    assert main(["campaign", "run", str(TINY), "--out", str(fresh), "--executor", "ray",
                 "--address", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert f"--address 127.0.0.1:{port}: nothing answers there" in err and err.count("\n") == 1, err
    assert not fresh.exists() and time.time() - t0 < 30


def test_load_runs_refuses_what_is_not_a_campaign(tmp_path, tiny_local):
    with pytest.raises(SwarmgenError, match="is not a campaign directory"):
        load_runs(tmp_path)
    with pytest.raises(SwarmgenError, match="is not a campaign directory"):
        load_runs(load_runs(tiny_local)[0].path)  # one run is a dataset, not a campaign
    (tmp_path / "campaign.json").write_text("{not json")
    with pytest.raises(SwarmgenError, match="corrupt campaign manifest") as e:
        load_runs(tmp_path)
    assert "\n" not in str(e.value)
    assert main(["campaign", "status", str(tmp_path / "nowhere")]) == 2


def test_plan_prints_every_run_and_renders_nothing(tmp_path, capsys):
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(["campaign", "plan", str(TINY)]) == 0
    finally:
        os.chdir(cwd)
    text = capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
    assert text.count("drones") >= 8 and "total: 4 runs, 56 views, 8 shards" in text
    assert "docs/benchmarks.md" in text  # where the rate comes from


def test_importing_the_reading_side_pulls_in_neither_ray_nor_torch():
    code = ("import sys; from swarmgen.campaign import load_runs, Run; "
            "bad = [m for m in ('ray', 'torch', 'mujoco', 'OpenGL') if m in sys.modules]; "
            "sys.exit(f'imported {bad}' if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr + res.stdout


def test_same_arrays_with_one_and_two_local_workers(tiny_local, tiny_spec, tmp_path):
    out = tmp_path / "w1"
    run_campaign(tiny_spec, out, workers=1, progress=False)
    assert assert_same_campaign_arrays(tiny_local, out) == 8 * (10 + 8)  # 8 shards x (10 + 8 vehicle-table arrays)
