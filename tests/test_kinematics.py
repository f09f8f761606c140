"""Baxter kinematics: Pinocchio FK against yourdfpy, IK success, limits and failure."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from robot.baxter import arm_joint_names
from robot.kinematics import ArmKinematics
from robot.urdf_paths import baxter_urdf_path, resolve_package_uri


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(
        str(baxter_urdf_path()),
        build_scene_graph=True,
        load_meshes=False,
        filename_handler=lambda fname: str(resolve_package_uri(fname)),
    )


def test_urdf_and_meshes_resolve() -> None:
    assert baxter_urdf_path().is_file()
    assert resolve_package_uri("package://example-robot-data/robots/baxter_description/meshes/base/PEDESTAL.DAE").is_file()


def test_limits_come_from_the_urdf(urdf: yourdfpy.URDF) -> None:
    for arm in ("right", "left"):
        kin = ArmKinematics(arm)
        for i, name in enumerate(arm_joint_names(arm)):
            joint = urdf.joint_map[name]
            assert kin.lower[i] == pytest.approx(joint.limit.lower)
            assert kin.upper[i] == pytest.approx(joint.limit.upper)
            assert kin.velocity_limit[i] == pytest.approx(joint.limit.velocity)


@pytest.mark.parametrize("arm", ["right", "left"])
def test_forward_kinematics_matches_yourdfpy(urdf: yourdfpy.URDF, arm: str) -> None:
    kin = ArmKinematics(arm)  # type: ignore[arg-type]
    rng = np.random.default_rng(1)
    names = arm_joint_names(arm)  # type: ignore[arg-type]
    for _ in range(50):
        q = rng.uniform(kin.lower, kin.upper)
        cfg = {n: 0.0 for n in urdf.actuated_joint_names}
        cfg.update(dict(zip(names, q)))
        urdf.update_cfg(cfg)
        expected = urdf.get_transform(f"{arm}_gripper", "base")
        got = kin.forward(q)
        np.testing.assert_allclose(got[:3, 3], expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(got[:3, :3], expected[:3, :3], atol=1e-6)


def test_jacobian_matches_finite_differences() -> None:
    kin = ArmKinematics("right")
    q = kin.neutral + 0.1
    jac = kin.jacobian(q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        np.testing.assert_allclose((kin.position(q + dq) - kin.position(q - dq)) / (2 * eps), jac[:3, i], atol=1e-6)


@pytest.mark.parametrize("arm", ["right", "left"])
def test_ik_reaches_random_reachable_targets(arm: str) -> None:
    kin = ArmKinematics(arm)  # type: ignore[arg-type]
    rng = np.random.default_rng(7)
    hits = 0
    n = 100
    for _ in range(n):
        target = kin.position(rng.uniform(kin.lower, kin.upper))
        result = kin.inverse(target)
        assert kin.within_limits(result.q)
        if result.success:
            assert np.linalg.norm(kin.position(result.q) - target) < 1e-3
            hits += 1
    assert hits >= 95


def test_pose_ik_reaches_random_reachable_poses() -> None:
    kin = ArmKinematics("right")
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(40):
        pose = kin.forward(rng.uniform(kin.lower, kin.upper))
        result = kin.inverse(pose, orientation=True)
        assert kin.within_limits(result.q)
        if result.success:
            got = kin.forward(result.q)
            assert np.linalg.norm(got[:3, 3] - pose[:3, 3]) < 1e-3
            hits += 1
    assert hits >= 36


def test_ik_reports_failure_for_far_targets() -> None:
    kin = ArmKinematics("right")
    rng = np.random.default_rng(5)
    for _ in range(10):
        direction = rng.normal(size=3)
        target = 2.0 * direction / np.linalg.norm(direction) + kin.position(kin.neutral)
        target = 2.0 * target / np.linalg.norm(target)  # 2 m from the base origin
        result = kin.inverse(target)
        assert not result.success
        assert result.position_error > 0.3
        assert result.position_error == pytest.approx(float(np.linalg.norm(kin.position(result.q) - target)))
        assert kin.within_limits(result.q)


def test_ik_rejects_nan_without_crashing() -> None:
    kin = ArmKinematics("right")
    result = kin.inverse(np.array([np.nan, 0.0, 0.0]))
    assert not result.success and np.all(np.isfinite(result.q))


def test_one_arm_kinematics_used_from_several_threads_gives_each_the_right_answer() -> None:
    """The console loop, GUI callbacks and training threads may share one ArmKinematics: each
    thread computes in its own Pinocchio Data, so no thread reads another's half-done result."""
    import threading

    kin = ArmKinematics("right")
    rng = np.random.default_rng(4)
    qs = rng.uniform(kin.lower, kin.upper, size=(40, 7))
    expected = [(kin.position(q), kin.jacobian(q)) for q in qs]
    failures: list[str] = []
    start = threading.Barrier(4)

    def work(k: int) -> None:
        start.wait()
        for _ in range(60):
            for i in range(k, len(qs), 2):  # two threads on each half: the same calls interleave
                p, j = kin.position(qs[i]), kin.jacobian(qs[i])
                if not (np.allclose(p, expected[i][0], atol=1e-12) and np.allclose(j, expected[i][1], atol=1e-12)):
                    failures.append(f"thread {k}, q {i}")
                    return

    import sys

    threads = [threading.Thread(target=work, args=(k % 2,)) for k in range(4)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads between any two calls, as a loaded machine may
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not failures, failures[:5]


def test_ik_stops_when_it_stalls_short_of_an_unreachable_target(monkeypatch: pytest.MonkeyPatch) -> None:
    import robot.kinematics as kinematics

    kin = ArmKinematics("right")
    far = [np.array([2.5, -1.0, 0.3]), np.array([0.2, -2.0, 1.5]), np.array([-1.5, -1.5, 0.0])]
    stalled = [kin.inverse(t, restarts=0) for t in far]
    monkeypatch.setattr(kinematics, "STALL_ITERATIONS", 10**9)  # the old rule: all 200 steps
    full = [kin.inverse(t, restarts=0) for t in far]
    assert sum(s.iterations for s in stalled) < 0.7 * sum(f.iterations for f in full)  # 358 against 600
    for s, f in zip(stalled, full, strict=True):
        assert not s.success and f.iterations == 200
        assert s.position_error <= f.position_error + 0.005  # as near the target, to 5 mm
        assert np.all(s.q >= kin.lower) and np.all(s.q <= kin.upper)
