"""The console loop's timing grid, the simulated arm's time step, and the console benchmark's browsers (stand-ins for other machines)."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

import pytest

from console.app import CONSOLE_RATE_HZ, MAX_ARM_STEP_S, arm_step_s, next_tick_due
from console.commands.console_bench import BROWSER_NICE, CHROMIUM, CHROMIUM_ARGS, _descendants, _nice_chromium, renice_browsers

PERIOD = 1.0 / CONSOLE_RATE_HZ
CAP_SYS_NICE = 23  # linux/capability.h


def test_a_late_tick_is_followed_at_once_and_the_grid_holds() -> None:
    assert next_tick_due(1.0, 1.01, PERIOD) == pytest.approx(1.0 + PERIOD)  # on time: sleep to the grid
    late = 1.0 + 1.5 * PERIOD  # the tick took 1.5 periods
    assert next_tick_due(1.0, late, PERIOD) == pytest.approx(1.0 + PERIOD)  # due already: starts at once
    assert next_tick_due(1.0 + PERIOD, late + 0.001, PERIOD) == pytest.approx(1.0 + 2 * PERIOD)  # back on the grid


def test_a_stall_restarts_the_grid_instead_of_bursting() -> None:
    stalled = 1.0 + 5 * PERIOD
    assert next_tick_due(1.0, stalled, PERIOD) == stalled  # one tick now, not four catching up


def test_the_arm_advances_by_the_time_that_passed_up_to_a_cap() -> None:
    assert arm_step_s(None, 5.0, PERIOD) == PERIOD  # the first tick, or the first after ticks were held
    assert arm_step_s(5.0, 5.0 + 1.5 * PERIOD, PERIOD) == pytest.approx(1.5 * PERIOD)  # a late tick: the time that passed
    assert arm_step_s(5.0, 5.0 + 0.5 * PERIOD, PERIOD) == pytest.approx(0.5 * PERIOD)  # an early one after a late one
    assert arm_step_s(5.0, 7.0, PERIOD) == MAX_ARM_STEP_S  # a 2 s stall: no jump along the plan
    assert arm_step_s(5.0, 4.9, PERIOD) == 0.0  # a clock that ran backwards moves nothing


def test_rate_over_ticks_of_uneven_cost_is_the_console_rate() -> None:
    # Every third tick takes 1.6 periods, the others 0.2: the mean cost is below a period, so the
    # grid keeps the rate; the sleep-after-each-tick loop it replaced ran at 0.83 of it (3 ticks in 3.6 periods).
    now, due, starts = 0.0, 0.0, []
    for i in range(300):
        starts.append(now)
        now += (1.6 if i % 3 == 0 else 0.2) * PERIOD
        due = next_tick_due(due, now, PERIOD)
        now = max(now, due)
    rate = (len(starts) - 1) / (starts[-1] - starts[0])
    assert rate == pytest.approx(CONSOLE_RATE_HZ, rel=0.01)


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} not installed")
def test_bench_browsers_run_at_low_priority_in_their_own_scheduler_groups(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    autogroups = Path("/proc/sys/kernel/sched_autogroup_enabled")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=_nice_chromium(tmp_path), args=CHROMIUM_ARGS)
        try:
            browser.new_page().goto("about:blank")
            assert renice_browsers() > 0
            chromium = [p for p in _descendants(os.getpid()) if "chrom" in _read(Path(f"/proc/{p}/comm"))]
            assert chromium
            for pid in chromium:
                if os.geteuid() == 0 and shutil.which("setpriv"):  # Chromium cannot raise its threads back
                    assert not int(_status(pid, "CapEff") or "0", 16) & (1 << CAP_SYS_NICE)
                for task in Path(f"/proc/{pid}/task").iterdir():
                    with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
                        assert os.getpriority(os.PRIO_PROCESS, int(task.name)) == BROWSER_NICE
                group = _read(Path(f"/proc/{pid}/autogroup"))  # "/autogroup-N nice K"
                if group and autogroups.exists() and autogroups.read_text().strip() == "1":
                    assert group.split()[-1] == str(BROWSER_NICE)
            # Why the groups matter: Chromium starts sessions of its own, so a thread's nice alone
            # would rank it only against Chromium's other threads.
            assert any(os.getsid(pid) != os.getsid(0) for pid in chromium)
        finally:
            browser.close()


def _read(path: Path) -> str:
    """A /proc file's text, or "" once its process has ended."""
    try:
        return path.read_text()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def _status(pid: int, field: str) -> str:
    """One field of /proc/PID/status, or "" once the process has ended."""
    for line in _read(Path(f"/proc/{pid}/status")).splitlines():
        if line.startswith(f"{field}:"):
            return line.split()[1]
    return ""
