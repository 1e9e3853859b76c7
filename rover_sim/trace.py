"""Trace files (``.npz``), DESIGN §6: written atomically, read with a schema check.

Required channels (N samples, nw wheels): ``time`` (N,), ``q`` (N, nq), ``v`` (N, nv),
``base_position`` (N, 3), ``wheel_names`` (nw,), ``wheel_sinkage`` (N, nw) [m], ``wheel_slip``
(N, nw), ``wheel_slip_angle`` (N, nw) [rad], ``wheel_force`` (N, nw, 3) [N, in (t, l, n)],
``wheel_torque`` (N, nw) [N·m about the axle], and ``meta``: a JSON string with the scenario,
law, parameters, versions and ``schema_version``.

Optional channels we add: ``wheel_in_contact`` (N, nw) bool, ``joint_effort`` (N, nv) [N·m or N],
``row_force`` (N, nrows) multipliers of the joint rows (names in ``meta["row_names"]``),
``wheel_frame`` (N, nw, 3, 3): columns t, l, n of each contact frame in world, ``wheel_contact_point``
(N, nw, 3) [m]: the origin of C in world, ``terrain_x`` (nx,), ``terrain_y`` (ny,), ``terrain_z``
(nx, ny) [m]: the surface sampled over the driven area, so that playback never needs to rebuild
the terrain.  ``body_names`` (nb,): the links with rigid body contact (rover_sim.body_contact),
``body_in_contact`` (N, nb) bool: which of them touch the ground over each sample's step,
``body_force`` (N, nb, 3) [N, world]: the total contact force on each.
"""
from __future__ import annotations

import json
import os
import tempfile
import zipfile
from typing import Any, Mapping

import numpy as np

SCHEMA_VERSION = 1

REQUIRED = ("time", "q", "v", "base_position", "wheel_names", "wheel_sinkage", "wheel_slip",
            "wheel_slip_angle", "wheel_force", "wheel_torque", "meta")


class TraceError(ValueError):
    """A trace that is missing, of another format, or of a newer schema; one line with the file."""


def atomic_write(path: str, write_fn, suffix: str = "") -> None:
    """Write through a temporary file in the same directory and rename it into place, so that an
    interrupted or failed write never leaves a half-written ``path``."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=suffix or os.path.splitext(path)[1])
    os.close(fd)
    try:
        write_fn(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_trace(path: str, channels: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    meta = dict(meta)
    meta["schema_version"] = SCHEMA_VERSION
    arrays = {k: np.asarray(v) for k, v in channels.items()}
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True, default=json_default))
    validate(arrays, path)

    def _write(tmp):
        with open(tmp, "wb") as fh:  # a file object keeps numpy from appending ".npz"
            np.savez_compressed(fh, **arrays)

    atomic_write(path, _write, suffix=".npz")


def versions() -> dict[str, str]:
    """The versions a trace records (rover_sim and the numerical stack)."""
    import sys

    import scipy

    out = {"rover_sim": _rover_sim_version(), "numpy": np.__version__, "scipy": scipy.__version__,
           "python": sys.version.split()[0]}
    try:
        import pinocchio

        out["pinocchio"] = pinocchio.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def _rover_sim_version() -> str:
    from . import __version__

    return __version__


def law_params(law) -> dict[str, Any]:
    """A law's parameters by name (its soil is recorded separately, resolved)."""
    import dataclasses

    return {f.name: getattr(law, f.name) for f in dataclasses.fields(law) if f.name != "soil"}


def run_meta(scn, r, trace) -> dict[str, Any]:
    """The ``meta`` of a trace of ``scn`` run as ``r`` (its :class:`~rover_sim.run.Run`): what ``rover-sim run`` writes, what
    golden traces carry, and what playback and ``compare`` read (URDF, joints, wheels, rows)."""
    sim = r.sim
    m = sim.model
    pm = m.pin_model
    joints = [{"name": pm.names[j], "iq": pm.joints[j].idx_q, "iv": pm.joints[j].idx_v,
               "nq": pm.joints[j].nq, "nv": pm.joints[j].nv} for j in range(1, pm.njoints)]
    scenario = scn.as_dict()
    return {"scenario": scenario, "law": scn.law.name, "law_params": law_params(scn.law),
            "soil": scenario["soil"]["resolved"], "versions": versions(),
            "row_names": list(trace.row_names), "wheel_names": list(trace.wheel_names),
            "wheel_joints": [w.joint for w in m.wheels],
            "wheel_radius": [w.radius for w in m.wheels], "wheel_width": [w.width for w in m.wheels],
            "urdf": os.path.abspath(m.urdf), "floating": bool(m.floating), "joints": joints,
            "dt": sim.h, "record_every": scn.record_every, "gravity": sim.gravity,
            "energy_J": trace.energy_J, "testbed": r.rig,
            "body_names": list(getattr(trace, "body_names", [])),
            "joint_modes": dict(getattr(sim, "joint_modes", {}))}


def json_default(o):
    """JSON for the NumPy values a meta may hold; anything else as its str()."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def read_trace(path: str) -> dict[str, Any]:
    """Load a trace; returns the channels with ``meta`` decoded to a dict."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise TraceError(f"{path}: trace file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise TraceError(f"{path}: not a rover_sim trace (.npz): {exc}") from None
    validate(arrays, path)
    out = dict(arrays)
    out["meta"] = json.loads(str(arrays["meta"]))
    return out


def validate(arrays: Mapping[str, np.ndarray], path: str = "<trace>") -> None:
    """Schema check: required channels present with consistent shapes and finite values."""
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise TraceError(f"{path}: not a rover_sim trace: missing channel(s) {', '.join(missing)}")
    try:
        meta = json.loads(str(arrays["meta"]))
    except json.JSONDecodeError:
        raise TraceError(f"{path}: meta: not valid JSON") from None
    ver = meta.get("schema_version")
    if not isinstance(ver, int):
        raise TraceError(f"{path}: meta.schema_version: missing")
    if ver > SCHEMA_VERSION:
        raise TraceError(f"{path}: meta.schema_version: {ver} is newer than this rover_sim "
                         f"reads ({SCHEMA_VERSION}); upgrade rover_sim")
    N = arrays["time"].shape[0]
    nw = arrays["wheel_names"].shape[0]
    expect = {"base_position": (N, 3), "wheel_sinkage": (N, nw), "wheel_slip": (N, nw),
              "wheel_slip_angle": (N, nw), "wheel_force": (N, nw, 3), "wheel_torque": (N, nw)}
    for k, shape in expect.items():
        if arrays[k].shape != shape:
            raise TraceError(f"{path}: {k}: shape {arrays[k].shape}, expected {shape}")
    for k in ("q", "v"):
        if arrays[k].ndim != 2 or arrays[k].shape[0] != N:
            raise TraceError(f"{path}: {k}: shape {arrays[k].shape}, expected ({N}, ·)")
    for k in ("time", "q", "v", "base_position", "wheel_sinkage", "wheel_slip",
              "wheel_slip_angle", "wheel_force", "wheel_torque"):
        if not np.all(np.isfinite(arrays[k])):
            raise TraceError(f"{path}: {k}: holds NaN or infinite values")
