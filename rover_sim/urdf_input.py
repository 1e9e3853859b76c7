"""Robot descriptions as ROS users have them: ``.xacro`` expansion, ``package://`` and ``file://``
paths, physics validation of the URDF, and Pinocchio built from the checked XML.

The input layer reads a file once into a :class:`UrdfSource` (the expanded XML text, its
ElementTree, the resolved mesh paths, the warnings) so that everything downstream (Pinocchio,
wheel discovery, playback) sees the same document, and every error is one line naming the file
and the link or joint.

Physics validation (a URDF is a rigid-body description: what can it mean?).  For every link with
an ``<inertial>``, mass ``m`` and inertia tensor ``I`` about the centre of mass must satisfy

    m > 0,   finite;       I = Iᵀ positive definite (eigenvalues I₁, I₂, I₃ > 0);
    I₁ + I₂ ≥ I₃ (and permutations)                                     (triangle inequality)

The triangle inequality holds for every real body because ``I₁ + I₂ − I₃ = 2 ∫ ρ x₃² dV ≥ 0``
in principal axes (Traversaro, Del Prete, Muradore, Natale & Nori, "Inertial parameter
identification including friction and motor dynamics", Humanoids 2013; also Wensing, Kim &
Slotine, "Linear matrix inequalities for physically consistent inertial parameter
identification", IEEE RA-L 2018, eq. 6).  It is checked to a relative tolerance
``TRIANGLE_RTOL`` of ``tr I`` because URDFs print inertias to a few digits and a thin disc meets
it with equality.  An all-zero inertia with ``m > 0`` is a point mass: allowed, with a warning.
Joint axes must be finite and non-zero, origins and limits finite, ``lower ≤ upper``.  A link
without ``<inertial>`` is a massless frame, allowed, except a wheel (:mod:`rover_sim.model`).

Package paths: ``package://NAME/rest`` resolves through the explicit ``packages`` mapping first,
then through the ancestors of the URDF's directory: an ancestor named NAME, or a child NAME of an
ancestor, or a child of an ancestor whose ``package.xml`` says ``<name>NAME</name>`` (the ROS
layout ``ws/src/NAME/urdf/robot.urdf`` finds itself).  xacro's ``$(find NAME)`` uses the same
lookup.  ``file://`` is an absolute path (``file:///abs``) or relative to the URDF's directory.

Messages from the C++ parser (urdfdom prints to file descriptor 2) and from xacro are captured
and folded into the one error line; a successful parse discards them.
"""
from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Iterator, Mapping
from urllib.parse import unquote, urlsplit

import numpy as np

NOISE_BYTES = 65536   # of the C++ parser's stderr kept for the one error line
TRIANGLE_RTOL = 1e-4           # of tr I: slack for inertias printed to a few digits
ANCESTOR_LEVELS = 8            # how far up package:// looks


class UrdfInputError(ValueError):
    """A robot description that cannot be read; one line ``<file>: <field>: <problem>``."""


@dataclass
class UrdfSource:
    """A robot description read, expanded and checked (``root`` is the ``<robot>`` element)."""

    path: str                                   # the file as named (absolute)
    xml: str                                    # the URDF text Pinocchio builds from
    root: ET.Element
    warnings: list[str] = field(default_factory=list)
    meshes: dict[str, str] = field(default_factory=dict)   # filename in the file -> absolute path
    unresolved: list[str] = field(default_factory=list)    # mesh filenames that did not resolve
    packages: dict[str, str] = field(default_factory=dict)

    def links(self) -> dict[str, ET.Element]:
        return {ln.get("name"): ln for ln in self.root.findall("link")}

    def joints(self) -> list[ET.Element]:
        return self.root.findall("joint")

    def mesh_path(self, filename: str) -> str | None:
        """The absolute path of a mesh named in the file, or None when it does not resolve."""
        return self.meshes.get(filename)


# ------------------------------------------------------------------------------- capture
@contextlib.contextmanager
def captured_stderr() -> Iterator[io.StringIO]:
    """Capture both Python's ``sys.stderr`` and file descriptor 2 (C++ libraries write there);
    the text is in the yielded buffer after the block."""
    buf = io.StringIO()
    sys.stderr.flush()
    try:
        fd2 = os.dup(2)
    except OSError:  # no fd 2 (a daemon): nothing to capture at the C level
        with contextlib.redirect_stderr(buf):
            yield buf
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            with contextlib.redirect_stderr(buf):
                yield buf
        finally:
            sys.stderr.flush()
            os.dup2(fd2, 2)
            os.close(fd2)
            tmp.seek(0)
            buf.write(tmp.read(NOISE_BYTES).decode("utf-8", "replace"))


def noise_line(text: str) -> str:
    """The C++ parser's messages in one line: its ``Error:`` lines without the source locations."""
    keep = []
    for ln in text.splitlines():
        ln = ln.strip()
        if not ln or re.match(r"at line \d+ in ", ln):
            continue
        keep.append(re.sub(r"^(Error|Warning):\s*", "", ln))
    return "; ".join(dict.fromkeys(keep))  # once each, in order


# ------------------------------------------------------------------------------- packages
def _package_name_of(d: str) -> str | None:
    f = os.path.join(d, "package.xml")
    if not os.path.isfile(f):
        return None
    try:
        name = ET.parse(f).getroot().findtext("name")
    except (ET.ParseError, OSError):
        return None
    return name.strip() if name else None


def find_package(name: str, start_dir: str, packages: Mapping[str, str] | None = None) -> str | None:
    """The directory of ROS package ``name`` (module docstring for the order of the search)."""
    if packages and name in packages:
        return os.path.abspath(packages[name])
    d = os.path.abspath(start_dir)
    for _ in range(ANCESTOR_LEVELS):
        if os.path.basename(d) == name:
            return d
        cand = os.path.join(d, name)
        if os.path.isdir(cand):
            return cand
        try:
            children = sorted(os.scandir(d), key=lambda e: e.name)
        except OSError:
            children = []
        for e in children:
            if e.is_dir() and _package_name_of(e.path) == name:
                return e.path
        parent = os.path.dirname(d)
        if parent == d:
            break
        d = parent
    return None


def resolve_uri(uri: str, base_dir: str, packages: Mapping[str, str] | None = None) -> str | None:
    """``package://``, ``file://`` or a plain path (relative to ``base_dir``) to an absolute path;
    None for a package that is not found."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        name, _, sub = rest.partition("/")
        root = find_package(name, base_dir, packages)
        return None if root is None else os.path.normpath(os.path.join(root, sub))
    if uri.startswith("file://"):
        p = uri[len("file://"):]
        return os.path.normpath(p if os.path.isabs(p) else os.path.join(base_dir, p))
    return os.path.normpath(uri if os.path.isabs(uri) else os.path.join(base_dir, uri))



def resolve_file(uri: str, base_dir: str, packages: Mapping[str, str] | None = None) -> str | None:
    """The file a URDF mesh ``filename`` names, or None if it names no existing file.

    - ``package://PKG/REL``: ``packages[PKG]/REL`` if the mapping names PKG; otherwise, for each
      ancestor directory D of ``base_dir`` (itself first): D itself if D is named PKG or
      its ``package.xml`` says ``<name>PKG</name>``, then ``D/PKG``, then a child of D whose
      ``package.xml`` names PKG; the first of these that holds REL wins.
    - ``file:///ABS`` (percent-decoded): that path; ``file://REL``: REL from ``base_dir``.
    - a plain path: absolute as is, relative from ``base_dir``.
    - any other scheme (``http://``, ...): None.
    """
    base = os.path.abspath(os.fspath(base_dir))
    uri = str(uri).strip()
    parts = urlsplit(uri)
    scheme = parts.scheme.lower() if len(parts.scheme) > 1 else ""   # "C:" is a drive
    if scheme == "package":
        pkg, rel = parts.netloc, unquote(parts.path).lstrip("/")
        if not pkg or not rel:
            return None
        cands = []
        if packages and pkg in packages:
            cands.append(os.path.join(os.fspath(packages[pkg]), rel))
        d = base
        while True:
            if os.path.basename(d) == pkg or _package_name_of(d) == pkg:
                cands.append(os.path.join(d, rel))
            cands.append(os.path.join(d, pkg, rel))
            with contextlib.suppress(OSError):
                for child in sorted(os.scandir(d), key=lambda e: e.name):
                    if child.is_dir() and _package_name_of(child.path) == pkg:
                        cands.append(os.path.join(child.path, rel))
            parent = os.path.dirname(d)
            if parent == d:
                break
            d = parent
    elif scheme == "file":
        path = unquote(parts.netloc + parts.path)
        cands = [path if os.path.isabs(path) else os.path.join(base, path)]
    elif scheme:
        return None
    else:
        cands = [uri if os.path.isabs(uri) else os.path.join(base, uri)]
    return next((os.path.normpath(c) for c in cands if os.path.isfile(c)), None)

# ---------------------------------------------------------------------------------- read
def _read_text(path: str, what: str) -> str:
    """The file's text through the project's one bounded reader (a regular file, size-capped,
    UTF-8), its refusal as a UrdfInputError."""
    from .fileio import InputError, max_bytes, read_text

    try:
        return read_text(path, what, max_bytes("urdf"))
    except InputError as exc:
        problem = "file not found" if exc.problem == "not found" else exc.problem
        raise UrdfInputError(f"{path}: {what}: {problem}") from None


def is_xacro(path: str, text: str) -> bool:
    return path.endswith(".xacro") or "xmlns:xacro" in text[:4096]


def expand_xacro(path: str, args: Mapping[str, str] | None = None,
                 packages: Mapping[str, str] | None = None) -> str:
    """The URDF text of a xacro file (``$(arg NAME)`` from ``args``, ``$(find NAME)`` through
    :func:`find_package`).  Uses the ``xacro`` package from PyPI, which needs no ROS install
    except for ``$(find)``: its lookup through ament is replaced by ours while it runs."""
    try:
        import xacro
        import xacro.substitution_args as subst
    except ImportError:
        raise UrdfInputError(f"{path}: model.urdf: a .xacro file needs the 'xacro' package "
                             "(pip install xacro)") from None
    base = os.path.dirname(os.path.abspath(path))

    missing: list[UrdfInputError] = []

    def _find(pkg: str) -> str:
        d = find_package(pkg, base, packages)
        if d is None:
            missing.append(UrdfInputError(
                f"{path}: model.packages: package '{pkg}' ($(find {pkg})) not found (give its "
                f"directory in [model] packages = {{ {pkg} = \"dir\" }})"))
            raise missing[-1]
        return d

    saved = subst._eval_find
    subst._eval_find = _find  # xacro's own lookup needs ament_index (a ROS install)
    noise = io.StringIO()
    try:
        with captured_stderr() as noise:
            doc = xacro.process_file(path, mappings={str(k): str(v) for k, v in (args or {}).items()})
            text = doc.toxml()
    except Exception as exc:  # xacro raises XacroException, NameError, ... with its own text
        if missing:  # xacro wraps what our $(find) raised
            raise missing[0] from None
        msg = " ".join(str(exc).split()) or type(exc).__name__
        extra = noise_line(noise.getvalue())
        raise UrdfInputError(f"{path}: model.urdf: xacro: {msg}"
                             + (f" ({extra})" if extra and extra not in msg else "")) from None
    finally:
        subst._eval_find = saved
    return text


def read_urdf(path: str | os.PathLike, xacro_args: Mapping[str, str] | None = None,
              packages: Mapping[str, str] | None = None) -> UrdfSource:
    """Read a ``.urdf`` or ``.xacro`` file, resolve its mesh paths and validate its physics."""
    path = os.path.abspath(os.fspath(path))
    text = _read_text(path, "model.urdf")
    if is_xacro(path, text):
        text = expand_xacro(path, xacro_args, packages)
    elif xacro_args:
        raise UrdfInputError(f"{path}: model.xacro_args: given but the file is not xacro")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfInputError(f"{path}: model.urdf: not a valid URDF (XML: {exc})") from None
    if root.tag != "robot":
        raise UrdfInputError(f"{path}: model.urdf: not a URDF (root element is <{root.tag}>, "
                             "expected <robot>)")
    src = UrdfSource(path, text, root, packages=dict(packages or {}))
    _resolve_meshes(src)
    validate_structure(src)
    validate_physics(src)
    _mimics_on_fixed_joints(src)
    src.xml = ET.tostring(root, encoding="unicode")
    return src


def _resolve_meshes(src: UrdfSource) -> None:
    """Absolute paths for every ``<mesh filename>`` (rewritten in the XML; unresolved ones kept)."""
    base = os.path.dirname(src.path)
    for mesh in src.root.iter("mesh"):
        fn = mesh.get("filename")
        if not fn:
            continue
        p = resolve_file(fn, base, src.packages)
        if p is not None:
            src.meshes[fn] = p
            mesh.set("filename", p)
        elif fn not in src.unresolved:
            src.unresolved.append(fn)


# ----------------------------------------------------------------------------- validation
def _floats(text: str | None, n: int, where: str, default=None) -> np.ndarray:
    if text is None:
        if default is None:
            raise UrdfInputError(f"{where}: missing")
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        vals = np.array([float(x) for x in parts])
    except ValueError:
        raise UrdfInputError(f"{where}: not numbers: {text!r}") from None
    if len(vals) != n:
        raise UrdfInputError(f"{where}: expected {n} numbers, got {text!r}")
    if not np.all(np.isfinite(vals)):
        raise UrdfInputError(f"{where}: must be finite, got {text!r}")
    return vals


def origin_of(el: ET.Element | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(xyz, rpy)`` of an element's ``<origin>`` (zeros when absent), checked finite."""
    org = el.find("origin") if el is not None else None
    if org is None:
        return np.zeros(3), np.zeros(3)
    return (_floats(org.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0)),
            _floats(org.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0)))


def axis_of(joint: ET.Element, where: str) -> np.ndarray:
    """The unit axis of a joint (URDF default (1, 0, 0)); a zero axis is an error."""
    el = joint.find("axis")
    a = _floats(el.get("xyz") if el is not None else None, 3, f"{where} axis xyz", (1.0, 0.0, 0.0))
    n = float(np.linalg.norm(a))
    if not n > 1e-12:
        raise UrdfInputError(f"{where}: axis xyz is zero: a joint needs a direction")
    return a / n


def validate_structure(src: UrdfSource) -> None:
    """Every joint has a name, a type, a parent and a child that are links of the file."""
    links = src.links()
    f = src.path
    if None in links:
        raise UrdfInputError(f"{f}: model.urdf: a <link> without a name")
    for j in src.joints():
        name = j.get("name")
        if not name:
            raise UrdfInputError(f"{f}: model.urdf: a <joint> without a name")
        if j.get("type") not in ("fixed", "continuous", "revolute", "prismatic", "floating", "planar"):
            raise UrdfInputError(f"{f}: model.urdf: joint '{name}': unknown type {j.get('type')!r}")
        for tag in ("parent", "child"):
            el = j.find(tag)
            link = el.get("link") if el is not None else None
            if not link:
                raise UrdfInputError(f"{f}: model.urdf: joint '{name}': no <{tag} link=...>")
            if link not in links:
                raise UrdfInputError(f"{f}: model.urdf: joint '{name}': {tag} link '{link}' is "
                                     "not a link of the file")


def validate_physics(src: UrdfSource) -> None:
    """Masses, inertias, axes, origins and limits (module docstring); first problem raises."""
    f = src.path
    for name, ln in src.links().items():
        inertial = ln.find("inertial")
        if inertial is None:
            continue
        where = f"{f}: model.urdf: link '{name}'"
        origin_of(inertial, f"{where}: inertial")
        mass_el = inertial.find("mass")
        if mass_el is None or mass_el.get("value") is None:
            raise UrdfInputError(f"{where}: <inertial> without <mass value=...>")
        m = float(_floats(mass_el.get("value"), 1, f"{where}: mass value")[0])
        if not m > 0.0:
            raise UrdfInputError(f"{where}: mass must be > 0, got {m:g} kg (omit <inertial> for a "
                                 "massless frame)")
        I = inertia_of(inertial, where)
        check_inertia(I, where, src.warnings)
    for j in src.joints():
        name, kind = j.get("name"), j.get("type")
        where = f"{f}: model.urdf: joint '{name}'"
        origin_of(j, where)
        if kind in ("continuous", "revolute", "prismatic", "planar"):
            axis_of(j, where)
        lim = j.find("limit")
        if kind in ("revolute", "prismatic") and lim is None:
            raise UrdfInputError(f"{where}: a {kind} joint needs <limit lower upper effort velocity>")
        if lim is not None:
            vals = {}
            for k in ("lower", "upper", "effort", "velocity"):
                if lim.get(k) is not None:
                    vals[k] = float(_floats(lim.get(k), 1, f"{where}: limit {k}")[0])
            if kind in ("revolute", "prismatic") and vals.get("lower", 0.0) > vals.get("upper", 0.0):
                raise UrdfInputError(f"{where}: limit lower {vals.get('lower', 0.0):g} > upper "
                                     f"{vals.get('upper', 0.0):g}")


def inertia_of(inertial: ET.Element, where: str) -> np.ndarray:
    el = inertial.find("inertia")
    if el is None:
        raise UrdfInputError(f"{where}: <inertial> without <inertia>")
    v = {}
    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        v[k] = float(_floats(el.get(k, "0"), 1, f"{where}: inertia {k}")[0])
    return np.array([[v["ixx"], v["ixy"], v["ixz"]],
                     [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])


def check_inertia(I: np.ndarray, where: str, warnings: list[str] | None = None) -> None:
    """Positive definite and the triangle inequality (module docstring); all-zero: a warning."""
    if not np.any(I):
        if warnings is not None:
            warnings.append(f"{where}: inertia is zero: taken as a point mass")
        return
    ev = np.linalg.eigvalsh(I)
    if not ev[0] > 0.0:
        raise UrdfInputError(f"{where}: inertia is not positive definite (principal moments "
                             f"{ev[0]:.4g}, {ev[1]:.4g}, {ev[2]:.4g} kg·m²)")
    slack = ev[0] + ev[1] - ev[2]
    if slack < -TRIANGLE_RTOL * float(ev.sum()):
        raise UrdfInputError(f"{where}: inertia violates the triangle inequality (principal "
                             f"moments {ev[0]:.4g} + {ev[1]:.4g} < {ev[2]:.4g} kg·m²: no rigid "
                             "body has it)")


def _mimics_on_fixed_joints(src: UrdfSource) -> None:
    """A ``<mimic>`` on a fixed joint means nothing: dropped with a warning.  A mimic of a joint
    that does not exist is an error."""
    joints = {j.get("name"): j for j in src.joints()}
    for j in src.joints():
        mm = j.find("mimic")
        if mm is None:
            continue
        name, other = j.get("name"), mm.get("joint")
        where = f"{src.path}: model.urdf: joint '{name}'"
        if other not in joints:
            raise UrdfInputError(f"{where}: mimic joint '{other}' is not a joint of the file")
        for k in ("multiplier", "offset"):
            if mm.get(k) is not None:
                _floats(mm.get(k), 1, f"{where}: mimic {k}")
        fixed = [n for n in (name, other) if joints[n].get("type") == "fixed"]
        if fixed:
            j.remove(mm)
            src.warnings.append(f"{where}: <mimic joint=\"{other}\"> ignored: "
                                f"{' and '.join(repr(n) for n in fixed)} "
                                f"{'is a fixed joint' if len(fixed) == 1 else 'are fixed joints'}")


# ------------------------------------------------------------------------------ Pinocchio
def build_pinocchio(src: UrdfSource, floating: bool):
    """Pinocchio's model of the checked XML (free-flyer root if ``floating``), the C++ parser's
    stderr captured into the one error line."""
    import pinocchio as pin

    with captured_stderr() as noise:
        try:
            pm = (pin.buildModelFromXML(src.xml, pin.JointModelFreeFlyer()) if floating
                  else pin.buildModelFromXML(src.xml))
            exc = None
        except Exception as e:  # Pinocchio raises bare RuntimeError / ValueError
            pm, exc = None, e
    if exc is not None:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        extra = noise_line(noise.getvalue())
        raise UrdfInputError(f"{src.path}: model.urdf: Pinocchio cannot build the model: {first}"
                             + (f" ({extra})" if extra else ""))
    return pm


def check_mass_matrix(pm, path: str) -> None:
    """``M(q₀)`` positive definite at the neutral configuration; else name the joint whose
    subtree carries no mass or inertia for its motion."""
    import pinocchio as pin

    if pm.nv == 0:
        return
    d = pm.createData()
    M = pin.crba(pm, d, pin.neutral(pm))
    M = np.triu(M) + np.triu(M, 1).T
    try:
        np.linalg.cholesky(M)
        return
    except np.linalg.LinAlgError:
        pass
    scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
    for jid in range(1, pm.njoints):
        iv, nv = pm.joints[jid].idx_v, pm.joints[jid].nv
        block = M[iv:iv + nv, iv:iv + nv]
        if np.linalg.eigvalsh(block)[0] <= 1e-12 * scale:
            links = [f.name for f in pm.frames if f.parentJoint == jid and f.type == pin.FrameType.BODY]
            raise UrdfInputError(f"{path}: model.urdf: joint '{pm.names[jid]}' (link "
                                 f"{', '.join(repr(n) for n in links) or '?'}): moves no mass or "
                                 "inertia (no <inertial> on the links it carries, or a point mass "
                                 "turning about itself): the mass matrix is singular")
    raise UrdfInputError(f"{path}: model.urdf: the mass matrix is not positive definite at the "
                         "neutral configuration")


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll–pitch–yaw: ``R = Rz(y) Ry(p) Rx(r)``."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])
