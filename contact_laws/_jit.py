"""Optional compilation of the hot per-step kernels with Numba.

``contact_laws`` runs on NumPy and SciPy alone (DESIGN §2): every law has a vectorised NumPy
implementation, which is the reference.  A step of a six-wheel rover is a few hundred small-array
NumPy calls of 1–3 µs each, so the laws and the integrator also carry loop-level kernels that
Numba compiles to machine code (``benchmarks/README.md`` has the figures).  They are used when
Numba is importable and ``ROVER_SIM_JIT`` is not ``0``; the tests check every compiled kernel
against its NumPy reference.

Options, and why:

- ``cache=True``: the first call compiles (seconds) and writes the machine code next to the source
  (or in Numba's user cache when that is not writable); later processes load it.
- ``error_model="numpy"``: division by zero gives ``inf``/``nan`` as the NumPy path does, instead
  of raising, and costs no check per division.
- no ``fastmath``: IEEE arithmetic, so the compiled and NumPy paths differ only by round-off and a
  run is bit-identical from one process to the next.  The one exception is opt-in, for inner
  products: ``njit(fn, reduce=True)`` lets the compiler reassociate the sum (and fuse multiply-add)
  so that it vectorises (2–3× faster on the Delassus build's Gram products, n = 20, measured
  here; a plain loop is one chain of dependent additions).
  The order it picks is fixed in the machine code, so a run stays bit-identical on the same
  machine — as NumPy's BLAS is, which also sums in a CPU-dependent order.
"""
from __future__ import annotations

import os

try:  # pragma: no cover - which branch runs depends on the environment
    if os.environ.get("ROVER_SIM_JIT", "1").strip() in ("0", "false", "no", "off"):
        raise ImportError("disabled by ROVER_SIM_JIT")
    import numba as _numba
except ImportError:
    _numba = None

ENABLED: bool = _numba is not None


def njit(fn=None, *, reduce: bool = False):
    """Compile ``fn`` with the options above, or return it unchanged without Numba.

    Without Numba the plain-Python kernel still runs (slowly); callers choose the NumPy path
    when ``ENABLED`` is false.  ``reduce=True``: see the module docstring (inner products only)."""
    if fn is None:
        return lambda f: njit(f, reduce=reduce)
    if _numba is None:
        return fn
    fastmath = {"reassoc", "contract"} if reduce else False
    return _numba.njit(cache=True, error_model="numpy", fastmath=fastmath)(fn)
