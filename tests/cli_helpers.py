"""What the CLI test files share: an in-process call of ``rover-sim`` and the environment of a
subprocess that imports this checkout."""
from __future__ import annotations

import os
import pathlib

from rover_sim.cli import main

ROOT = pathlib.Path(__file__).resolve().parent.parent


def run_cli(capsys, *argv):
    """``rover-sim ARGV`` in this process: (exit code, stdout, stderr)."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def subprocess_env() -> dict[str, str]:
    """os.environ with this checkout first on PYTHONPATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env
