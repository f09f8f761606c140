"""Whether the machine gave a test its CPU: timing checks are judged only then.

Two things starve a test: other jobs on this machine (more runnable processes than cores,
the load average) and, on a virtual machine, the host taking the CPU for others (the steal
time of /proc/stat, which the load average does not show). Under 30% steal the ROS tests'
100 Hz command stream fell to 64 Hz with a load average of 1.9 on 2 cores.
"""

from __future__ import annotations

import os
from pathlib import Path

STEAL_LIMIT = 0.10  # share of the CPU time the host may take while timing is still judged
PROC_STAT = Path("/proc/stat")


def _cpu_jiffies() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot, or None where /proc/stat has no steal field."""
    try:
        fields = PROC_STAT.read_text(encoding="ascii").split("\n", 1)[0].split()
    except OSError:
        return None
    if fields[:1] != ["cpu"] or len(fields) < 9:
        return None
    user_to_steal = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
    return user_to_steal[7], sum(user_to_steal)


class CpuWatch:
    """Started when made; `starved()` says whether the test was short of CPU since then."""

    def __init__(self) -> None:
        self._start = _cpu_jiffies()
        self._load_start = os.getloadavg()[0]

    def steal_share(self) -> float:
        """The share of the machine's CPU time the host took since the start (0 where unknown)."""
        now = _cpu_jiffies()
        if self._start is None or now is None or now[1] <= self._start[1]:
            return 0.0
        return (now[0] - self._start[0]) / (now[1] - self._start[1])

    def oversubscribed(self) -> bool:
        """More runnable processes than cores (other jobs on the machine), at the start or now."""
        return self.load() > (os.cpu_count() or 1)

    def load(self) -> float:
        """The larger one-minute load average of the start and now."""
        return max(self._load_start, os.getloadavg()[0])

    def starved(self) -> bool:
        return self.oversubscribed() or self.steal_share() > STEAL_LIMIT

    def describe(self) -> str:
        return f"load average {self.load():.1f} on {os.cpu_count()} cores, host steal {100 * self.steal_share():.0f}%"
