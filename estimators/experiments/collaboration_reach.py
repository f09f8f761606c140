"""The collaboration reach policy measured in the response-time simulation (SYNTHETIC givers).

`estimators.planning.reach.collaboration_target` meets a less collaborative giver further toward them,
and `collaboration_pace_scale` lets the arm keep a faster pace than such a giver's.
Measured here: the **giver's wait** -- from the moment their hand has arrived at the OTP until
the simulated gripper has settled there (`response_time` minus the giver's own reach time,
never below 0) -- with and without the policy, on the integrated strategy of
`estimators.evaluation.response_time.simulate_response`, with the shipped model.

Givers: SYNTHETIC (`estimators.synthetic.synthetic_giver`, positions A, B, C). Each is simulated twice:
as generated (collaborative: meets the robot about halfway) and as a SYNTHETIC
non-collaborative version (`noncollaborative_version`), following the thesis' observation
(ch. 8): the hand path bends to an OTP `NEARER_SHARE` of the giver-robot distance nearer the
giver and `LOWER_M` lower, and the whole handover runs `SLOWER` times slower.

Conditions: policy off; policy on with the estimate the giver's behaviour should earn
(`ESTIMATES`: 0.20 ± 0.08 for non-collaborative, 0.75 ± 0.08 for collaborative, about
what the Beta estimate reaches after 12 clear handovers); and policy on
with the estimate wrong (the collaborative giver judged non-collaborative) -- the policy's cost
when the estimator errs, as it often does on real givers (`handover eval collaboration`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from estimators.evaluation.response_time import simulate_response
from estimators.evaluation.tables import Table, summarize
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.synthetic.giver_population import sample_giver
from estimators.synthetic.synthetic_giver import minimum_jerk, synthesize_handover
from robot.baxter import check_arm
from robot.kinematics import ArmKinematics

NEARER_SHARE = 0.12
LOWER_M = 0.04
SLOWER = 1.3
ESTIMATES = {"collaborative": (0.75, 0.08), "non-collaborative": (0.20, 0.08)}
CONDITIONS = ("policy off", "policy on", "policy on, estimate wrong")
Progress = Callable[[str], None]


def noncollaborative_version(rec: Recording) -> Recording:
    """A SYNTHETIC non-collaborative version of a synthetic handover (see the module docstring).

    Raises:
        ValueError: for a recording that `synthesize_handover` did not make.
    """
    info = rec.meta.extra.get("synthetic_handover")
    giver = rec.meta.extra.get("synthetic_giver")
    if not isinstance(info, dict) or not isinstance(giver, dict):
        raise ValueError(f"{rec.name}: not a synthetic handover (no 'synthetic_handover' / 'synthetic_giver' in the sidecar)")
    onset, end = int(info["reach_onset_index"]), int(info["reach_end_index"])
    profile = minimum_jerk((np.arange(rec.n_rows) - onset) / max(end - onset, 1))[:, None]
    g = np.asarray(giver["position_xy"], dtype=float)
    d = float(np.linalg.norm(g))
    delta = np.array([*(NEARER_SHARE * g), -LOWER_M])  # toward the giver (g / d * share * d) and down
    hand = rec.meta.giver_hand or "right"
    joints = dict(rec.joints)
    joints[f"{hand}_hand"] = rec.joints[f"{hand}_hand"] + profile * delta
    joints[f"{hand}_elbow"] = rec.joints[f"{hand}_elbow"] + 0.5 * profile * delta  # the elbow follows part of the way
    points = {k: v + profile * delta for k, v in rec.points.items()}
    otp = np.asarray(info["otp"], dtype=float) + delta
    extra = dict(rec.meta.extra)
    extra["synthetic_handover"] = {
        **info,
        "otp": [float(v) for v in otp],
        "reach_duration_s": float(info["reach_duration_s"]) * SLOWER,
    }
    extra["synthetic_collaboration"] = {
        "collaborative": False,
        "nearer_m": NEARER_SHARE * d,
        "lower_m": LOWER_M,
        "slower": SLOWER,
    }
    return replace(
        rec,
        name=rec.name + "_noncollab",
        times=rec.times * SLOWER,
        joints=joints,
        points=points,
        meta=replace(rec.meta, extra=extra),
    )


@dataclass(frozen=True)
class PolicyRow:
    """One giver, one behaviour, one condition (seconds; inf = never settled)."""

    giver: str
    behaviour: str
    condition: str
    response_s: float
    giver_reach_s: float
    giver_wait_s: float


@dataclass(frozen=True)
class PolicyResult:
    rows: tuple[PolicyRow, ...]
    undetected: tuple[str, ...]

    def waits(self, behaviour: str, condition: str) -> np.ndarray:
        return np.array([r.giver_wait_s for r in self.rows if r.behaviour == behaviour and r.condition == condition])

    def table(self) -> Table:
        return Table(
            ("giver", "behaviour", "condition", "response_s", "giver_reach_s", "giver_wait_s"),
            tuple((r.giver, r.behaviour, r.condition, r.response_s, r.giver_reach_s, r.giver_wait_s) for r in self.rows),
        )

    def summary_table(self) -> Table:
        rows = []
        for behaviour in ESTIMATES:
            for condition in CONDITIONS:
                w = self.waits(behaviour, condition)
                if not w.size:
                    continue
                s = summarize(w)
                finite = w[np.isfinite(w)]
                rows.append(
                    (behaviour, condition, s.median, s.q25, s.q75, float(finite.mean()) if finite.size else math.nan, int(w.size))
                )
        return Table(("giver (SYNTHETIC)", "condition", "wait median (s)", "q25", "q75", "mean (s)", "givers"), tuple(rows))

    def median_change(self, behaviour: str, condition: str = "policy on") -> float:
        """Median wait with `condition` minus median wait without the policy (s)."""
        return summarize(self.waits(behaviour, condition)).median - summarize(self.waits(behaviour, "policy off")).median


def _row(
    name: str,
    behaviour: str,
    condition: str,
    rec: Recording,
    model: HandoverModel,
    kin: ArmKinematics,
    estimate: tuple[float, float] | None,
) -> PolicyRow | None:
    r = simulate_response(rec, model, "integrated", kin, collaboration=estimate)
    if r is None:
        return None
    wait = max(0.0, r.response_time - r.reach_duration) if math.isfinite(r.response_time) else math.inf
    return PolicyRow(name, behaviour, condition, r.response_time, r.reach_duration, wait)


def run_policy_simulation(
    model: HandoverModel, n_givers: int = 12, seed: int = 0, progress: Progress | None = None
) -> PolicyResult:
    """Giver waits with and without the policy on `n_givers` SYNTHETIC givers (see the module docstring)."""
    if n_givers < 1:
        raise ValueError(f"n_givers: expected at least 1, got {n_givers}")
    report = progress or (lambda line: None)
    rng = np.random.default_rng(seed)
    kin = ArmKinematics(check_arm(model.dynamic.arm or "right"))
    rows: list[PolicyRow] = []
    undetected: list[str] = []
    for i in range(n_givers):
        position = "ABC"[i % 3]
        rec = synthesize_handover(
            sample_giver(rng, position), rng, robot_demo=False, name=f"synthetic_collab_s{seed}_{i:03d}_{position}"
        )
        report(f"[{i + 1}/{n_givers}] {rec.name}")
        versions = {"collaborative": rec, "non-collaborative": noncollaborative_version(rec)}
        wrong = {"collaborative": ESTIMATES["non-collaborative"], "non-collaborative": ESTIMATES["collaborative"]}
        for behaviour, version in versions.items():
            runs = [("policy off", None), ("policy on", ESTIMATES[behaviour])]
            if behaviour == "collaborative":
                runs.append(("policy on, estimate wrong", wrong[behaviour]))
            got = [_row(rec.name, behaviour, condition, version, model, kin, estimate) for condition, estimate in runs]
            if any(g is None for g in got):
                undetected.append(version.name)
                continue
            rows += [g for g in got if g is not None]
    return PolicyResult(tuple(rows), tuple(undetected))


__all__ = [
    "CONDITIONS",
    "ESTIMATES",
    "LOWER_M",
    "NEARER_SHARE",
    "SLOWER",
    "PolicyResult",
    "PolicyRow",
    "noncollaborative_version",
    "run_policy_simulation",
]
