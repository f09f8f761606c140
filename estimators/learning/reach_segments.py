"""Where a reach starts and ends in a recorded hand trajectory, and which rows are new samples.

Definitions (shared with the evaluation): the reach runs from *onset*, the first row where
the hand is 2 cm from its first position, to *arrival*, the row after which it stays within
2 cm of its final position. A row identical to the one before it carries no new measurement
(the kinesthetic recordings were polled faster than the tracker delivered).

A recording may go on after the handover, the giver's hand withdrawn to the body: 21 of the
75 ipromps recordings of 20171228 (and 4 of the 88 of 20171128) end with the hand hanging by
the side, 0.15-0.4 m nearer the body than where the object was handed. Its final position is
then not the OTP. With the shoulders tracked, `before_withdrawal` drops the rows from where
the hand left its farthest reach out (`withdrawal_row`), so the reach ends where the object
was handed; recordings without shoulders are taken as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ONSET_DISTANCE = 0.02
ARRIVAL_DISTANCE = 0.02
# A hand that ends this much nearer the body (horizontally, from the shoulder midpoint) than
# its farthest has withdrawn: the intent detector's withdrawal distance.
WITHDRAWN_M = 0.10
# The handover lasts while the hand stays within this of its farthest reach out (it is held
# there, or moves along the receiver's gripper, until it withdraws).
HELD_BAND_M = 0.05


@dataclass(frozen=True)
class ReachSegment:
    """Row indices of a reach: `onset <= arrival`, both into the recording's rows."""

    onset: int
    arrival: int

    def moment(self, fraction: float) -> float:
        """Row position (float) of onset + fraction * (arrival - onset)."""
        return self.onset + fraction * (self.arrival - self.onset)


def new_sample_mask(values: np.ndarray) -> np.ndarray:
    """True where a row differs from the previous row (the first row is always new).

    Args:
        values: shape (n, d); NaN compares equal to NaN.

    Returns:
        Boolean mask, shape (n,).
    """
    v = np.asarray(values, dtype=float)
    if v.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    same = np.all((v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1])), axis=1)
    return np.concatenate([[True], ~same])


def find_reach(hand: np.ndarray) -> ReachSegment:
    """Onset and arrival rows of the reach in a hand trajectory.

    Args:
        hand: shape (n, 3), NaN rows (untracked) are skipped.

    Raises:
        ValueError: if the hand is never tracked.
    """
    hand = np.asarray(hand, dtype=float)
    tracked = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
    if tracked.size == 0:
        raise ValueError("hand: never tracked, cannot find a reach")
    first, last = hand[tracked[0]], hand[tracked[-1]]
    from_start = np.linalg.norm(hand[tracked] - first, axis=1)
    moved = tracked[from_start > ONSET_DISTANCE]
    onset = int(moved[0]) if moved.size else int(tracked[-1])
    from_end = np.linalg.norm(hand[tracked] - last, axis=1)
    away = tracked[from_end > ARRIVAL_DISTANCE]
    if away.size == 0:
        arrival = int(tracked[0])
    else:
        later = tracked[tracked > away[-1]]
        arrival = int(later[0]) if later.size else int(tracked[-1])
    return ReachSegment(onset, max(arrival, onset))


def withdrawal_row(hand: np.ndarray, shoulders: np.ndarray) -> int | None:
    """First row of the hand's withdrawal to the body after the handover, or None without one.

    Args:
        hand: shape (n, 3), robot frame, NaN where untracked.
        shoulders: shape (n, 3), the shoulder midpoint, NaN where untracked.
    """
    out = np.hypot(hand[:, 0] - shoulders[:, 0], hand[:, 1] - shoulders[:, 1])
    seen = np.flatnonzero(np.isfinite(out))
    if seen.size == 0:
        return None
    farthest = int(seen[np.argmax(out[seen])])
    if out[seen[-1]] > out[farthest] - WITHDRAWN_M:
        return None
    held = seen[(seen >= farthest) & (out[seen] >= out[farthest] - HELD_BAND_M)]
    return int(held[-1]) + 1


def before_withdrawal(hand: np.ndarray, shoulders: np.ndarray | None) -> np.ndarray:
    """The hand trajectory (n, 3) with the rows from its withdrawal on (`withdrawal_row`) untracked (NaN).

    Without shoulders (None) the hand is returned unchanged.
    """
    if shoulders is None:
        return hand
    row = withdrawal_row(hand, shoulders)
    if row is None:
        return hand
    out = np.array(hand, dtype=float, copy=True)
    out[row:] = np.nan
    return out


__all__ = [
    "ARRIVAL_DISTANCE",
    "HELD_BAND_M",
    "ONSET_DISTANCE",
    "WITHDRAWN_M",
    "ReachSegment",
    "before_withdrawal",
    "find_reach",
    "new_sample_mask",
    "withdrawal_row",
]
