"""Static object-transfer-point (OTP) estimator: giver features -> tree ensemble -> (x, y, z).

Thesis 4.2 (seed text, lines 311-315): before a handover starts the robot estimates the OTP
from the giver's relative orientation O_RH (angle from position B), the interpersonal
distance d_RH, the eye height h_E and the arm length l_arm; chapter 3 (line 208) adds the
initial wrist height h_Wi. A tree ensemble maps the five features to a 3-D OTP; the engine
trains it on OTPs in the giver frame (`estimators.giver_frame`), so it holds wherever the
giver stands.

Features are read from skeleton joints that are already in the robot base frame, taken in
the frames before the reach starts. Heights are above the floor; the floor lies at
:func:`floor_z` in the base frame (the lowest point of Baxter's pedestal in the URDF).

Model files (DESIGN.md "Model folder"): the training table ``static_training.csv`` plus
``static_settings.json``. No pickle: :meth:`StaticOtpModel.load` refits the ensemble from
the table, which is deterministic (fixed seed) and fast (well under a second for a few
hundred rows).

Real kinesthetic demonstrations (``static/demonstrations``) track only the giver's right
hand: orientation and distance then come from the hand (shifted by
:data:`HAND_AHEAD_OF_BODY_M`), wrist height from the hand, and eye height and arm length fall
back to :data:`DEFAULT_FEATURES` (or to the sidecar's giver measurements when present).
That is expected: such rows mostly teach the model the OTPs of an average giver.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.model_selection import KFold

from estimators.files import atomic_write_text
from estimators.recordings import Recording
from robot.urdf_paths import example_robot_data_share

FEATURE_NAMES: tuple[str, ...] = ("orientation_rad", "distance_m", "eye_height_m", "arm_length_m", "wrist_height_m")
TARGET_NAMES: tuple[str, ...] = ("otp_x", "otp_y", "otp_z")
SOURCES: tuple[str, ...] = ("recording", "synthetic")
TRAINING_FILE = "static_training.csv"
SETTINGS_FILE = "static_settings.json"
SETTINGS_FORMAT = "handover-console/static-otp"
SETTINGS_VERSION = 1
FEATURES_FRAME = "robot base (Baxter base link: x forward, y left, z up), heights above the floor"  # targets: the trainer's frame

EstimatorKind = Literal["extra_trees", "random_forest"]
ESTIMATOR_KINDS: tuple[str, ...] = ("extra_trees", "random_forest")

# Lowest vertex of `pedestal_link_collision.DAE` (pedestal frame == base frame in the URDF,
# joint `pedestal_fixed` at the origin): the pedestal's feet stand on the floor.
FLOOR_Z_FALLBACK_M = -0.92418
# The Kinect/NI mate `head` joint is the centre of the head, a little above the eyes
# (anthropometric tables: eye level 0.936 H, head centre about 0.945 H for H = 1.7 m).
HEAD_ABOVE_EYES_M = 0.02
# A hand held at rest (object in hand, beside the hip) is about this far in front of the
# body's vertical axis; added to the hand's distance when the hand is all we see.
HAND_AHEAD_OF_BODY_M = 0.10
# Eye height as a fraction of stature (Drillis & Contini segment table, as in Winter,
# "Biomechanics and motor control of human movement"); used with a sidecar's giver height.
EYE_HEIGHT_RATIO = 0.936

# Fallbacks when a recording cannot provide a feature:
# - orientation 0: position B, straight in front of the robot (thesis line 178);
# - distance 1.16 m: the study's giver-robot distance, 116 +/- 20 cm (thesis line 178);
# - eye height 1.573 m, arm length 0.558 m, wrist height 0.866 m: a giver of 1.68 m (the
#   synthetic population's mean stature) with the segment ratios of synthetic_giver.py.
DEFAULT_FEATURES: dict[str, float] = {
    "orientation_rad": 0.0,
    "distance_m": 1.16,
    "eye_height_m": 1.573,
    "arm_length_m": 0.558,
    "wrist_height_m": 0.866,
}
# Values outside these ranges are tracking glitches, not people: they fall back to defaults.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "orientation_rad": (-math.pi, math.pi),
    "distance_m": (0.2, 4.0),
    "eye_height_m": (0.8, 2.2),
    "arm_length_m": (0.3, 1.0),
    "wrist_height_m": (0.2, 2.0),
}

# Cross-validation candidates: (estimator kind, min_samples_leaf).
CV_CANDIDATES: tuple[tuple[str, int], ...] = (("extra_trees", 1), ("extra_trees", 3), ("random_forest", 1), ("random_forest", 3))
CV_FOLDS = 5
CV_TREES = 40  # fewer trees while choosing: the ranking of candidates settles long before 200


# --------------------------------------------------------------------------- floor


@functools.cache
def floor_z() -> float:
    """Height of the floor in Baxter's base frame (m, negative: the base is above the floor).

    Read from the lowest vertex of the pedestal's collision mesh in the installed URDF
    package; :data:`FLOOR_Z_FALLBACK_M` (-0.92418 m, the same number) when the file cannot
    be read.
    """
    try:
        mesh = example_robot_data_share() / "example-robot-data" / "robots" / "baxter_description" / "meshes" / "base" / "pedestal_link_collision.DAE"
        root = ET.parse(mesh).getroot()
        ns = root.tag.split("}")[0] + "}" if root.tag.startswith("{") else ""
        zs = [
            np.asarray(arr.text.split(), dtype=float).reshape(-1, 3)[:, 2].min()
            for arr in root.iter(f"{ns}float_array")
            if "position" in arr.attrib.get("id", "").lower() and arr.text
        ]
        unit = root.find(f".//{ns}unit")
        scale = float(unit.attrib.get("meter", 1.0)) if unit is not None else 1.0
        if zs:
            return float(min(zs) * scale)
    except (OSError, ET.ParseError, ValueError):
        pass
    return FLOOR_Z_FALLBACK_M


# --------------------------------------------------------------------------- validators


def check_hand(hand: str) -> Literal["right", "left"]:
    """Raise ValueError unless `hand` is 'right' or 'left'."""
    if hand not in ("right", "left"):
        raise ValueError(f"hand: expected 'right' or 'left', got {hand!r}")
    return hand  # type: ignore[return-value]


def check_defaults(defaults: Mapping[str, float]) -> dict[str, float]:
    """Raise ValueError unless `defaults` has a finite number for every feature name."""
    missing = [n for n in FEATURE_NAMES if n not in defaults]
    if missing:
        raise ValueError(f"defaults: missing {', '.join(missing)} (expected all of {', '.join(FEATURE_NAMES)})")
    out = {n: float(defaults[n]) for n in FEATURE_NAMES}
    bad = [n for n, v in out.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"defaults: {', '.join(bad)} must be finite numbers")
    return out


def check_features(features: np.ndarray) -> np.ndarray:
    """Features as shape (n, 5); accepts (5,) or (n, 5) finite values, else ValueError."""
    x = np.asarray(features, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES):
        raise ValueError(f"features: expected shape (5,) or (n, 5) with columns {', '.join(FEATURE_NAMES)}, got shape {np.shape(features)}")
    if not np.all(np.isfinite(x)):
        raise ValueError("features: expected finite values (giver_features replaces missing ones by defaults)")
    return x


def check_targets(targets: np.ndarray, n_rows: int) -> np.ndarray:
    """Targets as shape (n, 3) finite, matching `n_rows` features, else ValueError."""
    y = np.asarray(targets, dtype=float)
    if y.ndim != 2 or y.shape != (n_rows, 3):
        raise ValueError(f"targets: expected shape ({n_rows}, 3) (OTP x, y, z), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("targets: expected finite OTP positions")
    return y


# --------------------------------------------------------------------------- features


def _as_rows(value: np.ndarray) -> np.ndarray:
    """Joint positions (3,) or (n, 3) as shape (n, 3)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"joint positions: expected shape (3,) or (n, 3), got {np.shape(value)}")
    return arr


def _finite_rows(joints: Mapping[str, np.ndarray], *names: str) -> list[np.ndarray] | None:
    """Rows where all the named joints are tracked, one (k, 3) array per name; None if none."""
    arrays = [joints.get(n) for n in names]
    if any(a is None for a in arrays):
        return None
    rows = [_as_rows(a) for a in arrays]  # type: ignore[arg-type]
    n = min(r.shape[0] for r in rows)
    rows = [r[-n:] for r in rows]  # align on the latest frames when lengths differ
    ok = np.all([np.all(np.isfinite(r), axis=1) for r in rows], axis=0)
    if not np.any(ok):
        return None
    return [r[ok] for r in rows]


def _mean_point(joints: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    """Average position (3,) of a joint over its tracked frames, or None."""
    rows = _finite_rows(joints, name)
    return None if rows is None else rows[0].mean(axis=0)


def _giver_point(joints: Mapping[str, np.ndarray], hand: str) -> tuple[np.ndarray | None, float]:
    """Where the giver is: shoulder midpoint, else head, else the handing hand.

    Returns:
        (point (3,) or None, extra distance in metres to add for the hand fallback).
    """
    shoulders = _finite_rows(joints, "left_shoulder", "right_shoulder")
    if shoulders is not None:
        return 0.5 * (shoulders[0] + shoulders[1]).mean(axis=0), 0.0
    head = _mean_point(joints, "head")
    if head is not None:
        return head, 0.0
    hand_point = _mean_point(joints, f"{hand}_hand")
    return hand_point, HAND_AHEAD_OF_BODY_M


def _plausible(name: str, value: float | None, defaults: Mapping[str, float]) -> float:
    lo, hi = PLAUSIBLE_RANGES[name]
    if value is None or not math.isfinite(value) or not lo <= value <= hi:
        return float(defaults[name])
    return float(value)


def giver_features(joints: Mapping[str, np.ndarray], hand: str, defaults: Mapping[str, float] = DEFAULT_FEATURES) -> np.ndarray:
    """The five static-OTP features of a giver from skeleton joints in the robot base frame.

    Parameters
    ----------
    joints : mapping joint name -> array, shape (3,) or (n, 3)
        Positions in the robot base frame (m) at, or over the frames before, the reach;
        several frames are averaged ignoring untracked (NaN) rows.
    hand : 'right' or 'left'
        The giver's handing hand.
    defaults : mapping feature name -> value
        Used for every feature the joints cannot provide (missing, NaN or implausible).

    Returns
    -------
    features : array, shape (5,)
        ``orientation_rad`` (atan2(y, x) of the giver about the robot's vertical axis, 0 at
        position B), ``distance_m`` (horizontal giver-robot distance), ``eye_height_m`` (head
        z - :data:`HEAD_ABOVE_EYES_M` above the floor), ``arm_length_m`` (shoulder-elbow +
        elbow-hand of the handing side), ``wrist_height_m`` (handing hand above the floor).
    """
    hand = check_hand(hand)
    defaults = check_defaults(defaults)
    floor = floor_z()
    point, extra = _giver_point(joints, hand)
    orientation = distance = None
    if point is not None:
        orientation = math.atan2(point[1], point[0])
        distance = math.hypot(point[0], point[1]) + extra
    head = _mean_point(joints, "head")
    eye = None if head is None else head[2] - HEAD_ABOVE_EYES_M - floor
    arm_rows = _finite_rows(joints, f"{hand}_shoulder", f"{hand}_elbow", f"{hand}_hand")
    arm = None
    if arm_rows is not None:
        s, e, h = arm_rows
        # Median over frames: a glitchy frame must not stretch the arm.
        arm = float(np.median(np.linalg.norm(s - e, axis=1) + np.linalg.norm(e - h, axis=1)))
    hand_point = _mean_point(joints, f"{hand}_hand")
    wrist = None if hand_point is None else hand_point[2] - floor
    values = dict(zip(FEATURE_NAMES, (orientation, distance, eye, arm, wrist)))
    return np.array([_plausible(n, values[n], defaults) for n in FEATURE_NAMES])


# --------------------------------------------------------------------------- training rows


def _defaults_for(rec: Recording) -> dict[str, float]:
    """DEFAULT_FEATURES with the sidecar's giver measurements where it has them."""
    out = dict(DEFAULT_FEATURES)
    if rec.meta.giver.arm_length is not None:
        out["arm_length_m"] = float(rec.meta.giver.arm_length)
    if rec.meta.giver.height is not None:
        out["eye_height_m"] = EYE_HEIGHT_RATIO * float(rec.meta.giver.height)
    return out


def training_row_from_recording(
    rec: Recording, onset_index: int, end_index: int, hand: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One training row: giver features before the reach and the OTP at its end.

    Parameters
    ----------
    rec : Recording
        Joints already in the robot base frame (callers apply the sensor pose first).
    onset_index : int
        Last row before the hand starts moving; rows 0..onset_index give the features.
    end_index : int
        Row where the hand arrives at the OTP (onset_index < end_index < n_rows).
    hand : 'right', 'left' or None
        Handing hand; None uses the sidecar's ``giver_hand``, else 'right'.

    Returns
    -------
    features : array, shape (5,)
    target : array, shape (3,)
        The handing hand at `end_index` (the last tracked position up to it), robot base frame.
    """
    n = rec.n_rows
    if not 0 <= onset_index < end_index < n:
        raise ValueError(f"indices: expected 0 <= onset_index < end_index < {n}, got onset_index={onset_index}, end_index={end_index}")
    hand = check_hand(hand or rec.meta.giver_hand or "right")
    before = {name: arr[: onset_index + 1] for name, arr in rec.joints.items()}
    features = giver_features(before, hand, _defaults_for(rec))
    hand_rows = rec.joints.get(f"{hand}_hand")
    if hand_rows is None:
        raise ValueError(f"recording {rec.name!r}: no {hand}_hand joint, expected the handing hand to give the OTP")
    tracked = np.flatnonzero(np.all(np.isfinite(hand_rows[: end_index + 1]), axis=1))
    tracked = tracked[tracked > onset_index]
    if tracked.size == 0:
        raise ValueError(f"recording {rec.name!r}: {hand}_hand untracked between rows {onset_index + 1} and {end_index}, expected the OTP there")
    return features, hand_rows[tracked[-1]].copy()


def training_rows_from_recordings(items: Sequence[tuple[Recording, int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Training rows of several recordings.

    Parameters
    ----------
    items : sequence of (recording, onset_index, end_index)
        As for :func:`training_row_from_recording`, joints in the robot base frame.

    Returns
    -------
    features : array, shape (n, 5)
    targets : array, shape (n, 3)
    """
    rows = [training_row_from_recording(rec, onset, end) for rec, onset, end in items]
    if not rows:
        return np.zeros((0, len(FEATURE_NAMES))), np.zeros((0, 3))
    return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])


# --------------------------------------------------------------------------- model


def _make_estimator(kind: str, n_estimators: int, min_samples_leaf: int, seed: int) -> ExtraTreesRegressor | RandomForestRegressor:
    cls = ExtraTreesRegressor if kind == "extra_trees" else RandomForestRegressor
    return cls(n_estimators=n_estimators, min_samples_leaf=min_samples_leaf, random_state=seed)


def _cross_validate(x: np.ndarray, y: np.ndarray, seed: int) -> dict[str, float]:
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
    (`estimators.training`), so a giver standing anywhere around the robot is served.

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
    _estimator: ExtraTreesRegressor | RandomForestRegressor | None = field(default=None, repr=False)

    @property
    def is_fitted(self) -> bool:
        return self._estimator is not None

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
        self._estimator = _make_estimator(self.kind, self.n_estimators, self.min_samples_leaf, self.seed).fit(self.features, self.targets)
        self.fit_seconds = time.perf_counter() - start

    def _require_fitted(self) -> ExtraTreesRegressor | RandomForestRegressor:
        if self._estimator is None:
            raise ValueError("StaticOtpModel: not fitted, expected fit() or load() first")
        return self._estimator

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
        est = self._require_fitted()
        # Each tree's low-level `tree_.predict` skips the per-call input validation of
        # `DecisionTreeRegressor.predict` (x is already checked): 200 trees in ~1 ms, not ~70 ms.
        x32 = np.ascontiguousarray(x, dtype=np.float32)
        per_tree = np.stack([tree.tree_.predict(x32)[:, :, 0] for tree in est.estimators_])  # (trees, n, 3)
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
        """Write ``static_training.csv`` and ``static_settings.json`` (with `frame`, see :meth:`settings`) into `folder`.

        Returns:
            The folder.
        """
        self._require_fitted()
        folder = Path(folder)
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow([*FEATURE_NAMES, *TARGET_NAMES, "source"])
        for x, y, s in zip(self.features, self.targets, self.sources):
            # repr: shortest exact text of a double, so the refit sees the same numbers.
            writer.writerow([*(repr(float(v)) for v in x), *(repr(float(v)) for v in y), s])
        atomic_write_text(folder / TRAINING_FILE, out.getvalue())
        atomic_write_text(folder / SETTINGS_FILE, json.dumps(self.settings(frame), indent=2) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> StaticOtpModel:
        """Rebuild a saved model by refitting on its table (deterministic; see ``fit_seconds``).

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
            raise ValueError(f"{settings_path}: expected a JSON object with \"format\": \"{SETTINGS_FORMAT}\"")
        if settings.get("estimator") not in ESTIMATOR_KINDS:
            raise ValueError(f"{settings_path}: field 'estimator': expected 'extra_trees' or 'random_forest', got {settings.get('estimator')!r}")
        if list(settings.get("feature_names", FEATURE_NAMES)) != list(FEATURE_NAMES):
            raise ValueError(f"{settings_path}: field 'feature_names': expected {list(FEATURE_NAMES)}, got {settings.get('feature_names')!r}")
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
        model._refit()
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
