"""Compilation of the per-step kernels with Numba: the one implementation of every hot path.

Each hot path (contact geometry, every built-in law, the KKT solve, the configuration update) is
written once, as a loop-level kernel decorated with :func:`njit`.  Numba compiles it to machine
code; with ``ROVER_SIM_JIT=0`` (read once, here, at import) the *same* functions run as plain
Python, for debugging with a Python debugger or coverage — slowly (≈ 200× slower on the main
job), never as a second implementation.  What checks the kernels are the oracles in ``tests/`` written from the
equations (dense solves, scipy quadrature, Pinocchio's kinematics).

Options, and why:

- ``cache=True``: the first call compiles (seconds) and writes the machine code next to the source
  (or in Numba's user cache when that is not writable); later processes load it.  Numba checks
  only the stamp of the file that defines a cached function, not of the kernels it calls in other
  modules (the fused step in ``rover_sim/step.py`` inlines every law): an edited law would run its
  old machine code.  So at import :func:`_drop_stale_cache` hashes the sources of both packages'
  kernel modules and, when the hash changed, removes their cached machine code (the next run compiles afresh).
- ``error_model="numpy"``: division by zero gives ``inf``/``nan`` as the NumPy path does, instead
  of raising, and costs no check per division.
- no ``fastmath``: IEEE arithmetic, so a run is bit-identical from one process to the next (and
  the interpreted kernels differ from the compiled ones by round-off only).  The one exception is opt-in, for inner
  products: ``njit(fn, reduce=True)`` lets the compiler reassociate the sum (and fuse multiply-add)
  so that it vectorises (2–3× faster on the Delassus build's Gram products, n = 20, measured
  here; a plain loop is one chain of dependent additions).
  The order it picks is fixed in the machine code, so a run stays bit-identical on the same
  machine — as NumPy's BLAS is, which also sums in a CPU-dependent order.
"""
from __future__ import annotations

import hashlib
import os

import numba as _numba  # a required dependency

if os.environ.get("ROVER_SIM_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
    _numba = None  # the kernels run interpreted

ENABLED: bool = _numba is not None
_PACKAGES = ("contact_laws", "rover_sim")
_STAMP = "rover_sim_kernels.sha256"


def _drop_stale_cache(root: str | None = None) -> None:
    """Remove both packages' Numba cache files when any of their kernel modules changed (module
    docstring); ``root`` holds the two package directories (default: where this file is)."""
    root = root or os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    dirs = [os.path.join(root, p) for p in _PACKAGES]
    h = hashlib.sha256()
    for d in dirs:
        for f in sorted(os.listdir(d)):
            if f.endswith(".py"):
                with open(os.path.join(d, f), "rb") as fh:
                    src = fh.read()
                if b"njit" in src:  # a module with kernels (editing the CLI recompiles nothing)
                    h.update(f.encode() + b"\0" + src)
    digest = h.hexdigest()
    stamp = os.path.join(dirs[0], "__pycache__", _STAMP)
    try:
        with open(stamp) as fh:
            if fh.read().strip() == digest:
                return
    except OSError:
        pass
    try:  # a read-only install: Numba caches elsewhere, and its sources do not change in place
        for d in dirs:
            cache = os.path.join(d, "__pycache__")
            for f in os.listdir(cache) if os.path.isdir(cache) else ():
                if f.endswith((".nbi", ".nbc")):
                    os.remove(os.path.join(cache, f))
        os.makedirs(os.path.dirname(stamp), exist_ok=True)
        with open(stamp, "w") as fh:
            fh.write(digest + "\n")
    except OSError:
        pass


if ENABLED:
    _drop_stale_cache()


def njit(fn=None, *, reduce: bool = False, inline: bool = False):
    """Compile ``fn`` with the options above, or return it unchanged without Numba.

    With ``ROVER_SIM_JIT=0`` the function is returned as it is (interpreted).  ``reduce=True``:
    see the module docstring (inner products only).  ``inline=True``: a small helper is inlined
    into its callers at Numba's IR level instead of being compiled as a function of its own
    (each compiled function costs ~0.5 s of Numba's pipeline on a first run)."""
    if fn is None:
        return lambda f: njit(f, reduce=reduce, inline=inline)
    if _numba is None:
        return fn
    fastmath = {"reassoc", "contract"} if reduce else False
    return _numba.njit(cache=True, error_model="numpy", fastmath=fastmath,
                       inline="always" if inline else "never")(fn)


def specialise(template, name: str, **kernels):
    """``template`` compiled as a function of its own named ``name``, its global names
    ``kernels`` bound to the given kernels (the rest of its module's globals as they are).

    Why a copy and not a kernel argument: a kernel passed as an argument is a first-class
    function, called through a pointer, which Numba can neither inline nor cache; a direct call
    of a global is linked and cached.  Each specialisation is cached under its own ``name``
    (rover_sim.step's fused steps, rover_sim.body_contact's joint-row stages)."""
    import types

    fn = types.FunctionType(template.__code__, dict(template.__globals__, **kernels), name)
    fn.__qualname__, fn.__module__, fn.__doc__ = name, template.__module__, template.__doc__
    return njit(fn)
