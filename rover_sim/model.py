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
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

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
def _vec(text: str | None, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.array(default, dtype=float)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    return pin.rpy.rpyToMatrix(*rpy)


def _parse_wheels_and_mimics(path: str, wheel_links: list[str] | None):
    """Read continuous joints with cylinder collisions, and mimic pairs, from the URDF XML.

    The raw XML is read (not a scene graph) because we only need joint axes, collision
    cylinders and mimic tags, and it keeps error messages tied to the file.
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not a valid URDF (XML: {exc})") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: not a URDF (root element is <{root.tag}>, expected <robot>)")
    links = {ln.get("name"): ln for ln in root.findall("link")}
    wheels, mimics = [], []
    for j in root.findall("joint"):
        mimic = j.find("mimic")
        if mimic is not None:
            mimics.append(Mimic(j.get("name"), mimic.get("joint"),
                                float(mimic.get("multiplier", "1")), float(mimic.get("offset", "0"))))
        child = j.find("child").get("link")
        if wheel_links is not None:
            if child not in wheel_links:
                continue
        elif j.get("type") != "continuous":
            continue
        axis_el = j.find("axis")
        axis = _vec(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0))
        axis = axis / np.linalg.norm(axis)
        cyl = None
        for col in links[child].findall("collision"):
            c = col.find("geometry/cylinder")
            if c is None:
                continue
            org = col.find("origin")
            xyz = _vec(org.get("xyz") if org is not None else None)
            R = _rpy_matrix(_vec(org.get("rpy") if org is not None else None))
            if abs(abs(float(R[:, 2] @ axis)) - 1.0) > 1e-6:
                continue  # a cylinder not aligned with the spin axis is not a tyre
            cyl = (float(c.get("radius")), float(c.get("length")), xyz)
            break
        if cyl is None:
            if wheel_links is not None:
                raise ModelError(f"{path}: wheels: link '{child}' has no collision cylinder "
                                 "aligned with its joint axis")
            continue
        wheels.append((child, j.get("name"), cyl[0], cyl[1], cyl[2], axis))
    return wheels, mimics


def load_rover(path: str | os.PathLike, floating: bool | None = None,
               wheel_links: list[str] | None = None) -> RoverModel:
    """Load a rover URDF.  ``floating=None`` chooses a free-flyer root unless the URDF root is
    a link named ``world`` or ``frame`` (a fixed rig such as the single-wheel test bed)."""
    path = os.fspath(path)
    from .fileio import InputError, max_bytes, read_text

    try:  # only a regular file of bounded size and UTF-8 text reaches the parsers
        read_text(path, "model.urdf", max_bytes("urdf"))
    except InputError as exc:
        problem = "file not found" if exc.problem == "not found" else exc.problem
        raise ModelError(f"{path}: model.urdf: {problem}") from None
    raw_wheels, mimics = _parse_wheels_and_mimics(path, wheel_links)
    if floating is None:
        root = ET.parse(path).getroot()
        children = {j.find("child").get("link") for j in root.findall("joint")}
        roots = [ln.get("name") for ln in root.findall("link") if ln.get("name") not in children]
        floating = not (roots and roots[0] in ("world", "frame"))
    from .fileio import captured_stderr_fd

    failure = None
    with captured_stderr_fd() as noise:  # urdfdom's own error lines, folded into one below
        try:
            pm = (pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer()) if floating
                  else pin.buildModelFromUrdf(path))
        except Exception as exc:  # Pinocchio raises bare RuntimeError / ValueError
            failure = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    parser_errors = [ln.split(":", 1)[1].strip() for ln in noise if ln.lstrip().startswith("Error")]
    if failure is not None or parser_errors:
        raise ModelError(f"{path}: Pinocchio cannot build the model: "
                         f"{'; '.join(([failure] if failure else []) + parser_errors[:3])}")
    if not raw_wheels:
        raise ModelError(f"{path}: wheels: no wheel found (a wheel is a continuous joint whose "
                         "child link has a collision cylinder aligned with the joint axis)")
    index = {}
    for jid in range(1, pm.njoints):
        index[pm.names[jid]] = (pm.joints[jid].idx_q, pm.joints[jid].idx_v)
    wheels = []
    for link, jname, radius, width, xyz, axis in raw_wheels:
        if jname not in index:
            raise ModelError(f"{path}: wheels: joint '{jname}' is not a moving joint in Pinocchio")
        jid = pm.getJointId(jname)
        wheels.append(Wheel(link, jname, jid, index[jname][0], index[jname][1], radius, width,
                            np.asarray(xyz, float), np.asarray(axis, float)))
    for mm in mimics:
        for nm in (mm.joint, mm.mimicked):
            if nm not in index:
                raise ModelError(f"{path}: mimic: joint '{nm}' is not a moving joint")
    return RoverModel(path, pm, floating, tuple(wheels), tuple(mimics), index)


def total_energy(model: RoverModel, data: RoverData, q: np.ndarray, v: np.ndarray) -> float:
    """Kinetic plus gravitational potential energy, J (Pinocchio's own energy routines)."""
    pm, pd = model.pin_model, data.pin_data
    T = pin.computeKineticEnergy(pm, pd, q, v)
    V = pin.computePotentialEnergy(pm, pd, q)
    return float(T + V)
