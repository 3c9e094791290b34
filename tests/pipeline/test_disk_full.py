"""A full disk is an error, not a crash: render, corrupt, export and campaign on a small filesystem.

Each job runs through the real CLI (a subprocess) into a tmpfs of a few MB; the disk
is filled from inside the job after its first files (``_fill_disk.py``: a ballast file
written until ENOSPC, then cut back to a few KB free), as another process filling the
disk would.  The job must end with exit status 1 and one line naming the directory,
the space still needed and how to resume; no temporary file is left, no traceback or
h5py deallocator message is printed, no segfault; the finished files are intact; and
after the ballast is deleted the same command resumes to data bit-identical to the
same job run on a roomy disk.  Before a job, an estimate larger than the free space is
refused with exit status 2 and one line, nothing written.
"""

from __future__ import annotations

import filecmp
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarmgen.store import load_manifest, read_shard, read_variant, verify_shards
from tests.campaign._helpers import TINY, assert_same_campaign_arrays

ROOT = Path(__file__).resolve().parents[2]
FILL = Path(__file__).with_name("_fill_disk.py")
# one worker: the disk fills up after the N-th file the job records, counted in this process
RENDER = ["--drones", "3", "--frames", "8", "--frames-per-shard", "2", "--width", "64", "--height", "48",
          "--workers", "1", "--no-progress"]
FIELDS = ("rgb", "depth", "segmentation", "instance", "world_from_camera", "time", "frame_index")
KEEP = 16 * 1024  # bytes left free by the ballast: less than any shard or variant file here


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarmgen.cli.main", *args], capture_output=True, text=True,
                          env=_env(), timeout=600)


def cli_filling(fs: Path, when: str, n: int, *args: str) -> subprocess.CompletedProcess:
    """The CLI with the disk of ``fs`` filled after the job's ``n``-th ``when`` (see module doc)."""
    return subprocess.run([sys.executable, str(FILL), str(fs / "ballast"), str(KEEP), when, str(n), "--", *args],
                          capture_output=True, text=True, env=_env(), timeout=600)


@pytest.fixture
def small_fs(tmp_path):
    """``make(size_mb)`` -> a directory on a fresh tmpfs of that size (unmounted after)."""
    mounted = []

    def make(size_mb: int) -> Path:
        if os.geteuid() != 0:
            pytest.skip("needs root: the full-disk tests mount a small tmpfs (mount -t tmpfs)")
        p = tmp_path / f"fs{len(mounted)}"
        p.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(p)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
        mounted.append(p)
        return p

    yield make
    for p in mounted:
        subprocess.run(["umount", "-l", str(p)], capture_output=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The dataset rendered on a roomy disk (and its sn-3 variants, and a png export)."""
    root = tmp_path_factory.mktemp("roomy")
    r = cli("render", "--out", str(root / "d"), *RENDER)
    assert r.returncode == 0, r.stderr
    clean = root / "clean"
    shutil.copytree(root / "d", clean)  # the source for the corrupt and export tests
    assert cli("corrupt", str(root / "d"), "--types", "sn", "--intensities", "3", "--no-progress").returncode == 0
    r = cli("export", str(clean), "--format", "png", "--out", str(root / "png"), "--no-progress")
    assert r.returncode == 0, r.stderr
    return root


def temps(directory: Path) -> list[Path]:
    return [p for p in directory.rglob("*") if ".tmp-" in p.name]


def check_disk_full_line(r: subprocess.CompletedProcess, directory: Path, command: str) -> None:
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr[-3000:]  # no traceback, no h5py deallocator messages
    m = re.fullmatch(rf"swarmgen: error: (\S+): no space left on device \((\d+\.\d) MB free, ~(\d+\.\d) MB still "
                     rf"needed\); free space there and rerun the same `{command}` command to resume \(.+\)", lines[0])
    assert m, lines[0]
    assert Path(m[1]).resolve().is_relative_to(directory.resolve())
    assert float(m[2]) < 0.1 and float(m[3]) > 0  # ~0 free (the ballast's KEEP), something still to write


def same_shards(a: Path, b: Path, indices) -> None:
    for i in indices:
        x, y = read_shard(a / f"shard-{i:05d}.h5"), read_shard(b / f"shard-{i:05d}.h5")
        for k in FIELDS:
            u, v = getattr(x, k), getattr(y, k)
            assert u.dtype == v.dtype and u.shape == v.shape and u.tobytes() == v.tobytes(), (i, k)


def test_a_job_larger_than_the_free_space_is_refused_before_writing(small_fs):
    fs = small_fs(1)
    r = cli("render", "--out", str(fs / "d"), "--drones", "3", "--frames", "8", "--no-progress")  # 224 x 224
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    m = re.fullmatch(r"swarmgen: error: (\S+): the render needs ~(\d+\.\d) MB for 1 shard\(s\) \(estimated from "
                     r"the config\), (\d+\.\d) MB is free; .*--out.*", lines[0])
    assert m and Path(m[1]) == fs / "d", lines[0]
    # 24 views x 224 x 224 px x 10 bytes x the blosc fraction (0.62), and a 1 MB disk
    assert float(m[2]) == pytest.approx(24 * (224 * 224 * 10 + 1024) * 0.62 / 1e6, abs=0.06)
    assert float(m[3]) <= 1.1
    assert not (fs / "d").exists()


def test_render_on_a_full_disk_stops_cleanly_and_resumes_bit_identically(small_fs, reference):
    fs = small_fs(4)
    out = fs / "d"
    r = cli_filling(fs, "shard", 2, "render", "--out", str(out), *RENDER)
    check_disk_full_line(r, out, "swarmgen render")
    assert temps(fs) == []
    m = load_manifest(out)
    assert sorted(m.shards) == [0, 1]
    problems = verify_shards(out)  # the finished shards intact, the others not there
    assert [p.split(":")[0] for p in problems] == ["shard 2", "shard 3"] and all("not rendered yet" in p for p in problems)
    same_shards(reference / "d", out, [0, 1])
    (fs / "ballast").unlink()
    r = cli("render", "--out", str(out), *RENDER)
    assert r.returncode == 0, r.stderr
    assert verify_shards(out) == [] and len(load_manifest(out).shards) == 4
    same_shards(reference / "d", out, range(4))
    assert temps(fs) == []


def test_corrupt_on_a_full_disk_stops_cleanly_and_resumes_bit_identically(small_fs, reference):
    fs = small_fs(4)
    d = fs / "d"
    shutil.copytree(reference / "clean", d)
    args = ("corrupt", str(d), "--types", "sn", "--intensities", "3", "--workers", "1", "--no-progress")
    r = cli_filling(fs, "variant", 1, *args)
    check_disk_full_line(r, d, "swarmgen corrupt")
    assert temps(fs) == []
    done = sorted((d / "variants" / "sn-3").glob("*.h5"))
    assert len(done) == 1
    (fs / "ballast").unlink()
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    ref = sorted((reference / "d" / "variants" / "sn-3").glob("*.h5"))
    got = sorted((d / "variants" / "sn-3").glob("*.h5"))
    assert [p.name for p in got] == [p.name for p in ref] and len(ref) == 4
    for a, b in zip(ref, got):
        x, y = read_variant(a), read_variant(b)
        assert x.rgb.tobytes() == y.rgb.tobytes()
        assert x.params.keys() == y.params.keys()
        for k in x.params:
            np.testing.assert_array_equal(x.params[k], y.params[k])
    assert temps(fs) == []


def test_export_on_a_full_disk_stops_cleanly_and_resumes_to_the_same_files(small_fs, reference):
    fs = small_fs(2)
    out = fs / "png"
    args = ("export", str(reference / "clean"), "--format", "png", "--out", str(out), "--no-progress")
    r = cli_filling(fs, "file", 6, *args)
    check_disk_full_line(r, out, "swarmgen export")
    assert temps(fs) == []
    (fs / "ballast").unlink()
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    ref = sorted(p.relative_to(reference / "png") for p in (reference / "png").rglob("*") if p.is_file())
    got = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert got == ref and len(ref) > 20
    _, mismatch, errors = filecmp.cmpfiles(reference / "png", out, [str(p) for p in ref], shallow=False)
    assert mismatch == [] and errors == []


def test_campaign_on_a_full_disk_stops_cleanly_and_resumes_bit_identically(small_fs, tmp_path):
    args = ("campaign", "run", str(TINY), "--workers", "1", "--no-progress")
    ref = tmp_path / "roomy"
    r = cli(*args, "--out", str(ref))
    assert r.returncode == 0, r.stderr
    fs = small_fs(4)
    out = fs / "c"
    r = cli_filling(fs, "shard", 3, *args, "--out", str(out))
    check_disk_full_line(r, out, "swarmgen campaign")
    assert temps(fs) == []
    assert len(list(out.glob("runs/*/shard-*.h5"))) == 3
    (fs / "ballast").unlink()
    r = cli(*args, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert assert_same_campaign_arrays(ref, out) > 0
    assert temps(fs) == []
