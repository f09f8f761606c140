"""The default estimator's accuracy on the shared real data sets, pinned (see the README's Experiment 1).

Medians of the error (m) at shares of the reach; each bound is the measured value plus 0.01 m,
so a change that makes the estimator worse on real data fails here.
"""

from __future__ import annotations

import numpy as np

from estimators.evaluation.scoring import leave_one_out
from estimators.io.recordings import read_recordings
from tests.shared_data import shared

SHARES = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 0.9)  # the README table's shares of the reach


def test_kinesthetic_leave_one_out() -> None:
    recs = read_recordings(shared("kinesthetic"))
    r = leave_one_out(recs, fractions=SHARES, estimator="matched")
    integrated, hand, static, nearest = r.median("integrated"), r.median("hand"), r.median("static"), r.median("nearest")
    # Measured 0.082 0.082 0.082 0.052 0.070 0.052 0.047 (0.126 0.125 0.111 0.105 0.105 0.080 0.074
    # with the giver-frame components alone and the static OTP averaged in after the mode).
    assert integrated[0] <= 0.092 and integrated[3] <= 0.062 and integrated[6] <= 0.057
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # At or below the nearest-demonstration rule at 20 / 30 / 45 / 80 / 90% (issue 13 asks it from
    # 20%); at 60% it is 0.070 against 0.054.
    assert np.all(integrated[[1, 2, 3, 5, 6]] <= nearest[[1, 2, 3, 5, 6]])
    # The 2-sigma ellipsoid holds the target share (85-99%) of held-out errors (measured 89.1%).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99
    # The same rule in the robot frame, where the reaches were taught (the giver frame here is
    # guessed from the resting hand), is the stronger baseline: measured 0.061 0.049 0.073 0.107
    # 0.046 0.042 0.037, below the default at 10, 20, 30, 60, 80 and 90% (README, Experiment 1).
    np.testing.assert_allclose(r.median("nearest_robot"), [0.061, 0.049, 0.073, 0.107, 0.046, 0.042, 0.037], atol=0.0015)


def test_ipromps_one_session_against_the_other() -> None:
    recs = read_recordings(shared("ipromps"))
    holdout = [x.name.startswith("20171228") for x in recs]
    r = leave_one_out(recs, fractions=SHARES, estimator="matched", holdout=holdout)
    thesis = leave_one_out(recs, fractions=SHARES, estimator="thesis", holdout=holdout)
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    # Measured 0.176 0.157 0.145 0.117 0.085 0.055 0.051 (0.184 0.166 0.152 0.120 0.101 0.055
    # 0.051 with the giver-frame components alone); the hand 0.412 0.324 0.261 0.150 0.098 0.050
    # 0.043; the static OTP 0.177-0.182 (0.195 .. 0.154 at 45% .. 0.065 while 21 of these 75
    # recordings were scored against the hand withdrawn to the body after the handover).
    assert integrated[0] <= 0.186 and integrated[3] <= 0.127 and integrated[4] <= 0.095 and integrated[6] <= 0.061
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # The matched estimator follows the evidence where the thesis' ProMP does not: measured
    # 0.117 against 0.130 at 45%, 0.051 against 0.089 at 90%.
    proposed = thesis.median("integrated")
    assert integrated[3] < proposed[3] and integrated[6] < proposed[6] - 0.03
    # Another session: the ellipsoid holds 76.0% of the errors (56.6% against the withdrawn
    # hand). The target, 85%, is not met.
    assert np.nanmean(r.errors["coverage"]) >= 0.74


def test_ipromps_the_other_way_round() -> None:
    """Trained on 20171228, tested on 20171128."""
    recs = read_recordings(shared("ipromps"))
    r = leave_one_out(recs, fractions=SHARES, estimator="matched", holdout=[x.name.startswith("20171128") for x in recs])
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    # Measured 0.153 0.117 0.122 0.090 0.066 0.043 0.045 (0.108 0.117 0.126 0.093 0.067 0.042
    # 0.044 with the giver-frame components alone and the static OTP averaged in after the mode:
    # early in the reach the average of two independent errors is the smaller); the hand 0.422
    # 0.335 0.253 0.148 0.084 0.045 0.044; the static OTP 0.149-0.150 (0.346 while 21 of the 75
    # training recordings taught the hand withdrawn to the body as the OTP).
    assert integrated[0] <= 0.163 and integrated[1] <= 0.127 and integrated[6] <= 0.055
    assert integrated[3] <= 0.10  # issue 13's target at 45% (0.125 before arrival needed recognised motion to slow further)
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # The 2-sigma ellipsoid holds the target share (85-99%): measured 93.8%.
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99
