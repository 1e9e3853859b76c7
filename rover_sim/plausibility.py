"""Plausibility warnings during a run: an observer of :func:`rover_sim.run.run`.

A run can be numerically fine and physically meaningless; these checks say so, one line each,
without stopping it (the physics errors of the URDF itself stop it earlier, at load, in
:mod:`rover_sim.urdf_input`).  Checked on the state ``q_k`` of every ``every``-th step (default:
``CHECK_DT`` of simulated time; what they look for lasts longer, and a check costs about as much
as a step's Python overhead):

- chassis below the terrain surface: the lowest point of the base body's collision shapes (the
  links welded to the root joint, wheels excepted; its centre of mass when it has none), in world,
  ``min_i (p_i,z − h(p_i,x, p_i,y)) < −CHASSIS_MARGIN``.  Box corners, 24 points per rim of a
  cylinder, a sphere's centre minus its radius, a mesh's convex-hull vertices;
- wheel sinkage beyond half its radius: ``z_w > SINK_FRACTION · r_w`` (DESIGN §3 sinkage; Wong's
  rigid-wheel equations lose meaning as the entry angle ``θ_f = arccos(1 − z/r)`` passes 60°);
- a joint past its URDF position limit: ``q_j < lower − LIMIT_TOL`` or ``q_j > upper + LIMIT_TOL``
  (revolute and prismatic joints with a ``<limit>``);
- a wheel carrying no load for the whole run: never in contact with ``F_n > 0`` at a sample,
  in a run long enough to tell: ``t_end ≥ 2 √(2 r / g)``, twice the time a wheel hanging a radius
  above the ground takes to fall onto it (shorter runs, or g = 0, say nothing).

Each kind warns once per body or joint, at its first occurrence; the record keeps the first time
and the worst value over the run.  The model's load-time warnings (near-miss axles, rejected wheel
candidates, ignored mimics) are carried along under kind ``model``.  ``warnings`` are what
``rover-sim run`` counts in its summary and stores in the trace's ``meta["warnings"]``.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Sequence

import numpy as np
import pinocchio as pin

CHASSIS_MARGIN = 0.01   # m: deeper than this below the surface is not a soft-soil footprint
SINK_FRACTION = 0.5     # of the wheel radius
LIMIT_TOL = 1e-3        # rad or m past a URDF limit
RIM_POINTS = 24         # per rim of a cylinder
CHECK_DT = 0.05         # s between checks (20 Hz)


def _shape_points(col, src) -> tuple[np.ndarray, float]:
    """Points of one collision shape in its link frame, and a radius to subtract below them."""
    from .urdf_input import origin_of, rpy_matrix

    xyz, rpy = origin_of(col, "collision")
    R = rpy_matrix(rpy)
    g = col.find("geometry")
    if g is None or not len(g):
        return np.zeros((0, 3)), 0.0
    el = g[0]
    if el.tag == "box":
        sx, sy, sz = (float(x) for x in el.get("size", "0 0 0").split())
        P = np.array([[i * sx, j * sy, k * sz] for i in (-.5, .5) for j in (-.5, .5) for k in (-.5, .5)])
        extra = 0.0
    elif el.tag == "cylinder":
        r, h = float(el.get("radius")), float(el.get("length"))
        a = np.linspace(0.0, 2 * np.pi, RIM_POINTS, endpoint=False)
        ring = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
        P = np.vstack([ring + [0, 0, -h / 2], ring + [0, 0, h / 2]])
        extra = 0.0
    elif el.tag == "sphere":
        P, extra = np.zeros((1, 3)), float(el.get("radius"))
    elif el.tag == "mesh":
        path = el.get("filename") or ""
        if not os.path.isfile(path):
            return np.zeros((0, 3)), 0.0
        try:
            import trimesh

            m = trimesh.load(path, force="mesh")
            P = np.asarray(m.convex_hull.vertices, float)
        except Exception:  # noqa: BLE001 - an unreadable visual mesh: no points from it
            return np.zeros((0, 3)), 0.0
        scale = el.get("scale")
        if scale:
            P = P * np.array([float(x) for x in scale.split()])
        extra = 0.0
    else:
        return np.zeros((0, 3)), 0.0
    return P @ R.T + xyz, extra


def chassis_points(model) -> tuple[np.ndarray, np.ndarray, str]:
    """Points of the base body in the root joint's frame (n, 3), the radius below each (n,), and
    the names of the links they come from."""
    pm, src = model.pin_model, model.source
    wheels = {w.name for w in model.wheels}
    pts, ext, names = [], [], []
    links = src.links() if src is not None else {}
    for fr in pm.frames:
        if fr.type != pin.FrameType.BODY or fr.parentJoint != 1 or fr.name in wheels:
            continue
        ln = links.get(fr.name)
        if ln is None:
            continue
        for col in ln.findall("collision"):
            P, e = _shape_points(col, src)
            if len(P):
                M = fr.placement
                pts.append(P @ M.rotation.T + M.translation)
                ext.append(np.full(len(P), e))
                names.append(fr.name)
    if not pts:  # no collision shape: its centre of mass
        return pm.inertias[1].lever.reshape(1, 3).copy(), np.zeros(1), pm.names[1] + " (centre of mass)"
    return np.vstack(pts), np.concatenate(ext), ", ".join(dict.fromkeys(names))


def _quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation of the unit quaternion (x, y, z, w) (Pinocchio's free-flyer order)."""
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class Plausibility:
    """The observer (module docstring).  ``emit(line)`` is called once per new warning (the CLI
    prints it on stderr); ``warnings`` holds them as dicts ``{kind, subject, t, value, first_value,
    message}``: ``t`` and ``first_value`` at the first occurrence, ``value`` the worst of the run
    (m of depth or sinkage, rad or m past a limit); None for the model's load-time warnings."""

    def __init__(self, every: int | None = None, emit: Callable[[str], None] | None = None,
                 given: Sequence[str] = ()):
        self.every = every
        self.emit = emit
        self.given = tuple(given)   # the scenario's start-time warnings (scenario.implausible)
        self.warnings: list[dict[str, Any]] = []
        self._seen: dict[tuple[str, str], dict[str, Any]] = {}

    # ---------------------------------------------------------------------------- set-up
    def start(self, r, data) -> None:
        sim = r.sim
        m = sim.model
        self.every = int(self.every or max(1, round(CHECK_DT / r.sim.h)))
        self._r = np.array([w.radius for w in m.wheels])
        self._z_max = SINK_FRACTION * self._r
        self._names = [w.name for w in m.wheels]
        self._loaded = np.zeros(m.nw, dtype=bool)
        self._floating = bool(m.floating)
        if self._floating:
            self._P, self._ext, self._chassis = chassis_points(m)
        lim = [(j, m.iq(j), lo, hi) for j, (lo, hi) in m.limits.items()
               if m.pin_model.joints[m.pin_model.getJointId(j)].nq == 1]
        self._lim_names = [x[0] for x in lim]
        self._lim_iq = np.array([x[1] for x in lim], dtype=np.int64)
        self._lo = np.array([x[2] for x in lim])
        self._hi = np.array([x[3] for x in lim])
        self._terrain = sim.terrain
        for line in m.warnings:
            self._add("model", "", None, None, line)  # JSON null: not a time of the run
        for line in self.given:
            self._add("scenario", "", None, None, line)

    def _add(self, kind: str, subject: str, t: float, value: float, message: str) -> None:
        key = (kind, subject)
        if kind not in ("model", "scenario") and key in self._seen:
            rec = self._seen[key]
            if value > rec["value"]:
                rec["value"] = value
            return
        rec = {"kind": kind, "subject": subject, "t": t, "value": value, "first_value": value,
               "message": message}
        self._seen[key] = rec
        self.warnings.append(rec)
        if self.emit is not None:
            self.emit(message)

    # ---------------------------------------------------------------------------- checks
    def after_step(self, r, data) -> bool:
        if (data.k - 1) % self.every:
            return False
        cs = data.contact
        self._loaded |= cs.in_contact & (data.lam_out[:, 2] > 0.0)
        t, q = data.t_prev, data.q_prev
        z = cs.z
        if (z > self._z_max).any():
            for i in np.nonzero(z > self._z_max)[0]:
                self._add("sinkage", self._names[i], t, float(z[i]),
                          f"t = {t:.3f} s: wheel '{self._names[i]}' sinks {z[i]:.4f} m, beyond half "
                          f"its radius ({self._z_max[i]:.4f} m)")
        if len(self._lim_iq):
            qj = q[self._lim_iq]
            past = np.maximum(self._lo - qj, qj - self._hi)
            if past.max() > LIMIT_TOL:
                for k in np.nonzero(past > LIMIT_TOL)[0]:
                    self._add("joint_limit", self._lim_names[k], t, float(past[k]),
                              f"t = {t:.3f} s: joint '{self._lim_names[k]}' at {qj[k]:.4f}, past its "
                              f"URDF limit [{self._lo[k]:g}, {self._hi[k]:g}] by {past[k]:.4f}")
        if self._floating:
            self._chassis_check(t, q)
        return False

    def _chassis_check(self, t: float, q: np.ndarray) -> None:
        W = self._P @ _quat_matrix(*q[3:7].tolist()).T + q[:3]
        depth = self._terrain.height(W[:, 0], W[:, 1]) - (W[:, 2] - self._ext)
        worst = float(depth.max())
        if worst > CHASSIS_MARGIN:
            self._add("chassis", self._chassis, t, worst,
                      f"t = {t:.3f} s: chassis ({self._chassis}) below the terrain surface by "
                      f"{worst:.4f} m")

    def finish(self, r, data) -> None:
        g = float(r.sim.gravity)
        if not g > 0.0:
            return
        settle = 2.0 * np.sqrt(2.0 * self._r / g)
        for i in np.nonzero(~self._loaded & (data.t - r.t0 >= settle))[0]:
            self._add("no_load", self._names[i], data.t, 0.0,
                      f"wheel '{self._names[i]}' carried no load during the whole run "
                      f"({data.t:.3f} s)")

    def note(self, kind: str, message: str) -> None:
        """A warning found after the run from its recorded samples (joint limits, body contact)."""
        self._add(kind, message, None, None, message)

    def count(self) -> int:
        return len(self.warnings)
