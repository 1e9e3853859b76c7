"""The rover model layer: Pinocchio dynamics and joint-constraint rows from a URDF.

    M(q) v̇ + c(q, v) = f + Aᵀ λ + A_wᵀ λ_w,        A v = b(t)                (seed 001, eq. 1)

``M`` is Pinocchio's composite-rigid-body mass matrix (CRBA), ``c`` its nonlinear effects
(Coriolis, centrifugal and gravity, RNEA at zero acceleration).  ``A`` holds what a kinematic tree
cannot: each URDF ``<mimic>`` pair is one row ``v_j − m·v_k = 0`` (the rocker–bogie differential:
right rocker = −left rocker); prescribed joint velocities (a test-bed carriage, a wheel at constant
spin) and held or locked joints are rows ``e_jᵀ v = b(t)``.  The URDF is read twice: Pinocchio
builds the tree (its parser ignores ``<mimic>``, ``mimic=False``, which is what we want), yourdfpy
reads the mimic pairs and the wheels' collision cylinders.

Like Pinocchio's own split, :class:`RoverModel` is constant (built once from the URDF) and
:class:`RoverData` holds everything a step overwrites.

Input (:mod:`rover_sim.urdf_input`): ``.urdf`` or ``.xacro``, ``package://`` / ``file://`` mesh
paths, physics validated (masses, inertias, axes), Pinocchio built from the checked XML string.

Wheel discovery.  A wheel is a continuous joint (or any joint named in ``[model] wheels``) with
spin axis ``a`` (unit, joint frame J = child link frame).  Its tyre is the largest of the child
link's collisions that is a body of revolution about ``a``:

- a cylinder whose own axis ``R e_z`` (collision ``rpy``) is within ``ALIGN_TOL`` of ``a``:
  misalignment ``δ = atan2(‖R e_z × a‖, |R e_z · a|)``; ``δ ≤ ALIGN_EXACT`` silent,
  ``δ ≤ ALIGN_TOL`` accepted with a warning, more rejected with a line saying so;
- a mesh (STL, OBJ, DAE, ... read with trimesh, ``scale`` applied, placed by its ``origin``): with
  vertices ``p_i`` in J, axial ``s_i = p_i · a`` and radial ``ρ_i = p_i − s_i a``, the radius is
  ``r = max ‖ρ_i‖`` and the width ``b = max s_i − min s_i``; its axis of symmetry (the principal
  axis of the convex hull's inertia nearest ``a``, when that moment is distinct) is held to the
  same tolerances, and it must be round about ``a`` (the largest ``‖ρ_i‖`` in each of
  ``ROUND_SECTORS`` angular sectors within ``ROUND_RTOL`` of ``r``).

The centre O is on the joint axis: ``J_p_O = (c · a) a`` with ``c`` the cylinder's origin or the
mesh's mid-width point.  ``[model] wheels`` may name any link on a revolute or continuous joint,
with radius and width when its collisions give none.

Forward and sides (REP 103: base x forward, z up).  The lateral line is the mean direction of
the wheel axles in the base frame at the neutral configuration (the principal eigenvector of
``Σ a_h a_hᵀ``, ``a_h`` the horizontal part of each axle); forward is ``f = ±(lateral × e_z)``,
the sign taken towards +x (+y when the axles lie along x, with a warning), or given in
``[model] forward``.  A positive spin rolls a wheel along ``a × e_z`` (DESIGN §3,
``t = unit(axle × n)``), so its command sign is ``σ = sign((a × e_z) · f)``; left is
``e_z × f``, a wheel is left or right by the sign of ``(O − base origin) · (e_z × f)``.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin


class ModelError(ValueError):
    """Bad model input; the message is one line naming the file and the field."""


@dataclass(frozen=True)
class Wheel:
    name: str            # wheel link name
    joint: str           # its continuous joint
    joint_id: int        # Pinocchio joint index
    iq: int              # index of the joint in q
    iv: int              # index of the joint in v
    radius: float        # m
    width: float         # m
    J_p_O: np.ndarray    # wheel centre in the joint frame, m
    J_axis: np.ndarray   # spin axis in the joint frame (unit)
    source: str = ""     # where r and b come from: "cylinder", "mesh <file>", "given"
    side: str = ""       # "left", "right" or "centre" (module docstring)
    sign: float = 1.0    # command sign σ: +1 where a positive spin rolls forward


@dataclass(frozen=True)
class Mimic:
    joint: str
    mimicked: str
    multiplier: float
    offset: float        # rad or m


@dataclass
class RoverModel:
    """Constant description of a rover: Pinocchio model, wheels, mimic rows."""

    urdf: str
    pin_model: pin.Model
    floating: bool
    wheels: tuple[Wheel, ...]
    mimics: tuple[Mimic, ...]
    joint_index: dict[str, tuple[int, int]] = field(default_factory=dict)  # name -> (iq, iv)
    forward: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))  # base frame
    forward_how: str = "default +x"
    warnings: tuple[str, ...] = ()       # one line each: near misses, rejected wheels, mimics
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)  # URDF position limits
    source: Any = None                   # the rover_sim.urdf_input.UrdfSource it was built from

    @property
    def nq(self) -> int:
        return self.pin_model.nq

    @property
    def nv(self) -> int:
        return self.pin_model.nv

    @property
    def nw(self) -> int:
        return len(self.wheels)

    @property
    def total_mass(self) -> float:
        return float(sum(I.mass for I in self.pin_model.inertias))

    def set_gravity(self, g: float) -> None:
        """Gravity magnitude in m/s² along −z of the world."""
        self.pin_model.gravity.linear = np.array([0.0, 0.0, -float(g)])

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.pin_model)

    def iv(self, joint: str) -> int:
        try:
            return self.joint_index[joint][1]
        except KeyError:
            raise KeyError(f"unknown joint '{joint}' (joints: {', '.join(self.joint_index)})") from None

    def iq(self, joint: str) -> int:
        try:
            return self.joint_index[joint][0]
        except KeyError:
            raise KeyError(f"unknown joint '{joint}' (joints: {', '.join(self.joint_index)})") from None

    def wheel_centres(self, q: np.ndarray, data=None) -> tuple[np.ndarray, np.ndarray]:
        """World wheel centres O (nw, 3) and spin axes (nw, 3) at q, by forward kinematics into
        ``data`` (a Pinocchio Data; a new one if None).  For set-up and playback, not the step."""
        pd = self.pin_model.createData() if data is None else data
        pin.forwardKinematics(self.pin_model, pd, q)
        W_p_O, axle = np.empty((self.nw, 3)), np.empty((self.nw, 3))
        for i, w in enumerate(self.wheels):
            oMi = pd.oMi[w.joint_id]
            W_p_O[i] = oMi.translation + oMi.rotation @ w.J_p_O
            axle[i] = oMi.rotation @ w.J_axis
        return W_p_O, axle

    def create_data(self) -> "RoverData":
        return RoverData(self)


class RoverData:
    """Mutable per-step quantities (Pinocchio Data plus our caches)."""

    def __init__(self, model: RoverModel):
        self.model = model
        self.pin_data = model.pin_model.createData()
        nv = model.nv
        self._lower = np.tril(np.ones((nv, nv), dtype=bool), -1)  # strict lower triangle

    def compute(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All terms at (q, v): returns ``M`` (symmetric) and ``c``; fills kinematics and Jacobians.

        ``M`` and ``c`` are new arrays (the caller may keep or modify them)."""
        pd = self.pin_data
        pin.computeAllTerms(self.model.pin_model, pd, q, v)  # CRBA (upper triangle), nle, FK, J
        M = pd.M.copy()                                     # pd.M is a view of Pinocchio's data
        np.copyto(M, M.T, where=self._lower)                # mirror the upper triangle (exact)
        return M, pd.nle.copy()


# ------------------------------------------------------------------------------------ loading
ALIGN_EXACT = 1e-6     # rad: a tyre axis this close to the joint axis is aligned, silently
ALIGN_TOL = 2e-3       # rad: up to this a near miss (π written 3.14 and π/2 as 1.57 give 1.8e-3)
CENTRE_RTOL = 1e-2     # of r: a tyre centre farther off the joint axis is eccentric, not a wheel
ROUND_SECTORS = 12     # angular sectors of the roundness test of a mesh tyre
ROUND_RTOL = 0.02      # of r: sector radii differing more: not round about the axis (or eccentric)
DISTINCT_RTOL = 0.02   # principal moments closer than this cannot tell a mesh's axis


def _vec(text: str | None, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.array(default, dtype=float)


def _angle(u: np.ndarray, a: np.ndarray) -> float:
    """Angle between the lines of unit vectors u and a (either sense), rad."""
    return float(np.arctan2(np.linalg.norm(np.cross(u, a)), abs(float(u @ a))))


@dataclass
class _Tyre:
    radius: float        # m
    width: float         # m
    J_p_O: np.ndarray    # m, on the axis
    source: str
    misalign: float      # rad


def _tyre_of_cylinder(col, axis: np.ndarray, where: str):
    """A `_Tyre` or the reason this cylinder is not one."""
    from .urdf_input import origin_of, rpy_matrix

    c = col.find("geometry/cylinder")
    try:
        r, b = float(c.get("radius")), float(c.get("length"))
    except (TypeError, ValueError):
        raise ModelError(f"{where}: collision cylinder needs numbers radius and length, got "
                         f"radius={c.get('radius')!r} length={c.get('length')!r}") from None
    if not (r > 0 and b > 0 and np.isfinite(r) and np.isfinite(b)):
        raise ModelError(f"{where}: collision cylinder radius and length must be > 0 and finite, "
                         f"got {r:g} and {b:g}")
    xyz, rpy = origin_of(col, f"{where}: collision")
    delta = _angle(rpy_matrix(rpy)[:, 2], axis)
    if delta > ALIGN_TOL:
        return f"cylinder r {r:g} m: its axis is {delta:.3g} rad off the joint axis (tolerance {ALIGN_TOL:g})"
    off = float(np.linalg.norm(xyz - (xyz @ axis) * axis))
    if off > CENTRE_RTOL * r:
        return f"cylinder r {r:g} m: its centre is {off:.3g} m off the joint axis"
    return _Tyre(r, b, (xyz @ axis) * axis, "cylinder", delta)


def _tyre_of_mesh(col, axis: np.ndarray, where: str, src):
    """A `_Tyre` from a mesh's vertices about the joint axis, or the reason it is not one."""
    import trimesh

    from .urdf_input import origin_of, rpy_matrix

    mesh_el = col.find("geometry/mesh")
    fn = mesh_el.get("filename") or ""
    orig = next((k for k, v in src.meshes.items() if v == fn), fn)
    if not os.path.isfile(fn):
        return f"mesh '{orig}' does not resolve to a file (package path? [model] packages)"
    try:
        with _quiet():
            mesh = trimesh.load(fn, force="mesh")
        V = np.asarray(mesh.vertices, dtype=float)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many kinds for unreadable files
        return f"mesh '{orig}' cannot be read ({type(exc).__name__}: {' '.join(str(exc).split())[:80]})"
    if V.ndim != 2 or len(V) < 4 or not np.all(np.isfinite(V)):
        return f"mesh '{orig}' has no usable vertices"
    scale = _vec(mesh_el.get("scale"), (1.0, 1.0, 1.0))
    xyz, rpy = origin_of(col, f"{where}: collision")
    R = rpy_matrix(rpy)
    P = (V * scale) @ R.T + xyz                      # vertices in the joint frame, m
    s = P @ axis
    rho = P - np.outer(s, axis)
    rad = np.linalg.norm(rho, axis=1)
    r, b = float(rad.max()), float(s.max() - s.min())
    name = os.path.basename(orig)
    if not (r > 0 and b > 0):
        return f"mesh '{name}' is flat"
    delta = 0.0
    try:
        hull = trimesh.Trimesh(P, process=False).convex_hull
        ev, vecs = hull.principal_inertia_components, hull.principal_inertia_vectors  # rows
    except Exception:  # noqa: BLE001 - a degenerate hull: the roundness test below decides
        ev = None
    if ev is not None:
        k = int(np.argmax(np.abs(vecs @ axis)))
        others = np.delete(ev, k)
        pair = abs(others[0] - others[1]) <= DISTINCT_RTOL * others.max()
        if not pair:
            return f"mesh '{name}' is not a body of revolution about the joint axis"
        if abs(ev[k] - others.mean()) > DISTINCT_RTOL * ev[k]:  # else its axis cannot be told
            delta = _angle(vecs[k] / np.linalg.norm(vecs[k]), axis)
    if delta > ALIGN_TOL:
        return f"mesh '{name}': its axis of symmetry is {delta:.3g} rad off the joint axis (tolerance {ALIGN_TOL:g})"
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.arctan2(rho @ e2, rho @ e1)
    sector = np.minimum(((phi + np.pi) / (2 * np.pi) * ROUND_SECTORS).astype(int), ROUND_SECTORS - 1)
    peaks = np.array([rad[sector == i].max() for i in range(ROUND_SECTORS) if np.any(sector == i)])
    if len(peaks) < 3 or peaks.min() < (1.0 - ROUND_RTOL) * r:  # eccentric or not round
        return f"mesh '{name}' is not round about the joint axis (radii {peaks.min():.3g} .. {r:.3g} m)"
    mid = 0.5 * (s.max() + s.min())
    return _Tyre(r, b, mid * axis, f"mesh {name}", delta)


class _quiet:
    """trimesh and its loaders may print; a wheel search should not."""

    def __enter__(self):
        from .urdf_input import captured_stderr

        self._cm = captured_stderr()
        self._cm.__enter__()

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


def _tyre(link_el, axis: np.ndarray, where: str, src) -> tuple[_Tyre | None, list[str]]:
    """The largest tyre among the link's collisions, and why the others are not tyres."""
    best, why = None, []
    for col in link_el.findall("collision"):
        g = col.find("geometry")
        shape = g[0].tag if g is not None and len(g) else "nothing"
        if shape == "cylinder":
            t = _tyre_of_cylinder(col, axis, where)
        elif shape == "mesh":
            t = _tyre_of_mesh(col, axis, where, src)
        else:
            t = f"a {shape} is not a tyre"
        if isinstance(t, str):
            why.append(t)
        elif best is None or t.radius > best.radius:
            best = t
    if not link_el.findall("collision"):
        why.append("no <collision>")
    return best, why


def _wheel_spec(wheel_links) -> dict[str, tuple[float | None, float | None]] | None:
    """``[model] wheels`` as {link: (radius, width)}: names, or tables with link, radius, width."""
    if wheel_links is None:
        return None
    out = {}
    for w in wheel_links:
        if isinstance(w, str):
            out[w] = (None, None)
        else:
            out[str(w["link"])] = (w.get("radius"), w.get("width"))
    return out


def _discover_wheels(src, index, spec, radius, width, warnings):
    """(link, joint, tyre) of every wheel (module docstring); rejections and near misses into
    ``warnings``."""
    f = src.path
    links = src.links()
    found = []
    for j in src.joints():
        jname, kind, child = j.get("name"), j.get("type"), j.find("child").get("link")
        if spec is not None:
            if child not in spec:
                continue
            if kind not in ("continuous", "revolute"):
                raise ModelError(f"{f}: wheels: link '{child}' is on the {kind} joint '{jname}': a "
                                 "wheel turns on a continuous or revolute joint")
        elif kind != "continuous":
            continue
        from .urdf_input import axis_of

        axis = axis_of(j, f"{f}: model.urdf: joint '{jname}'")
        tyre, why = _tyre(links[child], axis, f"{f}: model.urdf: link '{child}'", src)
        r_given, b_given = (spec or {}).get(child, (None, None))
        r_given = r_given if r_given is not None else radius
        b_given = b_given if b_given is not None else width
        if tyre is None:
            if spec is None:
                warnings.append(f"{f}: wheels: continuous joint '{jname}' (link '{child}') is not a "
                                f"wheel: {'; '.join(why)}")
                continue
            if r_given is None or b_given is None:
                raise ModelError(f"{f}: wheels: link '{child}' has no tyre ({'; '.join(why)}): give "
                                 "its radius and width ([model] wheels = [{link = ..., radius = ..., "
                                 "width = ...}] or wheel_radius, wheel_width)")
            tyre = _Tyre(r_given, b_given, np.zeros(3), "given", 0.0)
        else:
            if tyre.misalign > ALIGN_EXACT:
                warnings.append(f"{f}: wheels: '{child}': tyre ({tyre.source}) axis {tyre.misalign:.3g} "
                                f"rad off the joint axis: taken as aligned (tolerance {ALIGN_TOL:g} rad)")
            bigger = [w for w in why if w != "no <collision>"]
            if bigger:
                warnings.append(f"{f}: wheels: '{child}': collision(s) not taken as its tyre: "
                                f"{'; '.join(bigger)}")
            tyre = _Tyre(r_given if r_given is not None else tyre.radius,
                         b_given if b_given is not None else tyre.width, tyre.J_p_O,
                         tyre.source if (r_given is None and b_given is None) else "given", tyre.misalign)
        if jname not in index:
            raise ModelError(f"{f}: wheels: joint '{jname}' is not a moving joint in Pinocchio")
        found.append((child, jname, tyre, axis))
    return found


FORWARD = {"+x": (1.0, 0.0, 0.0), "x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
           "+y": (0.0, 1.0, 0.0), "y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0)}


def _forward(axles: np.ndarray, forward: str | None, f: str, warnings: list[str]):
    """The forward direction in the base frame and how it was found (module docstring)."""
    ez = np.array([0.0, 0.0, 1.0])
    if forward is not None:
        if forward not in FORWARD:
            raise ModelError(f"{f}: model.forward: must be one of {', '.join(FORWARD)}, got {forward!r}")
        fw = np.array(FORWARD[forward])
        how = f"[model] forward = {forward!r}"
    else:
        h = axles - np.outer(axles @ ez, ez)
        h = h[np.linalg.norm(h, axis=1) > 1e-9]
        if not len(h):
            return np.array([1.0, 0.0, 0.0]), "+x (REP 103; no horizontal axle)"
        lat = np.linalg.eigh(h.T @ h)[1][:, -1]
        fw = np.cross(lat, ez)
        fw /= np.linalg.norm(fw)
        if abs(fw[0]) > 1e-6:
            fw = fw if fw[0] > 0 else -fw
            how = "from the axles, towards +x (REP 103)"
        else:
            fw = fw if fw[1] > 0 else -fw
            how = "from the axles (along the base x axis), taken towards +y"
            warnings.append(f"{f}: model.forward: the wheel axles lie along the base x axis: forward "
                            "taken as +y (set [model] forward, e.g. \"-y\")")
        fw[np.abs(fw) < 1e-12] = 0.0
    return fw, how


def _sides_and_signs(model: "RoverModel", forward: str | None, warnings: list[str]) -> None:
    """Forward direction, wheel sides and command signs (module docstring), at the neutral q."""
    if not model.wheels:
        return
    q = model.neutral()
    W_p_O, axles = model.wheel_centres(q)
    base = np.zeros(3)
    if model.floating:
        base = q[:3]
    fw, how = _forward(axles, forward, model.urdf, warnings)
    ez = np.array([0.0, 0.0, 1.0])
    left = np.cross(ez, fw)
    wheels = []
    for w, p, a in zip(model.wheels, W_p_O, axles):
        roll = float(np.cross(a, ez) @ fw)
        if abs(roll) < 0.5:
            warnings.append(f"{model.urdf}: wheels: '{w.name}': its axle is {math.degrees(math.acos(min(1.0, abs(roll)))):.0f}° "
                            "from perpendicular to forward: it does not roll forward")
        y = float((p - base) @ left)
        side = "left" if y > 1e-9 else "right" if y < -1e-9 else "centre"
        wheels.append(dataclasses.replace(w, side=side, sign=1.0 if roll >= 0.0 else -1.0))
    model.wheels = tuple(wheels)
    model.forward, model.forward_how = fw, how


def _root_link(root) -> str | None:
    children = {j.find("child").get("link") for j in root.findall("joint")}
    roots = [ln.get("name") for ln in root.findall("link") if ln.get("name") not in children]
    return roots[0] if roots else None


def _limits(src, index) -> dict[str, tuple[float, float]]:
    out = {}
    for j in src.joints():
        lim = j.find("limit")
        if j.get("type") in ("revolute", "prismatic") and lim is not None and j.get("name") in index:
            out[j.get("name")] = (float(lim.get("lower", "0")), float(lim.get("upper", "0")))
    return out


def load_rover(path: str | os.PathLike, floating: bool | None = None,
               wheel_links: Sequence[str | Mapping[str, Any]] | None = None, *,
               wheel_radius: float | None = None, wheel_width: float | None = None,
               xacro_args: Mapping[str, str] | None = None,
               packages: Mapping[str, str] | None = None,
               forward: str | None = None) -> RoverModel:
    """Load a rover from a URDF or xacro file (module docstring).  ``floating=None`` chooses a
    free-flyer root unless the URDF root is a link named ``world`` or ``frame`` (a fixed rig such
    as the single-wheel test bed).  ``wheel_links``: names, or tables ``{link, radius, width}``;
    ``wheel_radius`` / ``wheel_width`` [m] apply to every wheel not given its own."""
    from .urdf_input import UrdfInputError, build_pinocchio, check_mass_matrix, read_urdf

    path = os.fspath(path)
    try:
        src = read_urdf(path, xacro_args, packages)
        if floating is None:
            floating = _root_link(src.root) not in ("world", "frame")
        pm = build_pinocchio(src, floating)
        check_mass_matrix(pm, src.path)
    except UrdfInputError as exc:
        raise ModelError(str(exc)) from None
    path = src.path if os.path.isabs(path) else path
    index = {pm.names[j]: (pm.joints[j].idx_q, pm.joints[j].idx_v) for j in range(1, pm.njoints)}
    warnings = list(src.warnings)
    try:
        raw = _discover_wheels(src, index, _wheel_spec(wheel_links), wheel_radius, wheel_width, warnings)
    except (ModelError, UrdfInputError) as exc:
        raise ModelError(str(exc)) from None
    if not raw:
        raise ModelError(f"{path}: wheels: no wheel found (a wheel is a continuous joint whose "
                         "child link has a collision cylinder or mesh round about the joint axis"
                         + (f"; {warnings[-1].split(': wheels: ', 1)[-1]}" if warnings else "") + ")")
    wheels = []
    for link, jname, tyre, axis in raw:
        jid = pm.getJointId(jname)
        if pm.inertias[jid].mass <= 0.0:
            raise ModelError(f"{path}: model.urdf: link '{link}': a wheel needs an <inertial> "
                             "(mass and inertia about its axle)")
        wheels.append(Wheel(link, jname, jid, index[jname][0], index[jname][1], tyre.radius,
                            tyre.width, np.asarray(tyre.J_p_O, float), np.asarray(axis, float),
                            tyre.source))
    mimics = []
    for j in src.joints():
        mm = j.find("mimic")
        if mm is None:
            continue
        m = Mimic(j.get("name"), mm.get("joint"), float(mm.get("multiplier", "1")),
                  float(mm.get("offset", "0")))
        for nm in (m.joint, m.mimicked):
            if nm not in index:
                raise ModelError(f"{path}: mimic: joint '{nm}' is not a moving joint")
        mimics.append(m)
    model = RoverModel(path, pm, floating, tuple(wheels), tuple(mimics), index,
                       limits=_limits(src, index), source=src)
    _sides_and_signs(model, forward, warnings)
    model.warnings = tuple(warnings)
    return model


def total_energy(model: RoverModel, data: RoverData, q: np.ndarray, v: np.ndarray) -> float:
    """Kinetic plus gravitational potential energy, J (Pinocchio's own energy routines)."""
    pm, pd = model.pin_model, data.pin_data
    T = pin.computeKineticEnergy(pm, pd, q, v)
    V = pin.computePotentialEnergy(pm, pd, q)
    return float(T + V)
