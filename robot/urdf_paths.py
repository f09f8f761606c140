"""Where the installed example-robot-data keeps Baxter's URDF and meshes."""

from __future__ import annotations

import functools
import importlib.metadata
from pathlib import Path

PACKAGE_PREFIX = "package://"


@functools.cache
def example_robot_data_share() -> Path:
    """The `share` folder of the installed example-robot-data distribution.

    Raises:
        FileNotFoundError: if the distribution or its Baxter files are missing.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data)") from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots" / "baxter_description").is_dir():
        raise FileNotFoundError(f"example-robot-data at {share} has no robots/baxter_description")
    return share


def baxter_urdf_path() -> Path:
    """Path of `baxter.urdf` inside the installed example-robot-data."""
    return example_robot_data_share() / "example-robot-data" / "robots" / "baxter_description" / "urdf" / "baxter.urdf"


def resolve_package_uri(uri: str) -> Path:
    """Turn `package://example-robot-data/...` (or a plain path) into a file path."""
    if uri.startswith(PACKAGE_PREFIX):
        return example_robot_data_share() / uri[len(PACKAGE_PREFIX) :]
    return Path(uri)


__all__ = ["PACKAGE_PREFIX", "baxter_urdf_path", "example_robot_data_share", "resolve_package_uri"]
