"""Campaign files: axes, products and lists, stable run ids and seeds, plan estimates, errors."""

from __future__ import annotations

import copy
import hashlib
import json
import types
from pathlib import Path

import numpy as np
import pytest

from swarmgen.campaign import bench_rates, campaign_from_dict, load_campaign, plan_text, run_id, run_seed
from swarmgen.campaign.ids import canonical_params
from swarmgen.campaign.plan import (
    REFERENCE,
    WORKER_START_SECONDS,
    benchmarked_job,
    calibrate,
    campaign_seconds,
    estimate_run,
    plan_campaign,
)
from swarmgen.config import (
    CameraConfig,
    ConfigError,
    DatasetConfig,
    NeighborhoodConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
    load_yaml,
)

ROOT = Path(__file__).resolve().parents[2]

BASE = {
    "name": "t", "seed": 5,
    "scene": {"neighborhood": {"size": [200.0, 200.0]}},
    "render": {"frames_per_shard": 2},
    "base": {"frames": 4, "resolution": [32, 24]},
}


def spec(*groups, **top):
    d = copy.deepcopy(BASE)
    d.update(top)
    d["vary"] = list(groups)
    return campaign_from_dict(d, "c.yaml")


def ids(s) -> dict[str, dict]:
    return {r.id: r.params for r in s.runs}


def test_product_and_lists_make_the_union_in_file_order():
    s = spec({"product": {"scene_seed": [0, 1], "drones": [3, 4]}},
             {"runs": [{"scene_seed": 2, "drones": 5}, {"scene_seed": 0, "drones": 3}]},  # the 2nd is a repeat
             {"runs": [{"altitude": 30}], "set": {"drones": 6}})
    params = [r.params for r in s.runs]
    assert params == [
        {"scene_seed": 0, "drones": 3}, {"scene_seed": 0, "drones": 4},
        {"scene_seed": 1, "drones": 3}, {"scene_seed": 1, "drones": 4},
        {"scene_seed": 2, "drones": 5},
        {"drones": 6, "altitude": 30.0},  # an integer for a float field is canonicalised to a float
    ]
    assert len({r.id for r in s.runs}) == 6


def test_run_configs_take_the_base_and_their_parameters():
    s = spec({"runs": [{"scene_seed": 4, "drones": 9, "spacing": 6, "pitch": -80, "scene_size": 150,
                        "trajectory.path.period": 20, "fov": 70}]})
    (r,) = s.runs
    c = r.config
    assert c.scene.seed == 4 and c.scene.neighborhood.size == (150.0, 150.0)
    t = c.trajectory
    assert (t.drones, t.frames, t.camera.width, t.camera.height, t.camera.fov) == (9, 4, 32, 24, 70.0)
    assert t.formation.spacing == (6.0, 6.0) and t.attitude.pitch_range == (-80.0, -80.0)
    assert t.path.period == 20.0
    assert c.render.frames_per_shard == 2
    assert c.seed == run_seed(5, r.id)
    # everything not varied is the base's (here: the library defaults)
    default = TrajectoryConfig()
    assert (t.path.amplitude, t.jitter, t.duration) == (default.path.amplitude, default.jitter, default.duration)
    assert c.scene.neighborhood.road_width == SceneConfig().neighborhood.road_width


def test_scene_and_trajectory_files_are_relative_to_the_campaign_file():
    s = load_campaign(ROOT / "campaigns" / "generalisation.yaml")
    assert s.base.scene == load_yaml(SceneConfig, ROOT / "scenes" / "neighborhood.yaml")
    assert s.base.trajectory == load_yaml(TrajectoryConfig, ROOT / "trajectories" / "lissajous_grid.yaml")
    assert {r.params["scene_seed"] for r in s.runs} == set(range(10))
    paper = [r for r in s.runs if r.params == {"scene_seed": 3}][0]
    assert (paper.config.trajectory.drones, paper.views, paper.n_shards) == (16, 22_400, 28)


def test_adding_a_value_to_an_axis_adds_runs_and_changes_no_id():
    small = spec({"product": {"scene_seed": [0, 1], "drones": [3, 4]}})
    grown = spec({"runs": [{"altitude": 30}]},  # a new group in front moves every position
                 {"product": {"scene_seed": [0, 1, 2], "drones": [2, 3, 4]}})
    a, b = ids(small), ids(grown)
    assert set(a) < set(b) and all(b[k] == v for k, v in a.items())
    assert len(b) == 10
    for r in small.runs:  # and the same id means the same config
        assert [x.config for x in grown.runs if x.id == r.id] == [r.config]


def test_run_ids_depend_on_the_values_only_not_on_their_spelling():
    one = spec({"runs": [{"altitude": 50, "scene_size": 200, "drones": 3}]})
    other = spec({"runs": [{"drones": 3, "scene_size": [200.0, 200], "altitude": 50.0}]})
    assert one.runs[0].id == other.runs[0].id
    rid = one.runs[0].id
    digest = hashlib.sha256(json.dumps({"altitude": 50.0, "drones": 3, "scene_size": [200.0, 200.0]},
                                       sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    assert rid == f"altitude50-drones3-scene_size200x200-{digest[:12]}"
    assert run_id({}) == f"run-{hashlib.sha256(b'{}').hexdigest()[:12]}"
    assert run_id({"trajectory.path.period": 20.0}).startswith("period20-")
    assert spec({"runs": [{"drones": 4}]}).runs[0].id != spec({"runs": [{"drones": 3}]}).runs[0].id


def test_run_seeds_are_seedsequence_children_of_the_campaign_seed():
    rid = run_id({"drones": 3})
    words = np.frombuffer(hashlib.sha256(rid.encode()).digest()[:16], dtype="<u4")
    expect = int(np.random.SeedSequence(7, spawn_key=tuple(int(w) for w in words)).generate_state(1, np.uint64)[0]) >> 1
    assert run_seed(7, rid) == expect and 0 <= expect < 2**63
    assert run_seed(7, rid) != run_seed(8, rid)
    assert run_seed(7, rid) != run_seed(7, run_id({"drones": 4}))
    # the campaign seed changes every run's seed, and nothing else
    a, b = spec({"runs": [{"drones": 3}]}, seed=1).runs[0], spec({"runs": [{"drones": 3}]}, seed=2).runs[0]
    assert a.id == b.id and a.config.seed != b.config.seed
    # replica: another flight with equal parameters
    r0, r1 = spec({"product": {"replica": [0, 1], "drones": [3]}}).runs
    assert r0.config.seed != r1.config.seed
    assert r0.config.trajectory == r1.config.trajectory and r0.config.scene == r1.config.scene


def _rates(**changed):
    """bench_rates with some figures changed (another recorded run)."""
    names = {k: getattr(bench_rates, k) for k in dir(bench_rates) if k.isupper()}
    return types.SimpleNamespace(**{**names, **changed})


def test_plan_gives_the_benchmarked_job_its_measured_time_and_size():
    job = benchmarked_job()
    assert job.views == bench_rates.JOB_FRAMES * bench_rates.JOB_DRONES
    assert job.config.trajectory.camera == DatasetConfig().trajectory.camera  # bench/dataset.py: the defaults
    e = estimate_run(job)
    assert campaign_seconds([e], workers=bench_rates.JOB_WORKERS) == pytest.approx(bench_rates.JOB_SECONDS, rel=1e-9)
    assert e.bytes == pytest.approx(bench_rates.JOB_BYTES)
    assert e.scene_seconds == pytest.approx(bench_rates.SCENE_SECONDS)  # the default map, as benchmarked
    # the view rate is what is left of the job after the model's fixed costs: above the job's own rate
    assert REFERENCE.views_per_second > job.views / bench_rates.JOB_SECONDS


def test_plan_time_grows_linearly_with_views_and_affinely_with_pixels():
    runs = spec({"product": {"frames": [4, 8, 16, 64]}}).runs
    est = [estimate_run(r) for r in runs]
    for r, e in zip(runs, est):
        assert e.view_seconds == pytest.approx(est[0].view_seconds * r.views / runs[0].views)
        assert e.bytes == pytest.approx(est[0].bytes * r.views / runs[0].views)
    times = [campaign_seconds([e]) for e in est]
    assert times == sorted(times) and len(set(times)) == len(times)
    one = {w: estimate_run(spec({"runs": [{"resolution": w}]}).runs[0]) for w in (32, 128, 224)}
    per = {w: one[w].view_seconds / (one[w].run.views * REFERENCE.view_seconds) for w in one}
    assert per[224] == pytest.approx(1.0)  # the calibrated 224x224 view
    assert 1 - REFERENCE.pixel_share < per[32] < per[128] < 1  # draw calls stay, pixels shrink
    px = {w: w * w for w in one}  # affine in the pixel count
    slope = (per[224] - per[32]) / (px[224] - px[32])
    assert per[128] == pytest.approx(per[32] + slope * (px[128] - px[32]))
    assert one[32].bytes / one[224].bytes == pytest.approx(32 * 32 / (224 * 224))


def test_plan_follows_the_recorded_bench_run():
    slower = calibrate(_rates(JOB_SECONDS=2 * bench_rates.JOB_SECONDS))
    assert slower.view_seconds > 2 * REFERENCE.view_seconds  # the fixed costs did not grow
    job = benchmarked_job()
    assert campaign_seconds([estimate_run(job, slower)], workers=bench_rates.JOB_WORKERS) == pytest.approx(
        2 * bench_rates.JOB_SECONDS)
    builds = calibrate(_rates(SCENE_SECONDS=2 * bench_rates.SCENE_SECONDS))
    assert builds.scene_seconds_per_km2 == pytest.approx(2 * REFERENCE.scene_seconds_per_km2)
    assert builds.view_seconds < REFERENCE.view_seconds  # more of the same job was scene builds
    assert calibrate(_rates(PIXEL_MS=0.0)).pixel_share == 0.0
    # a job faster than the model's fixed costs: its whole time is spread over its views
    tiny = calibrate(_rates(JOB_SECONDS=WORKER_START_SECONDS / 2))
    assert tiny.view_seconds == pytest.approx(bench_rates.JOB_WORKERS * WORKER_START_SECONDS / 2 / job.views)


def test_plan_text_lists_every_run_and_names_the_bench_run():
    s = load_campaign(ROOT / "campaigns" / "tiny.yaml")
    text = plan_text(s)
    for r in s.runs:
        assert r.id in text and canonical_params(r.params) in text
    r = s.runs[0]  # 3 drones x 4 frames at 32x24
    assert r.views == 12
    assert "56 views, 8 shards" in text and bench_rates.DATE in text and "docs/benchmarks.md" in text


@pytest.mark.parametrize("groups, top, message", [
    ([{"product": {"dron": [3]}}], {}, "unknown axis 'dron'; valid axes: altitude"),
    ([{"product": {"trajectory.path.perod": [3]}}], {}, "trajectory.path has no key 'perod'"),
    ([{"product": {"drones": []}}], {}, "vary[0].product.drones: empty list, so the product has no runs"),
    ([{"product": {}}], {}, "vary[0].product: empty, so it has no runs"),
    ([{"runs": []}], {}, "vary[0].runs: empty list"),
    ([], {}, "no runs; add a vary: list"),
    ([{"product": {"drones": 3}}], {}, "vary[0].product.drones: expected a list of values, got 3"),
    ([{"product": {"drones": [3, "four"]}}], {}, "vary[0].product.drones[1]: expected an integer, got 'four'"),
    ([{"product": {"drones": [3]}, "runs": [{"drones": 4}]}], {}, "give either product:"),
    ([{"product": {"drones": [3]}, "set": {"drones": 4}}], {}, "axis 'drones' is also in"),
    ([{"runs": [{"resolution": 32, "trajectory.camera.width": 40}]}], {}, "both set trajectory.camera.width"),
    ([{"runs": [{"seed": 3}]}], {}, "axis 'seed' cannot vary"),
    ([{"runs": [{"drones": 0}]}], {}, 'run {"drones":0}: config.trajectory: drones: must be >= 1'),
    ([{"runs": [{"drones": 3}]}], {"bogus": 1}, "unknown key 'bogus'"),
    ([{"runs": [{"drones": 3}]}], {"base": {"altitud": 3}}, "base: unknown axis 'altitud'"),
    ([{"runs": [{"replica": -1}]}], {}, "replica must be an integer >= 0"),
])
def test_bad_campaign_files_name_the_problem_in_one_line(groups, top, message):
    with pytest.raises(ConfigError) as e:
        spec(*groups, **top)
    text = str(e.value)
    assert message in text and "\n" not in text, text


def test_a_product_too_large_is_refused_before_it_is_enumerated():
    with pytest.raises(ConfigError, match="1000000 runs, more than 100000"):
        spec({"product": {"replica": list(range(1000)), "trajectory.path.period": list(range(1, 1001))}})


def test_base_config_is_the_defaults_plus_what_the_file_sets():
    s = spec({"runs": [{"drones": 3}]})
    assert s.base == DatasetConfig(
        seed=5, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
        trajectory=TrajectoryConfig(frames=4, camera=CameraConfig(width=32, height=24)),
        render=RenderConfig(frames_per_shard=2))
    assert s.base_identity()["campaign_seed"] == 5 and "seed" not in s.base_identity()["base"]


def test_campaign_time_on_n_machines_pays_a_scene_build_per_worker_of_a_run():
    s = load_campaign(ROOT / "campaigns" / "generalisation.yaml")
    est = plan_campaign(s)
    e = est[0]  # the paper's flight: 28 shards, 22,400 views at 224x224 on the 440 m map
    assert e.view_seconds == pytest.approx(22_400 * REFERENCE.view_seconds)
    assert e.scene_seconds == pytest.approx(bench_rates.SCENE_SECONDS)
    assert e.worker_seconds(100) == pytest.approx(e.view_seconds + 28 * e.scene_seconds)  # one build per shard
    one, ten = campaign_seconds(est, 1), campaign_seconds(est, 10)
    work_10 = sum(x.view_seconds + min(20, x.run.n_shards) * x.scene_seconds for x in est)
    longest = max(x.view_seconds / x.run.n_shards + x.scene_seconds for x in est)
    assert ten == pytest.approx(work_10 / 20 + longest / 2 + WORKER_START_SECONDS)
    assert one / 10 < ten < one / 8  # sub-linear: 20 workers build each scene 20 times, not twice


def test_condition_axes_sweep_conditions_altitudes_and_pitches_like_skyscenes():
    s = spec({"product": {"condition": ["clear_noon", "clear_sunset", "foggy"], "altitude": [35, 60],
                          "pitch": [-90, -60]}},
             {"runs": [{"condition": "hazy", "visibility": "inf", "sun_elevation": 20, "sun_azimuth": 270}]})
    assert len(s.runs) == 13
    by = {(r.params.get("condition"), r.params.get("altitude"), tuple(r.params.get("pitch", ()))): r for r in s.runs}
    r = by["foggy", 60.0, (-90.0, -90.0)]
    c = r.config.scene.condition_spec()
    assert c.name == "foggy" and c.beta == pytest.approx(3.912 / 250.0)
    assert r.config.trajectory.path.altitude == 60.0
    hazy = s.runs[-1].config.scene.condition_spec()
    assert (hazy.name, hazy.visibility, hazy.beta, hazy.sun_elevation, hazy.sun_azimuth) == ("hazy", "inf", 0.0, 20.0, 270.0)
    # run parameters are what SwarmDataset(where=...) filters on
    assert sum(r.params.get("condition") == "foggy" for r in s.runs) == 4
    # YAML .inf is the same run as inf
    again = spec({"runs": [{"condition": "hazy", "visibility": float("inf"), "sun_elevation": 20, "sun_azimuth": 270}]})
    assert again.runs[0].id == s.runs[-1].id


def test_traffic_is_the_mode_and_the_density_axis_is_traffic_density():
    s = spec({"product": {"traffic": ["moving", "none"], "traffic_density": [10, 40]}},
             scene={"neighborhood": {"size": [200.0, 200.0]}, "traffic": {"speed_range": [5.0, 9.0]}})
    assert len(s.runs) == 4
    for r in s.runs:
        t = r.config.scene.traffic
        assert t.mode == r.params["traffic"] and t.speed_range == (5.0, 9.0)  # the base's other keys stay
        assert r.config.scene.neighborhood.cars_per_road_km == r.params["traffic_density"]


@pytest.mark.parametrize("run,message", [
    ({"traffic": 25}, "traffic is the traffic mode (moving, parked or none), got the number 25; vary traffic_density"),
    ({"traffic": "driving"}, "unknown traffic mode 'driving'; valid: moving, parked, none"),
    ({"condition": "night"}, "condition: unknown 'night'; valid: clear_noon, clear_morning, clear_sunset, overcast"),
    ({"visibility": 0}, "visibility must be metres > 0 or inf, got 0"),
    ({"sun_elevation": 120}, "sun_elevation: must be in (0, 90]"),
    ({"traffic_density": 5, "scene.neighborhood.cars_per_road_km": 5}, "both set scene.neighborhood.cars_per_road_km"),
])
def test_bad_condition_and_traffic_axes_are_one_line_errors(run, message):
    with pytest.raises(ConfigError) as e:
        spec({"runs": [run]})
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)
