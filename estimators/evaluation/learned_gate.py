"""A learned evidence gate: the gate's weighting learned from labelled reaches, an alternative
measured beside the default rule (`handover eval limits`), not used by the engine.

The default gate (`estimators.otp.evidence_gate`) weighs its three hypotheses of the OTP (the
learned mixture's, the model-free one, the arriving hand) by a fixed rule from the novelty and
the arrival. This alternative learns the weighting instead: for each hypothesis,
gradient-boosted trees (scikit-learn) predict the log of its error from what the gate reads
live at that moment (`gate_features`), trained on the moments of the other groups (givers);
the moment's estimate then weighs the hypotheses by exp(-(e_k^2 - min_j e_j^2) / 2 s^2), e_k the
predicted errors and s = `HAND_STD` (errors closer than the hand's own noise are not told
apart): a soft choice of the hypothesis predicted best. Moments without a reading (no handover
in progress, or the hand already stopped) keep the default engine's estimate.

It is given more than the engine has live: the annotated OTPs of other givers' reaches of the
same set-up.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimators.otp.evidence_gate import HAND_STD, GateReading

# The trees' settings: fixed, not tuned on the streams (those of the onset classifier,
# `stream_limits.CLASSIFIER_SETTINGS`).
TREE_SETTINGS = dict(max_iter=200, learning_rate=0.05, max_leaf_nodes=15, l2_regularization=1.0)
# Below this an error is the tracker's noise (m): its log is not learned beyond it.
MIN_ERROR_M = 1e-3
N_FEATURES = 7


def gate_features(reading: GateReading) -> np.ndarray:
    """What the gate reads live, shape (7,): log novelty (m), the in-distribution and arrival
    weights, the hand's speed (m/s), and the three hypotheses' distances from each other (m):
    learned-hand, model-free-hand, learned-model-free."""
    w = reading.weights
    learned, free, hand = reading.learned_giver, reading.model_free_giver, reading.hand_giver
    novelty = w.novelty if np.isfinite(w.novelty) else 1.0  # (not given: as far from every taught path as any)
    return np.array(
        [
            np.log(max(novelty, MIN_ERROR_M)),
            w.in_distribution,
            w.arrival,
            w.hand_speed,
            float(np.linalg.norm(learned - hand)),
            float(np.linalg.norm(free - hand)),
            float(np.linalg.norm(learned - free)),
        ]
    )


def hypothesis_errors(reading: GateReading, otp: np.ndarray) -> np.ndarray:
    """Each hypothesis' distance (m) from the true OTP (robot frame, (3,)), shape (3,):
    learned, model-free, arriving hand."""
    return np.linalg.norm(reading.hypotheses() - np.asarray(otp, dtype=float), axis=1)


def learned_gate_errors(
    readings: Sequence[GateReading | None],
    otps: np.ndarray,
    groups: Sequence[str],
    default_errors: np.ndarray,
    seed: int = 0,
) -> np.ndarray:
    """The learned gate's error (m) at each moment, leave-one-group-out, shape (n,).

    Args:
        readings: each moment's gate reading (n,), None where no gate weighed.
        otps: shape (n, 3), each moment's true OTP (robot frame).
        groups: shape (n,), each moment's group (its giver): trained on the others' moments.
        default_errors: shape (n,), the default engine's error at each moment, kept where no
            gate weighed.

    Raises:
        ValueError: with fewer than two groups among the moments with a reading.
    """
    from sklearn.ensemble import HistGradientBoostingRegressor  # imported when the experiment runs

    errors = np.array(default_errors, dtype=float)
    have = [k for k, r in enumerate(readings) if r is not None]
    group = np.asarray(groups)[have]
    names = sorted(set(group.tolist()))
    if len(names) < 2:
        raise ValueError(f"the learned gate is trained leave-one-group-out: it needs 2 or more groups, got {names}")
    kept = [r for r in readings if r is not None]
    x = np.array([gate_features(r) for r in kept]).reshape(-1, N_FEATURES)
    truth = np.asarray(otps, dtype=float)[have]
    y = np.log(np.maximum([hypothesis_errors(r, o) for r, o in zip(kept, truth)], MIN_ERROR_M)).reshape(-1, 3)
    predicted = np.zeros_like(y)
    for name in names:
        train, test = group != name, group == name
        for k in range(3):
            trees = HistGradientBoostingRegressor(random_state=seed, **TREE_SETTINGS)
            predicted[test, k] = trees.fit(x[train], y[train, k]).predict(x[test])
    e2 = np.exp(2.0 * predicted)
    weights = np.exp(-(e2 - e2.min(axis=1, keepdims=True)) / (2.0 * HAND_STD**2))
    weights /= weights.sum(axis=1, keepdims=True)
    for row, (k, r) in enumerate(zip(have, kept)):
        errors[k] = float(np.linalg.norm(weights[row] @ r.hypotheses() - truth[row]))
    return errors


__all__ = ["MIN_ERROR_M", "N_FEATURES", "TREE_SETTINGS", "gate_features", "hypothesis_errors", "learned_gate_errors"]
