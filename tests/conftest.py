"""Shared fixtures: paths of the real recordings shipped in static/."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the console sets it (see console.cli.single_threaded_blas)

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
STATIC = REPO / "static"
DEMOS = STATIC / "demonstrations"
KINECT_STUDY = STATIC / "kinect_study"
TIMED_REACHES = STATIC / "timed_reaches"


@pytest.fixture(scope="session")
def demo_paths() -> list[Path]:
    return sorted(DEMOS.glob("demo_*.csv"))


# The session's roscore for the ROS tests (one per test session: rospy allows one master per process).
from ros_fixtures import roscore  # noqa: E402, F401
