"""Shared test setup.

The OpenGL platform is fixed here, before any test module imports MuJoCo or
PyOpenGL (both read ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` once, at import).  Where no
offscreen GL works at all, ``GL_ERROR`` says why and GL tests skip with it.

The ``slow`` marker (``make test-fast`` leaves those tests out, ``make test`` runs them)
is also given here, by name, to the tests in :data:`SLOW`: the longest ones of
``pytest --durations``, each of which takes seconds to a minute and a half (a job in
subprocesses, a physical flight, a rendered dataset, a training run).  The ``serial``
marker goes to the tests in :data:`SERIAL`, whose assertions budget the CPU time of
the code they run: ``make test`` runs them on their own, after the parallel part, so
that no other test of the suite competes with them for the cores.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from swarmgen.render.gl import GLError, configure
from tests.support import needs

try:
    GL_PLATFORM, GL_ERROR = configure("auto"), None
except GLError as exc:  # no EGL and no OSMesa on this machine
    GL_PLATFORM, GL_ERROR = None, str(exc)


#: {test module: test functions (all their parameters), or ("*",): the whole module}
#: marked ``slow``.
SLOW: dict[str, tuple[str, ...]] = {
    "tests/campaign/test_ray.py": (
        "test_a_worker_killed_mid_task_is_retried_and_every_shard_is_intact",
        "test_ctrl_c_stops_a_ray_campaign_in_one_line_and_a_rerun_finishes_it",
        "test_ray_executor_gives_the_arrays_of_the_local_executor",
    ),
    "tests/campaign/test_run.py": ("*",),
    "tests/cli/test_conditions_cli.py": ("test_plot_conditions_of_a_scene",),
    "tests/cli/test_scene_preview_cli.py": ("test_the_command_prints_the_paths_and_one_summary_line",),
    "tests/cli/test_tools_cli.py": ("test_picture_commands_print_the_path",),
    "tests/corrupt/test_extra_corruptions.py": ("test_random_statistics_match_reference",),
    "tests/data/test_campaign_dataset.py": (
        "test_all_runs_are_served_with_their_parameters",
        "test_the_trainer_takes_a_campaign_directory",
    ),
    "tests/data/test_dataset.py": (
        "test_a_batch_of_two_resolutions_is_an_error_until_size_is_given",
        "test_batches_are_block_diagonal_and_the_dense_mask_matches",
        "test_epochs_reach_persistent_workers",
        "test_eval_policy_in_the_dataset",
        "test_round_trip_float_mode",
        "test_stored_variants_and_on_the_fly_give_equal_pixels",
        "test_workers_give_the_same_samples",
    ),
    "tests/data/test_flight_loader.py": ("test_default_output_is_unchanged_and_body_is_opt_in",),
    "tests/data/test_labels.py": (
        "test_different_vehicle_counts_pad_or_say_so",
        "test_fine_classes_are_the_stored_fine_ids_and_their_table",
        "test_labels_a_dataset_lacks_name_the_render_option",
    ),
    "tests/data/test_splits_policy.py": (
        "test_splits_are_deterministic_and_overridable",
        "test_train_policy_changes_with_epoch_and_is_reproducible",
    ),
    "tests/data/test_transforms.py": (
        "test_a_chain_on_the_batch_equals_the_chain_per_frame",
        "test_a_plain_callable_runs_frame_by_frame_with_the_same_result",
    ),
    "tests/data/test_truths.py": (
        "test_a_real_render_is_served_as_stored",
        "test_truths_are_served_as_stored_with_their_shapes_and_dtypes",
    ),
    "tests/flight/test_dynamics.py": (
        "test_fixed_mount_and_gimbal_cameras",
        "test_slicing_and_determinism_across_processes",
        "test_tracking_calm_and_windy_and_body_z_along_specific_force",
    ),
    "tests/flight/test_gusts.py": ("test_tracking_error_under_gusts",),
    "tests/flight/test_quadrotor_terrain.py": ("test_flight_keeps_its_height_above_the_ground",),
    "tests/flight/test_swarm_modes.py": ("test_quadrotor_flies_the_swarm_modes",),
    "tests/pipeline/test_labels.py": ("test_labels_fit_the_schema_and_round_trip",),
    "tests/pipeline/test_quadrotor_shards.py": ("test_bit_identical_for_any_shard_split_and_worker_count",),
    "tests/pipeline/test_render_job.py": (
        "test_ctrl_c_with_workers_is_one_line_and_resumable",
        "test_killed_render_resumes_and_renders_only_what_is_missing",
        "test_same_arrays_whatever_the_number_of_workers",
        "test_two_renders_into_one_directory_at_once",
    ),
    "tests/pipeline/test_traffic_job.py": (
        "test_moving_frames_identical_for_any_shard_split_and_workers",
        "test_speed_range_flag",
    ),
    "tests/render/test_backends.py": (
        "test_pyrender_osmesa_does_not_leak",
        "test_ray_cast_sees_varied_content",
    ),
    "tests/render/test_boxes.py": ("test_silhouettes_against_a_ray_cast",),
    "tests/render/test_culling.py": ("*",),
    "tests/render/test_render_conditions.py": ("test_conditions_change_rgb_never_depth_classes_or_instances",),
    "tests/render/test_truth_arrays.py": ("test_same_arrays_for_any_shard_split_and_worker_count",),
    "tests/scene/test_building_variety.py": (
        "test_defaults_keep_the_paper_scene",
        "test_deterministic_and_same_layout",
        "test_varied_swatches_differ",
    ),
    "tests/scene/test_district_terrain.py": (
        "test_depth_and_ids_on_slopes_and_under_tall_buildings",
        "test_deterministic_per_seed",
        "test_drones_fly_above_rural_hills",
        "test_flat_districts_unchanged",
        "test_ground_parts_are_a_few_hundred_triangles",
        "test_plan_is_the_flat_scenes",
    ),
    "tests/scene/test_downtown.py": (
        "test_depth_and_ids_under_tall_buildings",
        "test_same_seed_same_scene_other_seed_other",
        "test_traffic_modes_share_the_rest",
    ),
    "tests/scene/test_fine_classes.py": (
        "test_default_scene_unchanged",
        "test_pixel_fine_ids_against_a_ray_cast",
    ),
    "tests/scene/test_mixed_district.py": (
        "test_depth_and_ids_match_a_ray_cast",
        "test_deterministic_per_seed",
    ),
    "tests/scene/test_organic_streets.py": (
        "test_default_is_the_grid_and_the_papers_scene_is_unchanged",
        "test_depth_and_ids_against_ray_cast",
        "test_on_terrain_depth_and_ids_against_ray_cast",
        "test_same_seed_same_scene_other_seed_other",
    ),
    "tests/scene/test_rural.py": (
        "test_depth_and_ids_against_ray_cast",
        "test_same_seed_same_scene_other_seed_other",
        "test_traffic_modes_share_the_rest",
    ),
    "tests/scene/test_terrain.py": (
        "test_depth_and_ids_on_slopes_match_a_ray_cast",
        "test_deterministic_per_seed_and_the_layout_of_the_flat_scene",
        "test_flat_by_default_and_default_scene_unchanged",
    ),
    "tests/test_import_order.py": ("test_torch_geometric_after_in_process_render",),
    "tests/test_install.py": ("test_a_data_only_environment_reads_the_dataset",),
    "tests/tools/test_docs_quickstart.py": ("test_every_quickstart_command_runs",),
    "tests/train/test_loop.py": ("*",),
    "tests/train/test_robustness.py": ("*",),
}


#: {test module: test functions} marked ``serial`` (CPU-time budgets).
SERIAL: dict[str, tuple[str, ...]] = {
    "tests/scene/test_terrain.py": ("test_build_time_at_the_default_map",),
    "tests/scene/test_district_terrain.py": ("test_build_time_at_the_default_map",),
    "tests/scene/test_organic_streets.py": ("test_build_time_at_the_default_map",),
    "tests/scene/test_mixed_district.py": ("test_build_time_at_the_default_map",),
}


def _names(table: dict[str, tuple[str, ...]]) -> set[str]:
    return {mod if names == ("*",) else f"{mod}::{name}" for mod, names in table.items() for name in names}


def pytest_collection_modifyitems(config, items):
    marks = [(_names(SLOW), pytest.mark.slow), (_names(SERIAL), pytest.mark.serial)]
    seen, files = set(), set()
    for item in items:
        base = item.nodeid.split("[", 1)[0]
        module = base.split("::", 1)[0]
        files.add(module)
        for names, mark in marks:
            for key in (base, module):
                if key in names:
                    item.add_marker(mark)
                    seen.add(key)
    stale = sorted(n for names, _ in marks for n in names - seen if n.split("::", 1)[0] in files)
    whole_files = not any("::" in a for a in config.args) and not config.getoption("-k")
    if stale and whole_files:
        warnings.warn(f"tests/conftest.py SLOW / SERIAL name tests that do not exist: {', '.join(stale)}", stacklevel=1)


@pytest.fixture(scope="session")
def gl_platform() -> str:
    """The chosen GL platform (``egl`` / ``osmesa``); skips when none works."""
    if GL_PLATFORM is None:
        pytest.skip(needs("offscreen OpenGL (EGL or OSMesa)", GL_ERROR))
    return GL_PLATFORM


@pytest.fixture(scope="session")
def small_scene():
    """A real neighbourhood on a 240 m map (~1 s to build, ~20k triangles)."""
    from swarmgen.config import NeighborhoodConfig, SceneConfig
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)))
    return build_scene(cfg, np.random.default_rng(0))


@pytest.fixture(scope="session")
def small_flight():
    """The default 16-drone flight, 50 frames, its figure-8 shrunk to fit the 240 m map."""
    from swarmgen.config import PathConfig, TrajectoryConfig
    from swarmgen.flight import plan_flight

    cfg = TrajectoryConfig(frames=50, path=PathConfig(amplitude=(60.0, 60.0)))
    return plan_flight(cfg, np.random.default_rng(1))
