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

The law's diagnostics (present only with ``[record] law_extras = true``): ``law_<name>``
(N, nw) for every per-wheel entry of the law's ``LawOutput.extras`` (``bekker``: ``theta_f``,
``theta_m`` [rad], ``standstill_factor``, ``damping_coefficient`` [N·s/m], ``sinkage_predicted``
[m]; ``elastoplastic``: ``theta_f``, ``theta_m``, ``sigma_max``, ``stiffness_z`` …), of the step
from each sample, from the law's Python ``evaluate`` on the inputs the step had.

Deformable terrain (issue 18; present only for runs with ``[terrain] deformable = true``):
``terrain_cell_m`` 0-d [m], the cell size Δ (cell (i, j) is centred at x = iΔ, y = jΔ);
``terrain_ij`` (K, 2) int, the touched cells sorted by (i, j); ``terrain_dh`` (K,) [m], the final
surface offset from the base terrain (< 0 in ruts, > 0 on berms); ``terrain_zu`` (K,) [m] ≥ 0,
the deepest pressed depth; ``terrain_pmax`` (K,) [Pa] ≥ 0, the largest pressure carried
(and, when the terrain writes them, ``terrain_vc`` (K,) [m³] the volume compaction took from the
cell's column and ``terrain_j`` (K,) [m] its accumulated shear displacement, each checked for its
length and finiteness).
Snapshots: ``terrain_snap_time`` (S,) [s] increasing, ``terrain_snap_count`` (S,) int,
``terrain_snap_ij`` (Σ count, 2) int and ``terrain_snap_dh`` (Σ count,) [m]: snapshot s is rows
[Σ count[:s], Σ count[:s+1]), every cell touched by then, sorted by (i, j).
"""
from __future__ import annotations

import json
import os
from typing import Any, Mapping

import numpy as np

SCHEMA_VERSION = 1

REQUIRED = ("time", "q", "v", "base_position", "wheel_names", "wheel_sinkage", "wheel_slip",
            "wheel_slip_angle", "wheel_force", "wheel_torque", "meta")


class TraceError(ValueError):
    """A trace that is missing, of another format, or of a newer schema; one line with the file."""


def atomic_write(path: str, write_fn, suffix: str = "") -> None:
    """Write through a temporary file beside ``path`` and rename it into place: see
    :func:`rover_sim.fileio.atomic_write` (the one implementation)."""
    from .fileio import atomic_write as _atomic_write

    _atomic_write(path, write_fn, suffix)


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


def run_meta(scn, r, trace, warnings: list | None = None) -> dict[str, Any]:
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
            "warnings": list(warnings or []),  # rover_sim.plausibility: {kind, subject, t, value, message}
            "forward": [float(x) for x in m.forward],
            "wheel_signs": [float(w.sign) for w in m.wheels],
            "model_input": {"xacro_args": dict(scn.model.xacro_args or {}),
                            "packages": dict(scn.model.packages or {})},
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
    """Load a trace and check it fully (:func:`validate`); returns the channels with ``meta``
    decoded to a dict.  Every command that reads a trace (plot, play, compare) reads it here."""
    import io

    from .fileio import InputError, max_bytes, read_input

    path = os.fspath(path)
    limit = max_bytes("trace")
    try:
        data = read_input(path, "trace", limit)
    except InputError as exc:
        raise TraceError(f"{path}: {'trace file not found' if exc.problem == 'not found' else exc.problem}") from None
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise TraceError(f"{path}: not a rover_sim trace: a single {type(z).__name__} "
                             "(an .npy file?), not an .npz archive of channels")
        with z:
            unpacked = sum(info.file_size for info in z.zip.infolist())
            if unpacked > limit:  # a zip bomb, or a trace beyond the read limit once unpacked
                raise TraceError(f"{path}: trace: {unpacked} bytes unpacked; the limit is "
                                 f"{limit} bytes (ROVER_SIM_MAX_INPUT_BYTES)")
            arrays = {k: z[k] for k in z.files}
    except TraceError:
        raise
    except MemoryError:
        raise TraceError(f"{path}: trace: too large to load in memory") from None
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib, numpy's format reader: all bad data
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise TraceError(f"{path}: not a rover_sim trace (.npz): {text}") from None
    meta = validate(arrays, path)
    out = dict(arrays)
    out["meta"] = meta
    return out


_NUMERIC = ("time", "q", "v", "base_position", "wheel_sinkage", "wheel_slip", "wheel_slip_angle",
            "wheel_force", "wheel_torque", "wheel_frame", "wheel_contact_point", "joint_effort",
            "row_force", "terrain_x", "terrain_y", "terrain_z", "terrain_cell_m", "terrain_dh",
            "terrain_zu", "terrain_pmax", "terrain_vc", "terrain_j", "terrain_snap_time",
            "terrain_snap_dh")
DEFORMED = ("terrain_cell_m", "terrain_ij", "terrain_dh", "terrain_zu", "terrain_pmax")
SNAPSHOTS = ("terrain_snap_time", "terrain_snap_count", "terrain_snap_ij", "terrain_snap_dh")


def _shapes(N: int, nw: int, nq: int, nv: int, nrows: int | None,
            nx: int | None, ny: int | None) -> dict[str, tuple]:
    """Expected shape of each channel (None: any length on that axis)."""
    return {"time": (N,), "q": (N, nq), "v": (N, nv), "base_position": (N, 3),
            "wheel_names": (nw,), "wheel_sinkage": (N, nw), "wheel_slip": (N, nw),
            "wheel_slip_angle": (N, nw), "wheel_force": (N, nw, 3), "wheel_torque": (N, nw),
            "wheel_in_contact": (N, nw), "wheel_frame": (N, nw, 3, 3),
            "wheel_contact_point": (N, nw, 3), "joint_effort": (N, nv), "row_force": (N, nrows),
            "terrain_x": (nx,), "terrain_y": (ny,), "terrain_z": (nx, ny)}


def _meta(arrays: Mapping[str, np.ndarray], path: str) -> dict[str, Any]:
    m = np.asarray(arrays["meta"])
    if m.ndim != 0 or m.dtype.kind not in "US":
        raise TraceError(f"{path}: meta: must be one JSON string, got a {m.dtype} array of shape "
                         f"{m.shape}")
    try:
        meta = json.loads(str(m.item().decode("utf-8") if m.dtype.kind == "S" else m.item()))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        raise TraceError(f"{path}: meta: not valid JSON") from None
    if not isinstance(meta, dict):
        raise TraceError(f"{path}: meta: must be a JSON object, got {type(meta).__name__}")
    ver = meta.get("schema_version")
    if not isinstance(ver, int) or isinstance(ver, bool):
        raise TraceError(f"{path}: meta.schema_version: missing")
    if ver > SCHEMA_VERSION:
        raise TraceError(f"{path}: meta.schema_version: {ver} is newer than this rover_sim "
                         f"reads ({SCHEMA_VERSION}); upgrade rover_sim")
    rows = meta.get("row_names")
    if rows is not None and not (isinstance(rows, list) and all(isinstance(r, str) for r in rows)):
        raise TraceError(f"{path}: meta.row_names: must be a list of strings")
    return meta


def validate(arrays: Mapping[str, np.ndarray], path: str = "<trace>") -> dict[str, Any]:
    """The full schema check of a trace (module docstring): required channels present, every
    known channel of the right dtype (real numbers, strings for ``wheel_names``, booleans for
    ``wheel_in_contact``) and shape, numbers finite, at least one sample, time strictly
    increasing, ``meta`` one JSON object of a schema this version reads.  Returns the decoded
    meta; raises :class:`TraceError` naming the file and the channel."""
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise TraceError(f"{path}: not a rover_sim trace: missing channel(s) {', '.join(missing)}")
    meta = _meta(arrays, path)
    a = {k: np.asarray(v) for k, v in arrays.items()}
    law = tuple(k for k in a if k.startswith("law_"))   # the law's diagnostics, (N, nw)
    numeric = _NUMERIC + law
    for k in numeric:
        if k in a and (a[k].dtype.kind not in "fiu"):
            raise TraceError(f"{path}: {k}: must hold real numbers, got dtype {a[k].dtype}")
    if a["wheel_names"].dtype.kind not in "US":
        raise TraceError(f"{path}: wheel_names: must hold strings, got dtype {a['wheel_names'].dtype}")
    if "wheel_in_contact" in a and a["wheel_in_contact"].dtype.kind != "b":
        raise TraceError(f"{path}: wheel_in_contact: must hold booleans, got dtype "
                         f"{a['wheel_in_contact'].dtype}")
    for k in ("time", "wheel_names", "q", "v"):
        if a[k].ndim != (1 if k in ("time", "wheel_names") else 2):
            raise TraceError(f"{path}: {k}: must be {'1' if k in ('time', 'wheel_names') else '2'}-D, "
                             f"got shape {a[k].shape}")
    N, nw = a["time"].shape[0], a["wheel_names"].shape[0]
    if N == 0:
        raise TraceError(f"{path}: time: no samples")
    rows = meta.get("row_names")
    tx, ty = a.get("terrain_x"), a.get("terrain_y")
    expect = _shapes(N, nw, a["q"].shape[1], a["v"].shape[1],
                     len(rows) if rows is not None else None,
                     tx.shape[0] if tx is not None and tx.ndim == 1 else None,
                     ty.shape[0] if ty is not None and ty.ndim == 1 else None)
    expect.update((k, (N, nw)) for k in law)
    for k, shape in expect.items():
        if k not in a:
            continue
        got = a[k].shape
        if len(got) != len(shape) or any(e is not None and g != e for g, e in zip(got, shape)):
            want = "(" + ", ".join("·" if e is None else str(e) for e in shape) + ")"
            raise TraceError(f"{path}: {k}: shape {got}, expected {want}")
    for k in numeric:
        if k in a and not np.all(np.isfinite(a[k])):
            raise TraceError(f"{path}: {k}: holds NaN or infinite values")
    t = a["time"].astype(float)
    if N > 1 and not np.all(np.diff(t) > 0.0):
        i = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise TraceError(f"{path}: time: must be strictly increasing (sample {i + 1}: "
                         f"{t[i + 1]!r} after {t[i]!r})")
    for k in ("terrain_x", "terrain_y"):
        if k in a and a[k].size > 1 and not np.all(np.diff(a[k].astype(float)) > 0.0):
            raise TraceError(f"{path}: {k}: must be strictly increasing")
    _check_deformed(a, path)
    return meta


def _check_deformed(a: Mapping[str, np.ndarray], path: str) -> None:
    """The deformable-terrain channels (module docstring): all of a group or none, integer
    cells, consistent lengths, snapshot counts summing to their rows, cells sorted without
    repeats, zu and pmax ≥ 0, Δ > 0, snapshot times strictly increasing (finiteness is
    checked with the other numbers)."""
    have = [k for k in DEFORMED + SNAPSHOTS if k in a]
    if not have:
        return
    for group in (DEFORMED, SNAPSHOTS if any(k in a for k in SNAPSHOTS) else ()):
        lack = [k for k in group if k not in a]
        if lack:
            raise TraceError(f"{path}: {lack[0]}: missing (a deformable-terrain trace has all of "
                             f"{', '.join(group)})")
    for k in ("terrain_ij", "terrain_snap_ij", "terrain_snap_count"):
        if k in a and a[k].dtype.kind not in "iu":
            raise TraceError(f"{path}: {k}: must hold integers, got dtype {a[k].dtype}")
    cell = a["terrain_cell_m"]
    if cell.ndim != 0 or not float(cell) > 0.0:
        raise TraceError(f"{path}: terrain_cell_m: must be one number > 0 [m], got shape "
                         f"{cell.shape}" + (f" value {cell.item()!r}" if cell.size == 1 else ""))
    K = a["terrain_ij"].shape[0] if a["terrain_ij"].ndim == 2 else -1
    shapes = {"terrain_ij": (K, 2), "terrain_dh": (K,), "terrain_zu": (K,), "terrain_pmax": (K,)}
    for k in ("terrain_vc", "terrain_j"):   # the deformable terrain's own extra columns
        if k in a:
            shapes[k] = (K,)
    if "terrain_snap_time" in a:
        S = a["terrain_snap_time"].shape[0] if a["terrain_snap_time"].ndim == 1 else -1
        P = a["terrain_snap_ij"].shape[0] if a["terrain_snap_ij"].ndim == 2 else -1
        shapes.update({"terrain_snap_time": (S,), "terrain_snap_count": (S,),
                       "terrain_snap_ij": (P, 2), "terrain_snap_dh": (P,)})
    for k, shape in shapes.items():
        if a[k].shape != shape or -1 in shape:
            want = ", ".join(str(e) if e >= 0 else "·" for e in shape) + "," * (len(shape) == 1)
            raise TraceError(f"{path}: {k}: shape {a[k].shape}, expected ({want})")
    for k in ("terrain_zu", "terrain_pmax"):
        if np.any(a[k] < 0.0):
            raise TraceError(f"{path}: {k}: must be >= 0, got {float(np.min(a[k]))!r}")
    _check_sorted(a["terrain_ij"], path, "terrain_ij")
    if "terrain_snap_time" not in a:
        return
    t = a["terrain_snap_time"].astype(float)
    if not np.all(np.diff(t) > 0.0):
        i = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise TraceError(f"{path}: terrain_snap_time: must be strictly increasing (snapshot "
                         f"{i + 1}: {t[i + 1]!r} after {t[i]!r})")
    count = a["terrain_snap_count"].astype(np.int64)
    if np.any(count < 0) or int(count.sum()) != P:
        raise TraceError(f"{path}: terrain_snap_count: must be >= 0 and sum to the "
                         f"{P} rows of terrain_snap_ij, got sum {int(count.sum())}")
    _check_sorted(a["terrain_snap_ij"], path, "terrain_snap_ij", starts=np.cumsum(count)[:-1])


def _check_sorted(ij: np.ndarray, path: str, name: str, starts=()) -> None:
    """Cells sorted by (i, j), no cell twice; ``starts``: rows where a new sorted run begins."""
    if len(ij) < 2:
        return
    d = np.diff(ij.astype(np.int64), axis=0)
    ok = (d[:, 0] > 0) | ((d[:, 0] == 0) & (d[:, 1] > 0))
    starts = np.asarray(starts, np.int64)
    ok[starts[(starts > 0) & (starts < len(ij))] - 1] = True
    if not np.all(ok):
        r = int(np.flatnonzero(~ok)[0]) + 1
        raise TraceError(f"{path}: {name}: cells must be sorted by (i, j) without repeats "
                         f"(row {r}: {ij[r].tolist()} after {ij[r - 1].tolist()})")
