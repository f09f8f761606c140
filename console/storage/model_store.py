"""The console's models: the shipped default plus the models trained in the console.

Each trained model is a model folder (`estimators.io.model_folder`) named `NAME-YYYYmmdd-HHMMSS`
in the store's folder, written atomically by `save_model` (hidden temporary folder, then a
rename), and never replaced: a new training gets a new folder. The shipped default model is
always listed first and cannot be overwritten or deleted from here.
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
import threading
from dataclasses import dataclass, replace
from pathlib import Path

from console.storage.recorder import one_line
from console.storage.user_folders import path_inside, safe_name
from estimators.io.model_folder import DEFAULT_MODEL_DIR, HandoverModel, load_model, save_model


@dataclass(frozen=True)
class ModelEntry:
    """One model the Training panel lists.

    Attributes:
        name: the model's display name (its `name` field; the folder name when unreadable).
        path: the model folder.
        created: ISO 8601 creation time from the model's training summary ("" when unknown).
        n_recordings: reaches it was trained on (0 when unknown).
        is_default: the shipped default model (read-only).
        error: one line saying why the folder cannot be loaded, None when it can.
    """

    name: str
    path: Path
    created: str = ""
    n_recordings: int = 0
    is_default: bool = False
    error: str | None = None


def _signature(folder: Path) -> tuple[tuple[str, int, int], ...]:
    """(file name, size, mtime) of every file of a model folder: changes when any file does."""
    out = []
    for p in sorted(folder.iterdir()):
        try:
            st = p.stat()
        except OSError:
            continue
        out.append((p.name, st.st_size, st.st_mtime_ns))
    return tuple(out)


class ModelStore:
    """Trained models in `folder` (created when the first one is saved), plus the shipped default.

    Args:
        folder: where models trained in the console are saved.
        default_dir: the shipped default model folder.
    """

    def __init__(self, folder: str | os.PathLike[str], default_dir: str | os.PathLike[str] = DEFAULT_MODEL_DIR) -> None:
        self.folder = Path(folder)
        self.default_dir = Path(default_dir)
        self._lock = threading.Lock()
        # path -> (signature, entry): `entries()` loads each folder fully (a tampered NPZ is
        # only found that way, ~0.15 s each), so unchanged folders are not loaded again.
        self._cache: dict[Path, tuple[object, ModelEntry]] = {}

    def save(self, model: HandoverModel, name: str) -> ModelEntry:
        """Save `model` as `folder/NAME-YYYYmmdd-HHMMSS/` (a `-2`, `-3` suffix if taken).

        The saved model's display name is the cleaned `name`; `model` itself is not changed.

        Raises:
            ValueError: for a bad name (see `safe_name`) or a path that would be the default model.
            OSError: when the disk refuses the write (nothing partial is left under the name).
        """
        clean = safe_name(name)
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        with self._lock:  # two saves in the same second must not pick the same folder
            for k in range(1, 1000):
                path = path_inside(self.folder, f"{clean}-{stamp}" + ("" if k == 1 else f"-{k}"))
                if not (path.exists() or path.is_symlink()):
                    break
            else:
                raise OSError(f"{self.folder}: no free folder name for {clean!r}")
            if self._is_default(path):
                raise ValueError(f"{path}: is the shipped default model, which cannot be overwritten")
            save_model(replace(model, name=clean), path)
        return self._entry(path, is_default=False)

    def entries(self) -> list[ModelEntry]:
        """The default model first, then the store's models, newest first.

        Folders that cannot be loaded (missing file, corrupted NPZ / JSON) are listed with
        `error` rather than raising; hidden folders (saves in progress) are skipped.
        """
        out = [self._entry(self.default_dir, is_default=True)]
        if self.folder.is_dir():
            found = []
            for p in self.folder.iterdir():
                if p.name.startswith(".") or not p.is_dir() or self._is_default(p):
                    continue
                found.append(self._entry(p, is_default=False))
            # Newest first; folder names carry the time stamp, so they break ties and order unreadable ones.
            found.sort(key=lambda e: (e.created, e.path.name), reverse=True)
            out += found
        return out

    def load(self, entry: ModelEntry) -> HandoverModel:
        """Load an entry's model (a fresh object each call: the engine may change it).

        Raises:
            ModelFolderError: naming the file that is missing or wrong.
        """
        return load_model(entry.path)

    def delete(self, entry: ModelEntry) -> None:
        """Delete a model trained in the console.

        The folder is first renamed to a hidden name, so it disappears from listings at once
        and a crash half-way leaves no half-deleted model listed.

        Raises:
            ValueError: for the default model or a folder that is not directly in the store.
        """
        path = Path(entry.path)
        if entry.is_default or self._is_default(path):
            raise ValueError("the shipped default model cannot be deleted")
        if path.is_symlink() or path.resolve().parent != self.folder.resolve() or path.name.startswith("."):
            raise ValueError(f"{path}: not a model folder of this store ({self.folder})")
        hidden = path.with_name(f".deleting-{path.name}")
        path.rename(hidden)
        shutil.rmtree(hidden)
        with self._lock:
            self._cache.pop(path, None)

    def _is_default(self, path: Path) -> bool:
        return path.resolve() == self.default_dir.resolve()

    def _entry(self, path: Path, is_default: bool) -> ModelEntry:
        try:
            sig: object = _signature(path)
        except OSError as err:
            return ModelEntry(path.name, path, is_default=is_default, error=one_line(err))
        with self._lock:
            hit = self._cache.get(path)
        if hit is not None and hit[0] == sig:
            return hit[1]
        try:
            model = load_model(path)
        except Exception as err:  # ModelFolderError names the file; anything else must not break the list
            entry = ModelEntry(path.name, path, is_default=is_default, error=one_line(err))
        else:
            recordings = model.info.get("recordings")
            entry = ModelEntry(
                name=model.name,
                path=path,
                created=str(model.info.get("created", "")),
                n_recordings=len(recordings) if isinstance(recordings, list) else 0,
                is_default=is_default,
            )
        with self._lock:
            self._cache[path] = (sig, entry)
        return entry


__all__ = ["ModelEntry", "ModelStore"]
