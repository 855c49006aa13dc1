"""The batch (`python -m ecoat.batch`) run as a child process, as a farm or a
shell runs it: what the batch, job and farm tests share."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import ROOT, sha256


def batch_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT / "addon"))


def run_batch(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "ecoat.batch", *args]
    return subprocess.run(command, capture_output=True, text=True, env=batch_env(), timeout=600, check=False, cwd=cwd)


def start_batch(*args: str) -> subprocess.Popen:
    """The batch started, its output read as it comes (`signal_at`)."""
    return subprocess.Popen(
        [sys.executable, "-m", "ecoat.batch", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=batch_env(),
    )


def signal_at(process: subprocess.Popen, marker: str, sig: int = signal.SIGINT, delay: float = 0.0) -> str | None:
    """Reads the batch's output until a line holding MARKER, then, DELAY
    seconds later, sends SIG; the line, or None when the output ended first."""
    for line in process.stdout:
        if marker in line:
            time.sleep(delay)
            process.send_signal(sig)
            return line
    return None


def coating_label(dataset: Path) -> str:
    """The coating's part of an output name as docs/farm.md states it, computed
    here rather than by the batch: the file's stem and the first 8 hex digits
    of its SHA-256."""
    return f"{dataset.stem}-{sha256(dataset)[:8]}"
