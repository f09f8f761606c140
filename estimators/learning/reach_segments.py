"""Where a reach starts and ends in a recorded hand trajectory, and which rows are new samples.

Definitions (shared with the evaluation): the reach runs from *onset*, the first row where
the hand is 2 cm from its first position, to *arrival*, the row after which it stays within
2 cm of its final position. A row identical to the one before it carries no new measurement
(the kinesthetic recordings were polled faster than the tracker delivered).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ONSET_DISTANCE = 0.02
ARRIVAL_DISTANCE = 0.02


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


__all__ = ["ARRIVAL_DISTANCE", "ONSET_DISTANCE", "ReachSegment", "find_reach", "new_sample_mask"]
