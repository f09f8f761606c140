"""The default estimator's accuracy on the shared real data sets, pinned (see the README's Experiment 1).

Medians of the error (m) at shares of the reach; each bound is the measured value plus 0.01 m,
so a change that makes the estimator worse on real data fails here.
"""

from __future__ import annotations

import numpy as np

from estimators.evaluation.scoring import leave_one_out
from estimators.io.recordings import read_recordings
from tests.shared_data import shared

FRACTIONS = (0.1, 0.45, 0.9)


def test_kinesthetic_leave_one_out() -> None:
    recs = read_recordings(shared("kinesthetic"))
    r = leave_one_out(recs, fractions=FRACTIONS, estimator="matched")
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    assert integrated[0] <= 0.138 and integrated[1] <= 0.118 and integrated[2] <= 0.087
    assert np.all(integrated[:2] < hand[:2]) and integrated[2] <= hand[2] + 0.01
    assert np.all(integrated <= static + 0.01)
    # The 2-sigma ellipsoid holds the target share (85-99%) of held-out errors (measured 89.3%).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99


def test_ipromps_one_session_against_the_other() -> None:
    recs = read_recordings(shared("ipromps"))
    r = leave_one_out(recs, fractions=FRACTIONS, estimator="matched", holdout=[x.name.startswith("20171228") for x in recs])
    thesis = leave_one_out(recs, fractions=FRACTIONS, estimator="thesis", holdout=[x.name.startswith("20171228") for x in recs])
    integrated, hand = r.median("integrated"), r.median("hand")
    # Measured 0.154 against the hand's 0.150 at 45% (0.136 before the tracker's lost-joint
    # placeholders, exact zeros, were dropped: they reshaped the 20171128 training reaches).
    assert integrated[0] <= 0.205 and integrated[0] <= r.median("static")[0]  # 0.195 against 0.207
    assert integrated[1] <= 0.164 and integrated[1] <= hand[1] + 0.01
    # 0.0648 at 90%, the hand 0.0547: the target (at most 0.01 above the hand) is missed by
    # 0.1 mm (0.0635 before the held-out test: five reaches end within 0.45 m of the shoulders).
    assert integrated[2] <= 0.075
    # The matched estimator follows the evidence where the thesis' ProMP does not: measured
    # 0.155 against 0.162 at 45%, 0.064 against 0.119 at 90%.
    proposed = thesis.median("integrated")
    assert integrated[1] < proposed[1] and integrated[2] < proposed[2] - 0.04
    # Another session: the ellipsoid holds just over half the errors (measured 55.6%; 47.1% while
    # the model-free hypothesis reported the product's covariance). The target, 85%, is not met.
    assert np.nanmean(r.errors["coverage"]) >= 0.53


def test_ipromps_the_other_way_round() -> None:
    """Trained on 20171228, tested on 20171128, at the README table's seven shares of the reach."""
    recs = read_recordings(shared("ipromps"))
    shares = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 0.9)
    r = leave_one_out(recs, fractions=shares, estimator="matched", holdout=[x.name.startswith("20171128") for x in recs])
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    # Measured 0.341 0.182 0.161 0.126 0.082 0.043 0.044; the hand 0.414 .. 0.146 at 45% .. 0.041.
    assert integrated[0] <= 0.351 and integrated[3] <= 0.136 and integrated[6] <= 0.054
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # The 2-sigma ellipsoid holds the target share (85-99%): measured 85.7% (83.6% while a hand
    # paused beside the body counted as arriving).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99
