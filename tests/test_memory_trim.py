"""The heap trim gives freed-but-kept heap pages back to the OS, and runs at its interval only."""

from __future__ import annotations

from pathlib import Path

import pytest

from console.memory_trim import HeapTrimmer, trim_available, trim_heap

# Under glibc's mmap threshold (128 KiB): these chunks come from the heap itself.
CHUNK = 64 * 1024
N_CHUNKS = 480  # 30 MB


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.mark.skipif(not trim_available(), reason="malloc_trim is glibc's")
def test_trim_returns_freed_heap_pages_to_the_os() -> None:
    # 60 MB of heap in 64 KiB chunks; freeing every other one leaves 480 holes between live
    # chunks, which glibc keeps (it gives memory back by itself only from the top of a heap).
    # That is the fragmentation the console trims. The chunks are written: their pages are resident.
    chunks = [bytes([k % 256]) * CHUNK for k in range(2 * N_CHUNKS)]
    full = rss_mb()
    del chunks[::2]
    kept = rss_mb()
    assert kept > full - 10.0, "glibc gave the holes back by itself: nothing to test"
    assert trim_heap()
    trimmed = rss_mb()
    assert kept - trimmed > 20.0, f"RSS {full:.1f} -> {kept:.1f} after free -> {trimmed:.1f} MB after the trim"
    del chunks


def test_trimmer_trims_once_per_interval() -> None:
    calls: list[int] = []
    trimmer = HeapTrimmer(every_s=10.0, trim=lambda: calls.append(1) is None)
    times = (100.0, 105.0, 110.0, 112.0, 119.9, 120.0, 150.0)
    did = [trimmer.maybe_trim(t) for t in times]
    assert did == [False, False, True, False, False, True, True]
    assert len(calls) == trimmer.trims == 3
    assert trimmer.last_ms >= 0.0


def test_trimmer_without_glibc_does_nothing() -> None:
    trimmer = HeapTrimmer(every_s=0.0, trim=None)
    assert not trimmer.enabled
    assert not any(trimmer.maybe_trim(t) for t in (0.0, 1.0, 100.0))
    assert trimmer.trims == 0
