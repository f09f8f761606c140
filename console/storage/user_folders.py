"""Where the console keeps the operator's files, and how a name typed in the GUI becomes a path.

Recordings and trained models live in the user's data folder
(`$XDG_DATA_HOME/handover-console/{recordings,models}`, default `~/.local/share/...`), never
inside the installed package: a package folder may be read-only, is replaced on upgrade, and
must keep the shipped defaults exactly as shipped.

A name typed in the browser is untrusted input: `safe_name` allows a small alphabet only and
`path_inside` checks, after resolving symlinks, that the file it names stays in its folder.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

APP_FOLDER = "handover-console"
MAX_NAME_LENGTH = 64
# Windows device names: harmless on Linux, but a recording folder is often copied to a
# Windows share, where `CON.csv` cannot be created or opened.
RESERVED_NAMES = frozenset({"con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)), *(f"lpt{i}" for i in range(10))})
_ALLOWED = re.compile(r"[A-Za-z0-9._-]+")
_SUFFIX = re.compile(r"(\.[A-Za-z0-9_-]+)*")
ALLOWED_TEXT = f"use 1-{MAX_NAME_LENGTH} letters A-Z a-z, digits, '-', '_' or '.' (spaces become '_'), not starting with '.'"

# The project's own folders (installed or checked out): defaults must never point in here.
_PACKAGE_DIRS = tuple(Path(__file__).resolve().parents[2] / p for p in ("console", "estimators", "robot", "static"))


def user_data_dir() -> Path:
    """The console's data folder: `$XDG_DATA_HOME/handover-console` or `~/.local/share/handover-console`.

    Per the XDG base directory spec a relative `$XDG_DATA_HOME` is ignored.

    Raises:
        ValueError: if that folder lies inside the project's installed package folders.
    """
    xdg = os.environ.get("XDG_DATA_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".local" / "share"
    folder = base / APP_FOLDER
    resolved = folder.resolve()
    for pkg in _PACKAGE_DIRS:
        if resolved == pkg or pkg in resolved.parents:
            raise ValueError(
                f"user data folder {folder} is inside the installed package ({pkg}); set XDG_DATA_HOME to a folder of your own"
            )
    return folder


def default_recordings_dir() -> Path:
    """Default folder of recordings made in the console (not created here)."""
    return user_data_dir() / "recordings"


def default_models_dir() -> Path:
    """Default folder of models trained in the console (not created here)."""
    return user_data_dir() / "models"


def safe_name(text: str) -> str:
    """Check a file name typed by the operator and return it cleaned.

    Leading and trailing whitespace is stripped and inner spaces become `_`; the result must
    be 1..MAX_NAME_LENGTH characters from `A-Z a-z 0-9 - _ .`, must not start with `.`
    (hidden files are the project's temporary files), contain `..`, end with `.`, or be a
    reserved device name (`CON`, `NUL`, `COM1`, ...).

    Raises:
        ValueError: one line saying what was wrong and what is allowed.
        TypeError: if `text` is not a str.
    """
    if not isinstance(text, str):
        raise TypeError(f"name: expected text, got {type(text).__name__}")
    name = text.strip().replace(" ", "_")
    shown = repr(text)[:80]
    if not name:
        problem = "is empty"
    elif "\0" in name:
        problem = "contains a NUL character"
    elif "/" in name or "\\" in name or (os.altsep and os.altsep in name):
        problem = "contains a path separator"
    elif ".." in name:
        problem = "contains '..'"
    elif name.startswith("."):
        problem = "starts with '.'"
    elif not _ALLOWED.fullmatch(name):
        bad = sorted({c for c in name if not _ALLOWED.fullmatch(c)})
        problem = f"contains {', '.join(repr(c) for c in bad[:5])}"
    elif len(name) > MAX_NAME_LENGTH:
        problem = f"has {len(name)} characters"
    elif name.endswith("."):
        problem = "ends with '.'"
    elif name.split(".")[0].lower() in RESERVED_NAMES:
        problem = "is a reserved device name"
    else:
        return name
    raise ValueError(f"name {shown} {problem}: {ALLOWED_TEXT}")


def path_inside(folder: str | os.PathLike[str], name: str, suffix: str = "") -> Path:
    """`folder / (safe_name(name) + suffix)`, checked to stay inside `folder`.

    The check resolves symlinks (of the file and of the folder), so a link named like the
    file that points elsewhere is refused. What is checked is the state of the disk now; the
    caller writes right after.

    Args:
        folder: the folder the file must be in (need not exist yet).
        name: the operator's name for it (see `safe_name`).
        suffix: e.g. ".csv", or "" for a folder.

    Returns:
        The unresolved path `folder / (name + suffix)`.

    Raises:
        ValueError: for a bad name or suffix, or a path that resolves outside `folder`.
    """
    clean = safe_name(name)
    if not _SUFFIX.fullmatch(suffix):
        raise ValueError(f"suffix {suffix!r}: expected '' or something like '.csv'")
    folder = Path(folder)
    path = folder / f"{clean}{suffix}"
    root = folder.resolve()
    target = path.resolve()
    if target.parent != root:
        raise ValueError(f"{path}: resolves to {target}, outside {root} (a symlink?); choose another name")
    return path


__all__ = [
    "missing_file",
    "ALLOWED_TEXT",
    "MAX_NAME_LENGTH",
    "default_models_dir",
    "default_recordings_dir",
    "path_inside",
    "safe_name",
    "user_data_dir",
]


def missing_file(path: str | os.PathLike[str], folder_too: bool = False) -> str:
    """The one wording for a path that is not there, used by every command and panel.

    Args:
        folder_too: the path may name a folder as well (e.g. `handover check PATH`).
    """
    return f"{os.fspath(path)}: no such file" + (" or folder" if folder_too else "")
