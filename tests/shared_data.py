"""Where the shared real data sets are (`../shared/data` beside the checkout, as CI lays it out).

The ipromps set (163 recordings, 18 MB) and the full Kinect study are not shipped in the
package; tests that measure on them find them here. `HANDOVER_SHARED_DATA` overrides the path.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("HANDOVER_SHARED_DATA", ROOT.parent / "shared" / "data"))


def shared(name: str) -> Path:
    """A data set folder of ../shared/data; the test is skipped (saying where it looked) if absent."""
    folder = SHARED_DATA / name
    if not folder.is_dir():
        pytest.skip(f"shared data set {folder} is not here (set HANDOVER_SHARED_DATA)")
    return folder
