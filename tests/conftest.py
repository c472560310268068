"""Shared fixtures: the FMUs are built once per test run, from the sources under test.

The suite runs on two processes (``pytest -n 2``, pytest-xdist); the FMUs every
test uses are built once for both (:func:`_built_once`).  Tests marked ``slow``
run only when selected (``pytest -m slow``).
"""
import contextlib
import fcntl
import os
from pathlib import Path

import pytest

from rover_cosim_build import build_fmus


#: Tests that run only under ``pytest -m slow`` besides those marked ``@pytest.mark.slow``: each took 8 s
#: or more in a measured run of the whole suite (``--durations``, 2-core VM, 2026-12-17), so that the default
#: suite stays within minutes; for most, a cheaper test of the same property stays in it (another variant of
#: the same parametrization, the same command on a shorter run).  A test id here, or a prefix of one, names
#: it.  ``pytest -m slow`` runs them (and the docs' slow commands); ``pytest -m "slow or not slow"`` runs all.
SLOW = (
    "tests/test_mechanisms_slip.py::test_a_lap_with_the_inertia_put_back_has_dynamic_odometrys_voltage_table",
    "tests/test_mechanisms_noise_drift.py::test_half_the_noise_takes_the_drift_away_as_the_model_says",
    "tests/test_mechanisms_dynodo_volts.py::test_on_path_ii_the_peak_current_comes_at_the_start_not_at_a_reversal",
    "tests/test_mechanisms_dynodo_volts.py::test_at_path_iis_top_speed_the_counts_order_sets_the_swing_as_the_loop_with_the_counts_predicts",
    "tests/test_mechanisms_dynodo_currents.py::test_the_retuned_pids_peak_on_path_ii_comes_mid_lap_not_at_the_start_nor_a_reversal",
    "tests/test_benchmark.py::test_benchmark_command_on_dask_writes_the_same_bytes_as_the_local_pool",
    "tests/test_closed_loop.py::test_cosimulation_converges_to_reference_at_first_order[II-reference-None]",
    "tests/test_contract.py::test_export_refuses_feed_through_on_the_commands_declared_or_not",
    "tests/test_csv_path.py::test_omsimulator_runs_the_table_export_like_our_jacobi_master",
    "tests/test_csv_path.py::test_path_II_as_a_table_reproduces_path_II",
    "tests/test_dynamic_plant.py::test_a_nearly_ideal_motor_approaches_the_kinematic_plant",
    "tests/test_dynamic_plant.py::test_the_ideal_drive_is_the_kinematic_plant_over_a_lap_of_path_II",
    "tests/test_external_tools.py::test_omsimulator_runs_the_ssp_export_like_our_jacobi_master",
    "tests/test_fmi3.py::test_fmi3_loop_and_every_mixed_loop_equal_the_fmi2_loop[II]",
    "tests/test_fmi3_hosts.py::test_an_ssp_of_fmi3_components_runs_in_our_master_as_the_fmi2_ssp",
    "tests/test_fuzz_cli.py::test_plot",
    "tests/test_hold_bound.py::test_without_the_friction_the_largest_error_on_path_ii_is_the_predicted_lag[KanayamaController]",
    "tests/test_hostile_cache.py::test_a_sweep_recomputes_a_damaged_entry_with_one_note[another",
    "tests/test_hostile_cache.py::test_a_sweep_recomputes_a_damaged_entry_with_one_note[metric",
    "tests/test_hostile_cache.py::test_a_sweep_recomputes_a_damaged_entry_with_one_note[negative",
    "tests/test_hostile_cache.py::test_an_entry_the_sweep_can_use_is_not_recomputed_without_the_benchmarks_keys",
    "tests/test_hostile_cache.py::test_the_benchmark_command_says_one_note_and_no_traceback",
    "tests/test_hostile_environment.py::test_an_unwritable_mplconfigdir_is_one_note[a",
    "tests/test_hostile_environment.py::test_an_unwritable_mplconfigdir_is_one_note[missing",
    "tests/test_hostile_environment.py::test_no_home",
    "tests/test_hostile_environment.py::test_the_c_locale_with_non_ascii_paths[C",
    "tests/test_hostile_environment.py::test_the_c_locale_with_non_ascii_paths[POSIX]",
    "tests/test_hostile_files.py::test_a_2_gib_bomb_is_refused_before_anything_is_extracted",
    "tests/test_hostile_fmu_code.py::test_a_crash_with_rows_over_64_kib_is_recorded_at_the_last_row_written[0.05-SIGKILL]",
    "tests/test_hostile_fmu_code.py::test_a_crash_with_rows_over_64_kib_is_recorded_at_the_last_row_written[0.1-SIGKILL]",
    "tests/test_hostile_fmu_code.py::test_a_crash_with_rows_over_64_kib_is_recorded_at_the_last_row_written[0.1-segfault]",
    "tests/test_hostile_links.py::test_a_link_planted_at_any_name_a_command_writes_is_replaced_never_written_through[plot pdf]",
    "tests/test_hostile_links.py::test_a_link_planted_at_any_name_a_command_writes_is_replaced_never_written_through[plot svg]",
    "tests/test_hostile_links.py::test_a_link_planted_at_any_name_a_command_writes_is_replaced_never_written_through[sweep]",
    "tests/test_hostile_links.py::test_links_at_every_name_the_benchmark_writes",
    "tests/test_hostile_links.py::test_links_at_every_name_the_report_writes",
    "tests/test_hostile_outputs.py::test_a_closed_stdout_is_a_quiet_exit_and_the_files_are_written[plot]",
    "tests/test_hostile_outputs.py::test_a_sidecar_without_a_digest_still_plots",
    "tests/test_hostile_stop.py::test_a_stop_during_the_benchmark[SIGTERM]",
    "tests/test_hostile_stop.py::test_a_stop_while_figures_are_drawn[Ctrl-C",
    "tests/test_interop_fmus.py::test_comparison_table_rows_are_measured",
    "tests/test_mechanisms.py::test_the_clamp_on_the_wheel_states_is_what_turns_the_noise_into_a_lag",
    "tests/test_mechanisms_dynamic.py::test_without_the_friction_the_worst_paths_error_is_the_predicted_lag_alone",
    "tests/test_mechanisms_efforts.py::test_a_lap_of_noise_with_the_limit_out_of_reach_spends_the_integral_controllers_free_prediction",
    "tests/test_mechanisms_efforts.py::test_the_integral_controllers_noise_effort_with_the_limit_is_the_formula_at",
    "tests/test_mechanisms_dynodo_holds.py::test_with_only_the_held_pose_the_loop_makes_the_runs_holds[KanayamaController",
    "tests/test_mechanisms_dynodo_holds.py::test_from_the_lap_start_the_loop_makes_the_runs_holds",
    "tests/test_mechanisms_dynodo_holds.py::test_over_the_lap_the_integral_controllers_holds_are_the_runs",
    "tests/test_mechanisms_dynodo_holds.py::test_the_committed_longest_holds_are_the_models",
    "tests/test_mechanisms_dynodo_holds.py::test_a_start_moved_far_less_than_a_micrometre_changes_the_late_holds",
    "tests/test_mechanisms_hold_efforts.py::test_a_runs_effort_is_the_loops_and_goes_with_the_friction",
    "tests/test_mechanisms_hold_efforts.py::test_the_tracks_read_from_the_solution_are_hold_laps",
    "tests/test_mechanisms_retune.py::test_the_holds_length_alone_does_not_give_the_ratios",
    "tests/test_mechanisms.py::test_the_noise_lag_is_a_drift_the_same_for_another_seed",
    "tests/test_mechanisms.py::test_the_old_sliding_mode_anti_windup_holds_e_x_at_k_x_over_lambda_x",
    "tests/test_mechanisms_dynamic.py::test_the_integral_controllers_error_moves_with_k_p_not_with_omega_n",
    "tests/test_mechanisms_dynodo.py::test_the_largest_error_is_the_true_poses_plus_the_odometrys_lag",
    "tests/test_mechanisms_dynodo.py::test_the_odometry_makes_the_extra_holds[PIDController (retuned)]",
    "tests/test_mechanisms_mismatch.py::test_the_heading_error_each_integrating_law_leaves_is_the_models[sliding_mode-III]",
    "tests/test_mechanisms_noise.py::test_over_seeds_the_mean_square_is_the_prediction",
    "tests/test_mechanisms_noise.py::test_the_integral_controller_ends_paths_II_and_III_with_a_shrinking_lag",
    "tests/test_mechanisms_noise.py::test_with_the_limit_out_of_reach_every_error_is_the_linear_loops",
    "tests/test_mechanisms_nominal.py::test_the_lag_adds_across_the_sampling_error_and_the_quasi_static_form_is_near",
    "tests/test_mechanisms_nominal.py::test_the_sampling_predicts_a_run_at_another_step[k_p=2]",
    "tests/test_mechanisms_noise23.py::test_over_seeds_each_reflected_path_ends_on_both_sides_of_the_tube",
    "tests/test_mechanisms_noise23.py::test_over_seeds_path_Is_error_over_path_IIs_is_the_predicted_ratio",
    "tests/test_own_controller_tutorial.py::test_the_tutorial_runs_as_printed",
    "tests/test_own_controller_tutorial.py::test_the_whole_tutorial_runs_as_printed",
    "tests/test_pid_sliding_mode.py::test_sliding_mode_rejects_a_wheel_gain_mismatch_that_kanayama_does_not",
    "tests/test_pid_sliding_mode.py::test_tracks_the_path_within_1e_4_m_inside_the_wheel_limits[II-None-PIDController]",
    "tests/test_pid_sliding_mode.py::test_tracks_the_path_within_1e_4_m_inside_the_wheel_limits[II-None-SlidingModeController]",
    "tests/test_plots.py::test_cli_plot_a_real_run",
    "tests/test_plots.py::test_path_from_sidecar_conflicts_and_fallbacks",
    "tests/test_plots.py::test_reference_plot_draws_error_and_distance_apart_and_quotes_per_step_max",
    "tests/test_plots.py::test_reference_plot_of_round_off_says_so",
    "tests/test_plots.py::test_vector_formats[pdf-%PDF]",
    "tests/test_pose_sensor.py::test_samples_are_standard_normal",
    "tests/test_readme.py::test_convergence_rest_row_is_printed_by_the_command_named",
    "tests/test_reliability.py::test_identical_runs_give_identical_files",
    "tests/test_reliability.py::test_twenty_consecutive_runs_exit_cleanly",
    "tests/test_report.py::test_report_numbers_match_a_direct_rover_cosim_run[II-c]",
    "tests/test_report_parallel.py::test_ctrl_c_during_report_exits_130_and_leaves_nothing",
    "tests/test_report_parallel.py::test_parallel_report_is_byte_identical_to_the_serial_one",
    "tests/test_sweep.py::test_ctrl_c_at_a_terminal_stops_every_process_cleanly[dask]",
    "tests/test_sweep.py::test_ctrl_c_keeps_finished_cases_and_a_rerun_continues",
    "tests/test_sweep.py::test_existing_dask_cluster_gets_the_fmus_shipped_and_cleans_up",
    "tests/test_usage.py::test_plot_checks_the_path_it_is_given_against_the_rows",
    "tests/test_user_build.py::test_the_controller_tracks_path_II_in_the_figure3_loop",
    "tests/test_mechanisms_tight23.py::test_the_clipped_continuous_law_makes_the_first_stretch_and_its_catch_up[IntegralController]",
    "tests/test_mechanisms_tight23.py::test_the_clipped_continuous_law_makes_the_first_stretch_and_its_catch_up[KanayamaController]",
    "tests/test_mechanisms_tight23.py::test_the_clipped_continuous_law_makes_the_first_stretch_and_its_catch_up[PIDController]",
    "tests/test_mechanisms_tight23.py::test_the_clipped_continuous_law_makes_the_first_stretch_and_its_catch_up[SlidingModeController]",
    "tests/test_mechanisms_tight23.py::test_with_the_limit_above_the_need_the_error_stays_in_the_tube",
    "tests/test_mechanisms_tight23.py::test_without_the_speed_terms_the_clipping_laws_keep_the_turn[PIDController-zeroed1]",
    "tests/test_mechanisms_odometry_rms.py::test_fine_counts_full_lap",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions[dynamic-odometry-",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions[odometry-IntegralController ",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions[odometry-K",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions[odometry-P",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions[odometry-S",
    "tests/test_mechanisms_odometry_rms.py::test_q4_misses_pid_retuned_where_fine_counts_give_the_lead",
    "tests/test_mechanisms_odometry_rms.py::test_q4_with_the_runs_fractions_and_the_limited_lead",
    "tests/test_mechanisms_tight_integral.py::test_the_stretched_paths_effort_is_the_paths_plus_the_catch_up[IntegralController]",
    "tests/test_mechanisms_tight_integral.py::test_the_stretched_paths_effort_is_the_paths_plus_the_catch_up[KanayamaController]",
    "tests/test_mechanisms_tight_integral.py::test_the_stretched_paths_effort_is_the_paths_plus_the_catch_up[PIDController]",
    "tests/test_mechanisms_tight_integral.py::test_the_stretched_paths_effort_is_the_paths_plus_the_catch_up[SlidingModeController]",
)


def _selected_slow(config):
    """Whether the -m expression selects a test marked slow (`-m slow`, `-m "slow or not slow"`)."""
    expr = config.getoption("markexpr") or ""
    if "slow" not in expr:
        return False
    from _pytest.mark.expression import Expression   # how pytest itself reads -m

    return Expression.compile(expr).evaluate(lambda name, **_: name == "slow")


def pytest_collection_modifyitems(config, items):
    if _selected_slow(config):
        for item in items:
            if item.nodeid.startswith(SLOW):
                item.add_marker(pytest.mark.slow)   # so that `-m slow` selects them
        return
    skip = pytest.mark.skip(reason="slow: selected by `pytest -m slow`")
    for item in items:
        if item.nodeid.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
        if "slow" in item.keywords:
            item.add_marker(skip)


@contextlib.contextmanager
def _built_once(tmp_path_factory, name):
    """``with _built_once(f, "fmus") as (out, build):``: ``out`` shared by every worker of this run; ``build`` is
    True for the one that must fill it (under an exclusive lock the others wait on, so they see it whole)."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent      # pytest-of-USER/pytest-N/, shared by the workers (each has popen-gwK/ in it)
    out = root / f"shared-{name}"
    with open(root / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = out / ".complete"
        yield out, not done.exists()
        done.parent.mkdir(parents=True, exist_ok=True)
        done.touch()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    with _built_once(tmp_path_factory, "fmus") as (out, build):
        if build:
            build_fmus.build(out)
    return out


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir):
    return fmu_dir / "RoverPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir):
    return fmu_dir / "IntegralController.fmu"


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory):
    """tests/fmus/faulty_controller.py built with pythonfmu: fails on purpose at t >= fail_time.

    Built in a child process: once an FMU has run in this process, the name
    ``pythonfmu`` may be the copy bundled in that FMU (pythonfmu FMUs share
    sys.modules with their host), whose builder has no binaries to put in.
    """
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("faulty")
    script = Path(__file__).parent / "fmus" / "faulty_controller.py"
    subprocess.run([sys.executable, "-c", "import sys; from pathlib import Path; from pythonfmu import FmuBuilder; "
                    "FmuBuilder.build_FMU(Path(sys.argv[1]), dest=Path(sys.argv[2]))", str(script), str(out)],
                   check=True, capture_output=True)
    return out / "FaultyController.fmu"


@pytest.fixture(scope="session")
def faulty_fmu_with_loader(faulty_fmu, tmp_path_factory):
    """The faulty controller with rover-cosim's loader as its Linux binary (needs a C compiler)."""
    import shutil

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler: FMUs carry no loader")
    return build_fmus.install_loader(faulty_fmu, tmp_path_factory.mktemp("faulty_loader") / "FaultyController.fmu")


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory):
    """rover-cosim's FMI 3.0 FMUs (rover-cosim build --fmi 3), built once; skipped without pythonfmu3."""
    pytest.importorskip("pythonfmu3", reason="FMI 3.0 builds need pythonfmu3 (pip install '.[fmi3]')")
    from rover_cosim_build import fmi3

    with _built_once(tmp_path_factory, "fmus3") as (out, build):
        if build:
            fmi3.build(out)
    return out
