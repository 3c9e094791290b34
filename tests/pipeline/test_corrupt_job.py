"""swarmgen corrupt: stored variants equal on-the-fly ones, resume, workers, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.cli.main import main
from swarmgen.corrupt import corrupt_view
from swarmgen.pipeline.corrupt import corrupt_dataset
from swarmgen.pipeline.render import render_dataset
from swarmgen.store import load_manifest, missing_variants, read_shard, read_variant, variant_path

from .test_render_job import small_config


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    render_dataset(small_config(), out, progress=False)
    return out


def copy_dataset(src, dst):
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("variants"))
    return dst


def test_variants_equal_on_the_fly_corruption_and_record_params(dataset, tmp_path):
    d = copy_dataset(dataset, tmp_path / "d")
    s = corrupt_dataset(d, ["mb", "mb+sn"], [1, 3, 5], progress=False)
    assert s.files == 2 * 3 * 3 and s.views == 2 * 3 * 6 * 4
    m = load_manifest(d)
    assert sorted(m.variants) == ["mb+sn/1", "mb+sn/3", "mb+sn/5", "mb/1", "mb/3", "mb/5"]
    for i in range(m.n_shards):
        clean = read_shard(d / m.shards[i]["file"])
        for name, level in [("mb", 3), ("mb+sn", 5)]:
            v = read_variant(variant_path(d, name, level, i))
            assert v.attrs["source_sha256"] == m.shards[i]["sha256"]
            for f in range(clean.n_frames):
                for k in range(clean.n_drones):
                    img, params = corrupt_view(clean.rgb[f, k], name, level, m.seed, int(clean.frame_index[f]), k)
                    np.testing.assert_array_equal(v.rgb[f, k], img)
                    assert v.params["angle"][f, k] == params["angle"]
            assert not np.array_equal(v.rgb, clean.rgb)
    # the clean shards are untouched
    assert all(load_manifest(d).shards[i]["sha256"] == m.shards[i]["sha256"] for i in m.shards)


def test_rerun_completes_only_what_is_missing_and_workers_do_not_matter(dataset, tmp_path):
    a = copy_dataset(dataset, tmp_path / "a")
    b = copy_dataset(dataset, tmp_path / "b")
    corrupt_dataset(a, ["mb+sn"], [1, 5], progress=False)
    victim = variant_path(a, "mb+sn", 5, 1)
    victim.unlink()  # as if killed before this file was finished
    keep = variant_path(a, "mb+sn", 1, 0)
    stamp = keep.stat().st_mtime_ns
    assert missing_variants(a, "mb+sn", 5) == [1]
    s = corrupt_dataset(a, ["mb+sn"], [1, 5], progress=False)
    assert s.files == 1 and keep.stat().st_mtime_ns == stamp and victim.exists()
    corrupt_dataset(b, ["mb+sn"], [1, 5], workers=2, progress=False)
    for level in (1, 5):
        for i in range(3):
            np.testing.assert_array_equal(read_variant(variant_path(a, "mb+sn", level, i)).rgb,
                                          read_variant(variant_path(b, "mb+sn", level, i)).rgb)


@pytest.mark.parametrize("argv,expect", [
    (["--types", "mb,blur"], "unknown corruption 'blur'"),
    (["--intensities", "1,6"], "must be in 1..5"),  # "intensities (severities) ..." since --severities
    (["--intensities", "x"], "expected comma-separated integers"),
])
def test_bad_input_exits_2_and_writes_nothing(dataset, tmp_path, capsys, argv, expect):
    d = copy_dataset(dataset, tmp_path / "d")
    before = (d / "manifest.json").read_text()
    with pytest.raises(SystemExit) as e:
        main(["corrupt", str(d), *argv])
    assert e.value.code == 2 and expect in capsys.readouterr().err
    assert not (d / "variants").exists() and (d / "manifest.json").read_text() == before


def test_not_a_dataset_or_unfinished(dataset, tmp_path, capsys):
    assert main(["corrupt", str(tmp_path)]) == 2
    assert "is not a swarmgen dataset" in capsys.readouterr().err
    d = copy_dataset(dataset, tmp_path / "d")
    (d / "shard-00001.h5").unlink()
    assert main(["corrupt", str(d), "--no-progress"]) == 2
    assert "1 of 3 shards are not rendered yet" in capsys.readouterr().err
    assert not (d / "variants").exists()


def test_ego_motion_variant_from_the_stored_flight(dataset, tmp_path):
    """mb_ego through the job: the poses inside the exposure come from the dataset's own
    config, and the blur grows with the intensity (exposure time)."""
    d = copy_dataset(dataset, tmp_path / "d")
    corrupt_dataset(d, ["mb_ego"], [1, 5], progress=False)
    weak = read_variant(variant_path(d, "mb_ego", 1, 0))
    strong = read_variant(variant_path(d, "mb_ego", 5, 0))
    clean = read_shard(d / "shard-00000.h5")
    # flow scales with the exposure (1/15 s vs 1/250 s)
    assert np.all(strong.params["max_flow"] > 10 * weak.params["max_flow"])
    assert np.all(strong.params["max_flow"] > 0.2)
    err = lambda v: np.abs(v.rgb.astype(int) - clean.rgb).mean()
    assert err(strong) > err(weak) > 0
