"""The operator console (viser app), live sources and the `handover` command."""

import os

# Small per-frame matrices: OpenBLAS' threads only add stalls (measured 9-40 ms at p90 with
# two threads on two busy cores, ~0.5 ms with one). Must be set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
