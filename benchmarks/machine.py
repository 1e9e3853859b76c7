"""The machine a benchmark ran on, printed with every figure table (shared by the scripts here)."""
from __future__ import annotations

import os
import platform

import numpy as np


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions() -> str:
    import pinocchio
    import scipy

    try:
        import mujoco
        mj = mujoco.__version__
    except ImportError:
        mj = "not installed"
    from contact_laws import _jit

    try:
        import numba
        nb = numba.__version__
    except ImportError:
        nb = "not installed"
    path = "compiled path" if _jit.ENABLED else "NumPy path (ROVER_SIM_JIT=0 or no Numba)"
    return (f"Python {platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}, "
            f"pinocchio {pinocchio.__version__}, mujoco {mj}, numba {nb}; {path}")


def load() -> str:
    try:
        return "load average %.2f %.2f %.2f" % os.getloadavg()
    except OSError:  # pragma: no cover
        return "load average n/a"


def machine_block() -> str:
    u = platform.uname()
    threads = os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS") or "default"
    return (f"machine: {u.system} {u.release} {u.machine}; CPU '{cpu_model()}', {os.cpu_count()} "
            f"logical CPUs; BLAS threads: {threads}\n"
            f"         {versions()}\n"
            f"         {load()} (at the time this table was printed)")
