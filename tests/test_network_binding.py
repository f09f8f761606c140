"""The web server and the OSC listener bind to 127.0.0.1 unless told otherwise; other hosts warn."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

from conftest import REPO
from test_console_smoke import free_port

from console.sources.frame_sources import OscSource


def test_osc_listens_on_loopback_by_default() -> None:
    source = OscSource(port=free_port())
    try:
        assert source.listener.address[0] == "127.0.0.1"
    finally:
        source.close()


def _start_console(*args: str, home: Path) -> tuple[str, str]:
    """Start `handover console`, wait until it serves, stop it; (stdout, stderr)."""
    env = {"PATH": "/usr/bin:/bin", "HOME": str(home), "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "console", "--light", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 90
        out = ""
        assert proc.stdout is not None
        while "open http" not in out:
            assert time.monotonic() < deadline and proc.poll() is None, out
            out += proc.stdout.readline()
    finally:
        proc.terminate()
        rest, err = proc.communicate(timeout=30)
    return out + rest, err


def test_default_console_serves_loopback_without_warning(tmp_path: Path) -> None:
    out, err = _start_console("--port", str(free_port()), home=tmp_path)
    assert "open http://127.0.0.1:" in out
    assert "warning" not in err


def test_other_hosts_print_warnings(tmp_path: Path) -> None:
    osc_port = free_port()
    out, err = _start_console(
        "--host", "0.0.0.0", "--port", str(free_port()), "--source", f"osc:0.0.0.0:{osc_port}", home=tmp_path
    )
    assert "warning: serving the console on 0.0.0.0" in err
    assert re.search(r"open http://\S+:\d+/\?token=[0-9a-f]{32} \(the token is needed", out), out  # printed as Jupyter does
    assert "warning: listening for OSC on 0.0.0.0" in err
