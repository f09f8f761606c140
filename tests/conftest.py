"""Shared fixtures: paths of the real recordings shipped in static/."""

from __future__ import annotations

import os
import socket

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the console sets it (see console.cli.single_threaded_blas)

from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
STATIC = REPO / "static"
DEMOS = STATIC / "demonstrations"
KINECT_STUDY = STATIC / "kinect_study"
TIMED_REACHES = STATIC / "timed_reaches"


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now (every network test stays on loopback)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def demo_paths() -> list[Path]:
    return sorted(DEMOS.glob("demo_*.csv"))


# ---------------------------------------------------------------------------- browsers
@pytest.fixture(scope="module")
def playwright() -> Iterator[object]:
    """Playwright for one test module (the browser tests' modules skip themselves without Chromium)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="module")
def browser(playwright: object) -> Iterator[object]:
    """Headless Chromium (/usr/bin/chromium, software WebGL) for one test module."""
    from browser_support import CHROMIUM, CHROMIUM_ARGS

    b = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)  # type: ignore[attr-defined]  # Playwright's object
    try:
        yield b
    finally:
        b.close()


# The session's roscore for the ROS tests (one per test session: rospy allows one master per process).
from ros_fixtures import roscore, session_roscore  # noqa: E402, F401

# ---------------------------------------------------------------------------- the fast tier
# `pytest -m "not slow"` leaves these out: whole modules that start browsers, consoles in
# subprocesses, ROS masters or whole shared data sets, and single tests that take seconds
# (measured with --durations on the 2-core target). A name here that matches no collected
# test is an error, so a renamed test cannot silently join the fast tier.
SLOW_MODULES = frozenset(
    {
        "test_bad_files",
        "test_console_browser",
        "test_console_kinect_study",
        "test_console_operator",
        "test_console_smoke",
        "test_eval_commands",
        "test_load",
        "test_network_binding",
        "test_queue_browser",
        "test_ros_arm",
        "test_ros_holds",
        "test_ros_publisher",
        "test_ros_tf",
        "test_shared_accuracy",
    }
)
SLOW_TESTS = frozenset(
    {
        "test_annotated_streams.py::test_the_shipped_model_detects_most_study_handovers_pinned",
        "test_cli.py::test_bad_input_is_one_line",
        "test_cli.py::test_one_wording_for_a_missing_file",
        "test_collaboration.py::test_eval_collaboration_command",
        "test_console_bench.py::test_bench_browsers_run_at_low_priority_in_their_own_scheduler_groups",
        "test_collaboration.py::test_reach_policy_shortens_the_wait_of_a_reluctant_giver",
        "test_console_storage.py::test_recorded_demonstrations_load_and_train_with_the_cli",
        "test_console_storage.py::test_sigkill_while_saving_keeps_saved_recordings_and_hides_partial_files",
        "test_console_storage.py::test_training_job_trains_evaluates_and_saves",
        "test_engine.py::test_dynamic_and_integrated_beat_the_current_hand_up_to_60_percent",
        "test_engine.py::test_giver_frame_generalises_to_other_positions",
        "test_engine.py::test_static_helps_early_on_the_simulated_giver",
        "test_eval_accuracy_protocols.py::test_annotated_streams_are_scored_against_their_otps_with_detection",
        "test_eval_accuracy_protocols.py::test_holdout_trains_on_one_session_and_reports_both_baselines",
        "test_live_robustness.py::test_hostile_frames_never_crash_the_pipeline_or_leave_the_limits",
        "test_live_robustness.py::test_osc_stream_with_junk_reaches_the_engine_and_stays_finite",
        "test_osc_listener.py::test_fuzz_garbage_between_frames_leaves_the_frames_intact",
        "test_osc_listener.py::test_fuzz_packet_handler_never_raises_and_delivers_only_finite_joints",
        "test_osc_listener.py::test_study_stream_round_trips_over_udp",
        "test_reach.py::test_commands_stay_within_limits_for_any_otp",
        "test_response_time.py::test_integrated_beats_the_baseline_on_the_shared_demonstrations",
        "test_response_time.py::test_integrated_beats_the_robot_frame_baseline_when_taught_at_b",
        "test_scheduler.py::test_eval_scheduling_command",
    }
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    seen: set[str] = set()
    for item in items:
        module = item.path.stem
        name = f"{item.path.name}::{getattr(item, 'originalname', item.name)}"  # parametrized tests by their function
        if module in SLOW_MODULES or name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
        seen.update({module, name})
    unknown = sorted((SLOW_MODULES | SLOW_TESTS) - seen)
    if unknown and _whole_suite(config):
        raise pytest.UsageError(f"tests/conftest.py lists slow tests that do not exist: {', '.join(unknown)}")


def _whole_suite(config: pytest.Config) -> bool:
    """True when the run collects the whole tests/ folder (only then must every listed name exist)."""
    args = [a for a in config.args if not a.startswith("-")]
    return not args or all(Path(a).resolve() == Path(__file__).resolve().parent for a in args)
