"""The timing tests' starvation check reads the host's steal time from /proc/stat exactly."""

from __future__ import annotations

from pathlib import Path

import machine_load
import pytest
from machine_load import CpuWatch


def _stat(path: Path, steal: int, busy: int) -> None:
    # user nice system idle iowait irq softirq steal guest guest_nice
    path.write_text(f"cpu  {busy} 0 0 1000 0 0 0 {steal} 0 0\ncpu0 1 2 3\n", encoding="ascii")


def test_steal_share_and_starvation_from_proc_stat(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stat = tmp_path / "stat"
    monkeypatch.setattr(machine_load, "PROC_STAT", stat)
    monkeypatch.setattr(machine_load.os, "getloadavg", lambda: (0.5, 0.5, 0.5))
    _stat(stat, steal=100, busy=900)
    watch = CpuWatch()
    _stat(stat, steal=130, busy=1170)  # 300 jiffies later, 30 of them stolen
    assert watch.steal_share() == pytest.approx(0.1)
    assert not watch.starved()  # at the limit
    _stat(stat, steal=160, busy=1140)  # 300 jiffies, 60 stolen
    assert watch.steal_share() == pytest.approx(0.2) and watch.starved()
    assert "host steal 20%" in watch.describe()


def test_no_steal_field_means_only_the_load_is_judged(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stat = tmp_path / "stat"
    stat.write_text("cpu  1 2 3 4\n", encoding="ascii")  # an old kernel: no steal column
    monkeypatch.setattr(machine_load, "PROC_STAT", stat)
    monkeypatch.setattr(machine_load.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(machine_load.os, "getloadavg", lambda: (1.5, 1.0, 1.0))
    watch = CpuWatch()
    assert watch.steal_share() == 0.0 and not watch.starved()
    monkeypatch.setattr(machine_load.os, "getloadavg", lambda: (2.5, 1.0, 1.0))
    assert watch.starved()  # more runnable processes than cores
