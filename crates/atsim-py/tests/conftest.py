"""Fixtures of the Python suite: the `atsim` binary next to the package, scratch folders."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _binary() -> Path:
    env = os.environ.get("ATSIM_BIN")
    if env:
        return Path(env)
    for profile in ("debug", "release"):
        p = ROOT / "target" / profile / "atsim"
        if p.exists():
            return p
    found = shutil.which("atsim")
    if found:
        return Path(found)
    raise RuntimeError("no atsim binary: build it (cargo build -p atsim-cli) or set ATSIM_BIN")


@pytest.fixture(scope="session")
def cli():
    """Runs `atsim ARGS` and returns its standard output (fails the test on an error)."""
    exe = _binary()

    def run(*args, cwd=None, ok=True):
        p = subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        if ok:
            assert p.returncode == 0, f"atsim {' '.join(map(str, args))}: {p.stderr}"
            return p.stdout
        return p

    return run
