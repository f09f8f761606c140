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
    # Three reaches happened inside a tracking dropout (1-2 new hand samples): nothing to score.
    assert r.skipped == ("demo_13", "demo_21", "demo_22") and len(r.names) == 22
    integrated, hand, static, nearest = r.median("integrated"), r.median("hand"), r.median("static"), r.median("nearest")
    # Measured 0.091 0.089 0.073 0.047 0.043 0.045 0.043 (0.091 0.089 0.073 0.047 0.047 0.048 0.043
    # while a quarter-second silence of the tracker ended a handover late in the reach, 0.091 0.090
    # 0.074 0.052 0.052 0.052 0.045 before the mixture read the hand's heading, 0.091 0.090 0.077
    # 0.056 0.053 0.052 0.045 as measured on an earlier machine; 0.091 0.089 0.077 0.056 0.054 0.052 0.045
    # while the model-free hand entered where it was, not ahead along its heading; 0.097 0.097
    # 0.089 0.067 0.071 0.054 0.048 while a slow hand counted as arriving wherever the learned
    # estimate put the OTP; 0.082 0.082 0.082 0.052 0.070 0.052 0.047 while the three unobserved
    # reaches were scored).
    assert integrated[0] <= 0.101 and integrated[3] <= 0.05 and integrated[6] <= 0.05  # 45%: issue 13's target
    assert integrated[4] <= 0.053 and integrated[5] <= 0.055
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # At or below the nearest-demonstration rule at every share from 20% (issue 13's target): at
    # 60% 0.043 against 0.063 (0.071 before the arrival needed the hand plausible as the OTP).
    assert np.all(integrated[1:] <= nearest[1:])
    # The 2-sigma ellipsoid holds the target share (85-99%) of held-out errors (measured 90.9%).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99
    # The same rule in the robot frame, where the reaches were taught (the giver frame here is
    # guessed from the resting hand): measured 0.173 0.111 0.174 0.143 0.051 0.044 0.040, below
    # the default at 80 and 90% (README, Experiment 1).
    np.testing.assert_allclose(r.median("nearest_robot"), [0.173, 0.111, 0.174, 0.143, 0.051, 0.044, 0.040], atol=0.0015)


def test_ipromps_one_session_against_the_other() -> None:
    recs = read_recordings(shared("ipromps"))
    holdout = [x.name.startswith("20171228") for x in recs]
    r = leave_one_out(recs, fractions=SHARES, estimator="matched", holdout=holdout)
    thesis = leave_one_out(recs, fractions=SHARES, estimator="thesis", holdout=holdout)
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    # Four skeletons froze for the whole recording (no reach): 71 of the 75 are scored.
    assert len(r.skipped) == 4 and len(r.names) == 71
    # Measured 0.167 0.144 0.132 0.104 0.089 0.054 0.051 (0.168 0.143 0.126 0.104 0.087 0.057 0.056
    # before the mixture read the hand's heading, 0.167 0.143 0.126 0.101 0.088 0.055 0.056 on an
    # earlier machine; 0.167 0.145 0.130 0.106 0.088 0.052 0.051
    # while samples microseconds apart read as a speed, a glitch peak of 137-9747 m/s in 11 of
    # these reaches after which every hand looked arriving; 0.169 0.154 0.138 0.113 0.086 0.051
    # 0.053 while the model-free hand entered where it was, not ahead along its heading; 0.081 at 60%
    # and 0.047 at 90% while a slow hand counted as arriving wherever the learned estimate put
    # the OTP; 0.176 0.157 0.145
    # 0.117 0.085 0.055 0.051 with the frozen four scored against their first row); the hand 0.421
    # 0.332 0.265 0.159 0.109 0.054 0.047; the static OTP 0.169 (0.195 .. 0.154 at 45% .. 0.065
    # while 21 of these recordings were scored against the hand withdrawn to the body).
    assert integrated[0] <= 0.177 and integrated[3] <= 0.111 and integrated[4] <= 0.098 and integrated[6] <= 0.06
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # The matched estimator follows the evidence where the thesis' ProMP does not: measured
    # 0.104 against 0.125 at 45%, 0.051 against 0.082 at 90%.
    proposed = thesis.median("integrated")
    assert integrated[3] < proposed[3] and integrated[6] < proposed[6] - 0.02
    # Another session: the ellipsoid holds 86.7% of the errors (76.0% while the mixture was
    # calibrated on taught goals alone and the arriving hand's spread ignored pauses).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99


def test_ipromps_the_other_way_round() -> None:
    """Trained on 20171228, tested on 20171128."""
    recs = read_recordings(shared("ipromps"))
    r = leave_one_out(recs, fractions=SHARES, estimator="matched", holdout=[x.name.startswith("20171128") for x in recs])
    integrated, hand, static = r.median("integrated"), r.median("hand"), r.median("static")
    # Measured 0.149 0.109 0.108 0.079 0.061 0.047 0.044 (0.153 0.112 0.111 0.086 0.062 0.045 0.044
    # before the mixture read the hand's heading, 0.153 0.111 0.109 0.086 0.062 0.045 0.044 on an
    # earlier machine; 0.153 0.111 0.107 0.086 0.063 0.044 0.045
    # while samples microseconds apart read as a speed; 0.153 0.114 0.112 0.086 0.063 0.044 0.045
    # with the model-free hand where it was, not ahead along its heading; 0.153 0.117 0.122 0.090
    # 0.066 0.043 0.045 before the arrival needed the hand plausible as the OTP; 0.108 0.117 0.126 0.093 0.067 0.042
    # 0.044 with the giver-frame components alone and the static OTP averaged in after the mode:
    # early in the reach the average of two independent errors is the smaller); the hand 0.422
    # 0.335 0.253 0.148 0.084 0.045 0.044; the static OTP 0.149-0.150 (0.346 while 21 of the 75
    # training recordings taught the hand withdrawn to the body as the OTP).
    assert integrated[0] <= 0.163 and integrated[1] <= 0.121 and integrated[6] <= 0.055
    assert (
        integrated[3] <= 0.085
    )  # issue 13's target at 45% is 0.10 (0.125 before arrival needed recognised motion to slow further)
    assert np.all(integrated[:5] < hand[:5]) and np.all(integrated[5:] <= hand[5:] + 0.01)
    assert np.all(integrated <= static + 0.01)
    # The 2-sigma ellipsoid holds the target share (85-99%): measured 95.6% (95.5% before the heading, 95.6% before session
    # 17 kept a jump that stays from the speed).
    assert 0.85 <= np.nanmean(r.errors["coverage"]) <= 0.99
