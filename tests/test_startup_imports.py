"""What each entry point loads: `handover --help` no numpy, `predict` no scikit-learn or Pinocchio, and no import sets the environment.

Checked in fresh interpreters (module caches are per process), by the modules loaded, not by
time: the timings are in `handover bench` and the README.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from conftest import KINECT_STUDY, REPO


def _loaded_after(code: str) -> dict[str, object]:
    """Run `code` in a fresh interpreter (no OPENBLAS_NUM_THREADS set) and return what it printed as JSON."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_command_line_parser_loads_no_numpy() -> None:
    seen = _loaded_after(
        "import json, sys, console.cli; console.cli.build_parser(); print(json.dumps({'numpy': 'numpy' in sys.modules}))"
    )
    assert seen == {"numpy": False}


def test_importing_the_console_sets_no_environment_variable() -> None:
    seen = _loaded_after(
        "import json, os, console, console.app, console.cli, estimators.engine; print(json.dumps({'blas': os.environ.get('OPENBLAS_NUM_THREADS')}))"
    )
    assert seen == {"blas": None}  # only `handover`'s main() chooses one BLAS thread


def test_predicting_loads_neither_scikit_learn_nor_pinocchio() -> None:
    stream = KINECT_STUDY / "subject01_collaborative.csv"
    seen = _loaded_after(
        "import json, sys\n"
        "from estimators.io.model_folder import load_model\n"
        "from estimators.io.recordings import read_recording\n"
        "from estimators.predict import run_engine\n"
        f"estimates = run_engine(read_recording({str(stream)!r}), load_model())\n"
        "print(json.dumps({'sklearn': 'sklearn' in sys.modules, 'pinocchio': 'pinocchio' in sys.modules, 'frames': len(estimates)}))"
    )
    assert seen == {"sklearn": False, "pinocchio": False, "frames": 1916}
