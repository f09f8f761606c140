"""Shared fixtures: paths of the real recordings shipped in static/."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
STATIC = REPO / "static"
DEMOS = STATIC / "demonstrations"
KINECT_STUDY = STATIC / "kinect_study"
TIMED_REACHES = STATIC / "timed_reaches"


@pytest.fixture(scope="session")
def demo_paths() -> list[Path]:
    return sorted(DEMOS.glob("demo_*.csv"))
