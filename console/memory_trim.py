"""Hand the heap's free pages back to the OS now and then (glibc `malloc_trim`).

Why: glibc keeps freed chunks inside its heaps (one per thread arena) and gives memory back by
itself only from the top of a heap, so when threads make and drop many short-lived buffers, free
chunks stuck between live ones add up and RSS creeps although nothing leaks. Measured over the
10-minute load of 8 websocket clients run on threads of the console's own process: the memory
glibc had handed out stayed flat (63 -> 64 MB, mallinfo2 `uordblks`) while its free chunks grew
from 16 to 43 MB (`fordblks`, most of them in the client threads' arenas) and RSS by 30 MB; one
`malloc_trim(0)` gave 32 MB back. Trimming every `TRIM_EVERY_S` from the console loop, the same
run grew 9 MB, flat after its 4th minute; a trim takes ~1 ms (7 ms at most). With its clients in
other processes, as browsers are, the console fragments far less (free chunks flat at ~11 MB,
RSS +2.5 MB in 10 minutes) and a trim returns ~9 MB once; the periodic trim keeps RSS flat also
when the console shares its process with other threads (the tests, a program embedding it).

On anything but glibc (musl, macOS, Windows) there is no `malloc_trim`, and this module does nothing.
"""

from __future__ import annotations

import ctypes
import os
import time
from collections.abc import Callable

TRIM_EVERY_S = 10.0  # often enough that fragments never pile up to more than a few MB


def _glibc_malloc_trim() -> Callable[[int], int] | None:
    """glibc's `malloc_trim(pad)`, or None when the C library is not glibc."""
    try:
        version = os.confstr("CS_GNU_LIBC_VERSION")  # only glibc answers this
    except (AttributeError, ValueError, OSError):
        return None
    if not version or not version.startswith("glibc"):
        return None
    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


_MALLOC_TRIM = _glibc_malloc_trim()


def trim_available() -> bool:
    """True where the heap can be trimmed (Linux with glibc)."""
    return _MALLOC_TRIM is not None


def trim_heap() -> bool:
    """Return the free pages of every malloc arena to the OS; True when some memory was released.

    False, doing nothing, where there is no glibc.
    """
    return bool(_MALLOC_TRIM(0)) if _MALLOC_TRIM is not None else False


_DEFAULT_TRIM: Callable[[], bool] | None = trim_heap if trim_available() else None


class HeapTrimmer:
    """Calls `trim` at most once every `every_s` seconds, from a loop that calls `maybe_trim`.

    Args:
        every_s: the interval between trims.
        trim: what trims (default `trim_heap`; None where there is no glibc: then nothing is done).
    """

    def __init__(
        self,
        every_s: float = TRIM_EVERY_S,
        trim: Callable[[], bool] | None = _DEFAULT_TRIM,
    ) -> None:
        self.every_s = every_s
        self._trim = trim
        self._next: float | None = None
        self.trims = 0
        self.last_ms = 0.0  # how long the last trim took

    @property
    def enabled(self) -> bool:
        """False where there is nothing to trim with."""
        return self._trim is not None

    def maybe_trim(self, now: float) -> bool:
        """Trim when `every_s` has passed since the last trim (or the first call); True when it trimmed."""
        if self._trim is None:
            return False
        if self._next is None:
            self._next = now + self.every_s
            return False
        if now < self._next:
            return False
        self._next = now + self.every_s
        start = time.perf_counter()
        self._trim()
        self.last_ms = (time.perf_counter() - start) * 1e3
        self.trims += 1
        return True


__all__ = ["TRIM_EVERY_S", "HeapTrimmer", "trim_available", "trim_heap"]
