"""Static object-transfer-point (OTP) estimator: giver features -> tree ensemble -> (x, y, z).

Thesis 4.2 (seed text, lines 311-315): before a handover starts the robot estimates the OTP
from five features of the giver (`estimators.otp.static_features`); a tree ensemble maps them
to a 3-D OTP. The engine trains it on OTPs in the giver frame (`estimators.geometry.giver_frame`),
so it holds wherever the giver stands.

Model files (DESIGN.md "Model folder"): the training table ``static_training.csv``,
``static_settings.json`` and the fitted trees as arrays, ``static_trees.npz``
(`estimators.otp.tree_ensemble`: no pickle, and no scikit-learn needed to load or predict).
A folder without the trees (written before they were saved) is refitted from the table,
which is deterministic (fixed seed).
"""

from __future__ import annotations

import csv
import io
import json
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from estimators.io.files import atomic_write_bytes, atomic_write_text
from estimators.otp.static_features import DEFAULT_FEATURES, FEATURE_NAMES, check_features
from estimators.otp.tree_ensemble import TreeEnsemble
from robot.baxter import floor_z

if TYPE_CHECKING:  # scikit-learn loads only to fit: a saved model is evaluated from its arrays
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

TARGET_NAMES: tuple[str, ...] = ("otp_x", "otp_y", "otp_z")
SOURCES: tuple[str, ...] = ("recording", "synthetic")
TRAINING_FILE = "static_training.csv"
TREES_FILE = "static_trees.npz"
SETTINGS_FILE = "static_settings.json"
SETTINGS_FORMAT = "handover-console/static-otp"
SETTINGS_VERSION = 1
FEATURES_FRAME = "robot base (Baxter base link: x forward, y left, z up), heights above the floor"  # targets: the trainer's frame

EstimatorKind = Literal["extra_trees", "random_forest"]
ESTIMATOR_KINDS: tuple[str, ...] = ("extra_trees", "random_forest")

# Cross-validation candidates: (estimator kind, min_samples_leaf).
CV_CANDIDATES: tuple[tuple[str, int], ...] = (("extra_trees", 1), ("extra_trees", 3), ("random_forest", 1), ("random_forest", 3))
CV_FOLDS = 5
CV_TREES = 40  # fewer trees while choosing: the ranking of candidates settles long before 200


# --------------------------------------------------------------------------- validators


def check_targets(targets: np.ndarray, n_rows: int) -> np.ndarray:
    """Targets as shape (n, 3) finite, matching `n_rows` features, else ValueError."""
    y = np.asarray(targets, dtype=float)
    if y.ndim != 2 or y.shape != (n_rows, 3):
        raise ValueError(f"targets: expected shape ({n_rows}, 3) (OTP x, y, z), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("targets: expected finite OTP positions")
    return y


# --------------------------------------------------------------------------- model


def _make_estimator(
    kind: str, n_estimators: int, min_samples_leaf: int, seed: int
) -> ExtraTreesRegressor | RandomForestRegressor:
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

    cls = ExtraTreesRegressor if kind == "extra_trees" else RandomForestRegressor
    return cls(n_estimators=n_estimators, min_samples_leaf=min_samples_leaf, random_state=seed)


def _cross_validate(x: np.ndarray, y: np.ndarray, seed: int) -> dict[str, float]:
    from sklearn.model_selection import KFold

    """Mean held-out Euclidean OTP error (m) per candidate, keys 'kind/leafN'."""
    folds = KFold(n_splits=min(CV_FOLDS, x.shape[0]), shuffle=True, random_state=seed)
    scores: dict[str, float] = {}
    for kind, leaf in CV_CANDIDATES:
        errors = []
        for train, test in folds.split(x):
            est = _make_estimator(kind, CV_TREES, leaf, seed).fit(x[train], y[train])
            errors.append(np.linalg.norm(est.predict(x[test]) - y[test], axis=1))
        scores[f"{kind}/leaf{leaf}"] = float(np.concatenate(errors).mean())
    return scores


def _check_sources(sources: Sequence[str] | str, n: int) -> list[str]:
    out = [sources] * n if isinstance(sources, str) else list(sources)
    if len(out) != n:
        raise ValueError(f"sources: expected {n} labels (one per row), got {len(out)}")
    bad = sorted({s for s in out if s not in SOURCES})
    if bad:
        raise ValueError(f"sources: expected 'recording' or 'synthetic', got {', '.join(map(repr, bad))}")
    return out


@dataclass
class StaticOtpModel:
    """Tree ensemble from giver features (5,) to the static OTP (3,).

    The targets' frame is the caller's: the engine trains it on giver-frame OTPs
    (`estimators.learning.training`), so a giver standing anywhere around the robot is served.

    The kind of ensemble (extra trees or random forest) and the leaf size are chosen by
    5-fold cross-validation on the training rows (mean Euclidean error, :data:`CV_TREES`
    trees per candidate) unless given; on the synthetic population of synthetic_giver.py
    extra trees win (smoother averages over random splits), see ``cv_scores``.

    Attributes:
        kind: 'extra_trees' or 'random_forest' once fitted.
        n_estimators: trees in the final ensemble.
        min_samples_leaf: leaf size of the final ensemble.
        seed: random state of folds and trees (fits are deterministic).
        features: training features, shape (n, 5).
        targets: training OTPs, shape (n, 3).
        sources: per row 'recording' or 'synthetic'.
        cv_scores: candidate -> mean held-out error (m); empty when the kind was given.
        fit_seconds: wall time of the last fit of the final ensemble (s).
    """

    kind: str | None = None
    n_estimators: int = 200
    min_samples_leaf: int = 1
    seed: int = 0
    features: np.ndarray = field(default_factory=lambda: np.zeros((0, len(FEATURE_NAMES))))
    targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sources: list[str] = field(default_factory=list)
    cv_scores: dict[str, float] = field(default_factory=dict)
    fit_seconds: float = 0.0
    _trees: TreeEnsemble | None = field(default=None, repr=False)

    @property
    def is_fitted(self) -> bool:
        return self._trees is not None

    def fit(
        self,
        features: np.ndarray,
        targets: np.ndarray,
        seed: int = 0,
        n_estimators: int = 200,
        *,
        sources: Sequence[str] | str = "recording",
        kind: str = "auto",
        min_samples_leaf: int | None = None,
    ) -> StaticOtpModel:
        """Fit the ensemble.

        Parameters
        ----------
        features : array, shape (n, 5)
        targets : array, shape (n, 3)
            OTPs (m), in the frame the caller predicts in (the engine: the giver frame).
        seed : int
            Random state of the folds and the trees.
        n_estimators : int
            Trees of the final ensemble.
        sources : 'recording', 'synthetic' or one label per row
            Where each row came from (kept in the saved table).
        kind : 'auto', 'extra_trees' or 'random_forest'
            'auto' picks kind and leaf size by cross-validation (with >= 10 rows).
        min_samples_leaf : int or None
            Leaf size when `kind` is given (default 1).

        Returns
        -------
        self
        """
        x = check_features(features)
        y = check_targets(targets, x.shape[0])
        if x.shape[0] < 2:
            raise ValueError(f"features: expected at least 2 training rows, got {x.shape[0]}")
        if n_estimators < 1:
            raise ValueError(f"n_estimators: expected a positive number of trees, got {n_estimators}")
        if kind not in ("auto", *ESTIMATOR_KINDS):
            raise ValueError(f"kind: expected 'auto', 'extra_trees' or 'random_forest', got {kind!r}")
        self.sources = _check_sources(sources, x.shape[0])
        self.cv_scores = {}
        if kind == "auto" and x.shape[0] >= 10:
            self.cv_scores = _cross_validate(x, y, seed)
            best = min(self.cv_scores, key=self.cv_scores.__getitem__)
            chosen, leaf = best.split("/leaf")[0], int(best.split("/leaf")[1])
        else:
            chosen = "extra_trees" if kind == "auto" else kind
            leaf = 1 if min_samples_leaf is None else int(min_samples_leaf)
        self.kind, self.min_samples_leaf, self.n_estimators, self.seed = chosen, leaf, int(n_estimators), int(seed)
        self.features, self.targets = x.copy(), y.copy()
        self._refit()
        return self

    def _refit(self) -> None:
        start = time.perf_counter()
        assert self.kind is not None
        fitted = _make_estimator(self.kind, self.n_estimators, self.min_samples_leaf, self.seed).fit(self.features, self.targets)
        self._trees = TreeEnsemble.from_sklearn(fitted)
        self.fit_seconds = time.perf_counter() - start

    def _require_fitted(self) -> TreeEnsemble:
        if self._trees is None:
            raise ValueError("StaticOtpModel: not fitted, expected fit() or load() first")
        return self._trees

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Static OTP, shape (3,) for features (5,), or (n, 3) for (n, 5), in the targets' frame."""
        x = check_features(features)
        out = self._require_fitted().predict(x)
        return out[0] if np.ndim(features) == 1 else out

    def predict_with_spread(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and spread of the trees' OTPs.

        Parameters
        ----------
        features : array, shape (5,) or (n, 5)

        Returns
        -------
        mean : array, shape (3,) or (n, 3)
            Equal to :meth:`predict`.
        std : array, shape (3,) or (n, 3)
            Standard deviation over the trees (m): a rough uncertainty.
        """
        x = check_features(features)
        per_tree = self._require_fitted().per_tree(x)  # (trees, n, 3)
        mean, std = per_tree.mean(axis=0), per_tree.std(axis=0)
        return (mean[0], std[0]) if np.ndim(features) == 1 else (mean, std)

    def settings(self, frame: str | None = None) -> dict[str, object]:
        """The JSON settings that, with the table, rebuild this model; `frame` says the targets' frame (default: the features')."""
        return {
            "format": SETTINGS_FORMAT,
            "version": SETTINGS_VERSION,
            "estimator": self.kind,
            "n_estimators": self.n_estimators,
            "min_samples_leaf": self.min_samples_leaf,
            "seed": self.seed,
            "feature_names": list(FEATURE_NAMES),
            "target_names": list(TARGET_NAMES),
            "frame": frame if frame is not None else f"features: {FEATURES_FRAME}",
            "floor_z": floor_z(),
            "defaults": dict(DEFAULT_FEATURES),
            "cv_mean_error_m": dict(self.cv_scores),
            "n_rows": int(self.features.shape[0]),
        }

    def save(self, folder: str | Path, frame: str | None = None) -> Path:
        """Write ``static_training.csv``, ``static_trees.npz`` and ``static_settings.json`` (with `frame`, see :meth:`settings`) into `folder`.

        Returns:
            The folder.
        """
        trees = self._require_fitted()
        folder = Path(folder)
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow([*FEATURE_NAMES, *TARGET_NAMES, "source"])
        for x, y, s in zip(self.features, self.targets, self.sources):
            # repr: shortest exact text of a double, so the refit sees the same numbers.
            writer.writerow([*(repr(float(v)) for v in x), *(repr(float(v)) for v in y), s])
        atomic_write_text(folder / TRAINING_FILE, out.getvalue())
        npz = io.BytesIO()
        np.savez_compressed(npz, **trees.to_arrays())  # type: ignore[arg-type]  # numpy's stub checks **arrays against its allow_pickle flag
        atomic_write_bytes(folder / TREES_FILE, npz.getvalue())
        atomic_write_text(folder / SETTINGS_FILE, json.dumps(self.settings(frame), indent=2) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> StaticOtpModel:
        """Rebuild a saved model from its trees (``static_trees.npz``), else by refitting on its table.

        Refitting is deterministic (the same seed gives the same trees): a model folder
        written before the trees were saved loads as it did, only slower (``fit_seconds``).

        Raises:
            FileNotFoundError: when a file is missing.
            ValueError: naming the file and what is wrong in it.
        """
        folder = Path(folder)
        settings_path, table_path = folder / SETTINGS_FILE, folder / TRAINING_FILE
        try:
            settings = json.loads(settings_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise ValueError(f"{settings_path}: line {err.lineno}: invalid JSON ({err.msg})") from None
        if not isinstance(settings, dict) or settings.get("format") != SETTINGS_FORMAT:
            raise ValueError(f'{settings_path}: expected a JSON object with "format": "{SETTINGS_FORMAT}"')
        if settings.get("estimator") not in ESTIMATOR_KINDS:
            raise ValueError(
                f"{settings_path}: field 'estimator': expected 'extra_trees' or 'random_forest', got {settings.get('estimator')!r}"
            )
        if list(settings.get("feature_names", FEATURE_NAMES)) != list(FEATURE_NAMES):
            raise ValueError(
                f"{settings_path}: field 'feature_names': expected {list(FEATURE_NAMES)}, got {settings.get('feature_names')!r}"
            )
        features, targets, sources = _read_table(table_path)
        model = cls(
            kind=str(settings["estimator"]),
            n_estimators=int(settings.get("n_estimators", 200)),
            min_samples_leaf=int(settings.get("min_samples_leaf", 1)),
            seed=int(settings.get("seed", 0)),
            features=features,
            targets=targets,
            sources=sources,
            cv_scores={str(k): float(v) for k, v in dict(settings.get("cv_mean_error_m", {})).items()},
        )
        trees_path = folder / TREES_FILE
        if not trees_path.exists():
            model._refit()
            return model
        try:
            with np.load(trees_path, allow_pickle=False) as npz:
                arrays = {k: np.array(npz[k]) for k in npz.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:  # a truncated archive is a BadZipFile
            raise ValueError(f"{trees_path}: not a readable NPZ file of trees ({err})") from None
        trees = TreeEnsemble.from_arrays(arrays, str(trees_path))
        if (
            trees.n_trees != model.n_estimators
            or trees.value.shape[1] != len(TARGET_NAMES)
            or trees.feature.max() >= len(FEATURE_NAMES)
        ):
            raise ValueError(
                f"{trees_path}: expected {model.n_estimators} trees over {len(FEATURE_NAMES)} features with {len(TARGET_NAMES)} outputs, as {settings_path.name} says"
            )
        model._trees = trees
        return model


def _read_table(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read ``static_training.csv`` -> (features (n, 5), targets (n, 3), sources)."""
    rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    expected = [*FEATURE_NAMES, *TARGET_NAMES, "source"]
    if not rows:
        raise ValueError(f"{path}: line 1: empty file, expected the header {','.join(expected)}")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in expected if c not in header]
    if missing:
        raise ValueError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
    cols = [header.index(c) for c in (*FEATURE_NAMES, *TARGET_NAMES)]
    src_col = header.index("source")
    values, sources = [], []
    for line, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        try:
            values.append([float(row[c]) for c in cols])
        except (ValueError, IndexError):
            raise ValueError(f"{path}: line {line}: expected numbers in {', '.join(expected[:-1])}") from None
        sources.append(row[src_col].strip() if src_col < len(row) else "")
    arr = np.array(values, dtype=float).reshape(-1, len(cols))
    try:
        sources = _check_sources(sources, arr.shape[0])
        x = check_features(arr[:, : len(FEATURE_NAMES)])
        y = check_targets(arr[:, len(FEATURE_NAMES) :], x.shape[0])
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    return x, y, sources


__all__ = [
    "CV_CANDIDATES",
    "CV_FOLDS",
    "CV_TREES",
    "ESTIMATOR_KINDS",
    "EstimatorKind",
    "FEATURES_FRAME",
    "SETTINGS_FILE",
    "SETTINGS_FORMAT",
    "SETTINGS_VERSION",
    "SOURCES",
    "StaticOtpModel",
    "TARGET_NAMES",
    "TRAINING_FILE",
    "TREES_FILE",
    "check_targets",
]
