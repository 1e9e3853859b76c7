"""Joint limits, joint damping and friction, and rigid contact of every non-wheel body (issue 16).

What the step adds to DESIGN §4 (all inside the one compiled step, :func:`extras_stage` and
:func:`extras_finish`, called by :func:`rover_sim.step._fused` and the generic path alike):

**Damping** (URDF ``<dynamics damping="d">``, N·m·s/rad or N·s/m): ``τ_d = −d q̇`` taken implicitly
like the speed servos, ``f ← f − d v_k``, ``D ← D + d`` so that ``M̃ = M + h D`` and the step applies
``−d v_{k+1}``; the free decay of a joint of inertia I is then ``v_{k+1} = v_k / (1 + h d / I)``,
which tends to ``exp(−d t / I)`` as h → 0 (tests/test_joint_limits.py).

**Joint rows with bounds** (a box MLCP on impulses μ = h λ, rows ``a`` = ±e_j):

- position limit (revolute with limits, prismatic), lower ``q ≥ q_lo`` with gap ``g = q − q_lo``:
  ``a = e_j``, ``μ ≥ 0``, ``w = a·v_{k+1} − b ≥ 0``, ``μ w = 0`` with ``b = −g/h`` when ``g ≥ 0``
  (the joint may reach the limit this step, not pass it: q_{k+1} = q_k + h v_{k+1} ≥ q_lo) and
  ``b = min(−α g/h, 1 rad/s or m/s)`` when over it (Baumgarte, the step's α, its speed capped
  by :data:`LIMIT_RECOVERY_MAX`); the upper limit with ``a = −e_j``;
- Coulomb joint friction ``<dynamics friction="F">`` (N·m or N): ``a = e_j``, ``b = 0``,
  ``|μ| ≤ h F`` (a bounded constraint force, never ``−F sign(q̇)``): the joint sticks while the
  torque that holds it is below F and otherwise slides with ``−F`` against its velocity.

**Body contact** (every collision primitive of a link that is not a wheel): points on the shape
(a sphere's lowest point ``c − r n``; a box's 8 corners, 12 edge midpoints and 6 face centres; a
cylinder's lowest rim point of each end disc and its 90°, 180°, 270° turns about the axis; a mesh
by its bounding box in its own frame) against the terrain surface, with depth
``d = (S − p)·n``, ``S = (x_a, y_a, H(x_a, y_a))`` the surface under the point's anchor ``a`` (the
sphere or disc centre, the box point itself), ``n`` the terrain normal there, and frame
``(t, l, n)``, ``t = unit(e_x − (e_x·n) n)``.  The terrain is **rigid** for bodies (the soil laws
are for wheels).  Each point in contact is solved with the ``coulomb`` law's own active set
(:func:`contact_laws.simple._coulomb_iterate`, not a second Coulomb solver): a stiff implicit
normal spring–damper ``F_n = max(0, k_n (d − h u_n⁺) − d_n u_n⁺)``, ``‖F_T‖ ≤ μ F_n`` with a stick
anchor (law state per point, kept here in ``SimData``), through the Delassus operator of the
body rows with the joint equality rows and the free box rows held:

    u_C = u_free + W μ_C,   W = S_CC − S_CE S_EE⁻¹ S_EC,
    u_free = −g_C + S_CK μ_K + S_CE S_EE⁻¹ (g_E − S_EK μ_K)

(S = Â M̃⁻¹ Âᵀ, g = b̂ − Â v − Â M̃⁻¹ r over all rows Â = [A_J; box; body], E the equality rows, K
the box rows at a bound).  An outer active set on the box rows (free ↔ at a bound, as Dantzig's
box LCP) wraps it.  The resulting generalized impulse ``p = Σ a_k μ_k`` enters the KKT solve as a
known force (``f ← f + p/h``), which with the same equality rows reproduces exactly the v_{k+1} this
stage computed; the reported actuator effort ``τ`` excludes ``p/h`` and the damping.

Limits (documented): the wheel law's own forces are computed before this stage (their G is in M̃,
so soft laws respond to first order); the ``coulomb`` and ``ideal_rolling`` wheel laws' own solves
do not see the body and limit rows of the same step (a splitting, corrected the next step).

These kernels are compiled into the fused steps of :mod:`rover_sim.step`; an edit here empties
the kernel cache at the next import (``contact_laws._jit._drop_stale_cache``), so the steps
recompile.  A model without body points takes the ``_box`` variants of the stage
(:data:`extras_stage_box`, :data:`extras_finish_box`), which compile none of the body kernels.

References: Stewart & Trinkle (1996), an implicit time-stepping scheme for rigid-body dynamics
with Coulomb friction (velocity-level unilateral constraints); Cottle, Pang & Stone (1992), the
box-constrained LCP; URDF ``<dynamics>`` and ``<limit>`` (ROS wiki, urdf/XML/joint).
"""
from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from contact_laws._jit import njit, specialise
from contact_laws._linalg import copy1, copy2, factor, fsolve
from contact_laws.simple import _coulomb_advance_kernel, _coulomb_iterate

from ._fk import N_FLOAT, N_INT, KinematicChain, UnsupportedJoint, fk_placements
from .urdf_input import resolve_file

JOINT_MODES = ("passive", "held", "free")
# A limit row joins the solve when the gap is below this plus twice the step's travel (rad or m):
# far from the limit it cannot bind, and leaving it out keeps the step what it was.
LIMIT_ZONE = 1e-2
# rad/s or m/s: the fastest a joint found past its limit is brought back (Baumgarte's α g/h would
# fling a joint that starts far past it, e.g. a rig placed for an implausible wheel radius)
LIMIT_RECOVERY_MAX = 1.0
BOX_TOL = 1e-13            # N·s, m/s: the box active set's tolerance on μ and w
BOX_ITER = 30
BODY_MAX_ITER, BODY_SLIP_TOL, BODY_DIR_TOL = 30, 1e-6, 1e-6

KIND_LOWER, KIND_UPPER, KIND_FRICTION = 0, 1, 2
PT_FIXED, PT_SPHERE, PT_DISC = 0, 1, 2


@dataclass(frozen=True)
class BodyContactParams:
    """[body_contact]: the rigid terrain's contact with every non-wheel collision shape."""

    mu: float = 0.6        # -, Coulomb friction
    k_n: float = 1.0e7     # N/m per contact point, normal stiffness (rest depth m g / (n k_n))
    d_n: float = 1.0e4     # N·s/m per point, normal damping
    k_t: float = 1.0e6     # N/m, stick anchor stiffness


@dataclass(frozen=True)
class Shape:
    """A collision primitive of a link, in the frame of the link's Pinocchio joint."""

    link: str
    joint_id: int
    kind: str                  # sphere | box | cylinder (a mesh arrives as its bounding box)
    R: np.ndarray              # (3, 3) shape frame in the joint frame
    p: np.ndarray              # (3,) shape origin in the joint frame, m
    size: tuple                # sphere (r,), box (half extents), cylinder (r, half length)
    source: str = ""           # "mesh <file>" when a bounding box stands for a mesh


# ------------------------------------------------------------------------------ URDF reading
def _vec(text, default=(0.0, 0.0, 0.0)):
    return np.array([float(x) for x in text.split()]) if text else np.array(default, float)


def _rpy(rpy):
    import pinocchio as pin
    return pin.rpy.rpyToMatrix(*rpy)


def read_shapes(path: str, pin_model, wheel_links, root: ET.Element | None = None
                ) -> tuple[Shape, ...]:
    """Every collision primitive of a link that is not a wheel and moves (not on the universe).
    ``root``: the ``<robot>`` the model was built from (a .xacro's expansion), else ``path`` is
    parsed."""
    root = ET.parse(path).getroot() if root is None else root
    out = []
    for link in root.findall("link"):
        name = link.get("name")
        if name in wheel_links or not pin_model.existFrame(name):
            continue
        fr = pin_model.frames[pin_model.getFrameId(name)]
        jid = fr.parentJoint
        if jid == 0:
            continue                          # fixed to the world: a rig's frame, not a body
        Rf, pf = fr.placement.rotation, fr.placement.translation
        for col in link.findall("collision"):
            org = col.find("origin")
            xyz = _vec(org.get("xyz") if org is not None else None)
            R0 = _rpy(_vec(org.get("rpy") if org is not None else None))
            R, p = Rf @ R0, Rf @ xyz + pf
            g = col.find("geometry")
            if g is None or len(g) == 0:
                continue
            el = g[0]
            if el.tag == "sphere":
                out.append(Shape(name, jid, "sphere", R, p, (float(el.get("radius")),)))
            elif el.tag == "box":
                out.append(Shape(name, jid, "box", R, p, tuple(0.5 * _vec(el.get("size")))))
            elif el.tag == "cylinder":
                out.append(Shape(name, jid, "cylinder", R, p,
                                 (float(el.get("radius")), 0.5 * float(el.get("length")))))
            elif el.tag == "mesh":
                shape = _mesh_box(el, name, jid, R, p, os.path.dirname(path))
                if shape is not None:
                    out.append(shape)
    return tuple(out)


def _mesh_box(el, name, jid, R, p, urdf_dir):
    fn = el.get("filename", "")
    mp = resolve_file(fn, urdf_dir)
    if mp is None:
        warnings.warn(f"body contact: link '{name}': mesh '{fn}' not found: no contact for it",
                      stacklevel=3)
        return None
    try:
        import trimesh
        mesh = trimesh.load(mp, force="mesh")
        lo, hi = np.asarray(mesh.bounds[0], float), np.asarray(mesh.bounds[1], float)
    except Exception as exc:  # a mesh trimesh cannot read
        warnings.warn(f"body contact: link '{name}': cannot read mesh '{fn}' ({exc})", stacklevel=3)
        return None
    s = _vec(el.get("scale"), (1.0, 1.0, 1.0))
    lo, hi = np.minimum(lo * s, hi * s), np.maximum(lo * s, hi * s)
    return Shape(name, jid, "box", R, p + R @ (0.5 * (lo + hi)), tuple(0.5 * (hi - lo)),
                 f"mesh {os.path.basename(mp)}")


def joint_properties(pin_model) -> dict[str, dict]:
    """Per 1-dof joint: kind, ``iq``, ``iv``, ``limits`` (lo, hi) or None, ``damping``, ``friction``
    (Pinocchio's URDF parser fills ``lower/upperPositionLimit``, ``damping``, ``friction``)."""
    out = {}
    pm = pin_model
    for j in range(1, pm.njoints):
        jm = pm.joints[j]
        if jm.nv != 1:
            continue
        short = jm.shortname()
        bounded = jm.nq == 1            # revolute (bounded) or prismatic; continuous has nq 2
        lo, hi = float(pm.lowerPositionLimit[jm.idx_q]), float(pm.upperPositionLimit[jm.idx_q])
        limits = (lo, hi) if (bounded and lo < hi and math.isfinite(lo) and math.isfinite(hi)
                              and hi - lo < 1e6) else None
        out[pm.names[j]] = dict(kind="prismatic" if "JointModelP" in short else
                                ("continuous" if jm.nq == 2 else "revolute"),
                                iq=jm.idx_q, iv=jm.idx_v, limits=limits,
                                damping=float(pm.damping[jm.idx_v]),
                                friction=float(pm.friction[jm.idx_v]))
    return out


# ---------------------------------------------------------------------------------- tables
_XI_HEAD, _XF_HEAD = 6, 12


class Extras:
    """The constant tables of :func:`extras_stage` for one simulator (layout in :func:`_xunpack`)."""

    def __init__(self, model, passive: dict[str, bool], params: BodyContactParams, terrain,
                 plane: bool, alpha: float, body_contact: bool = True):
        pm, nv = model.pin_model, model.nv
        props = joint_properties(pm)
        box, vals = [], []
        Dp = np.zeros(nv)
        self.treated = {}
        for name, pr in props.items():
            if not passive.get(name, False):
                continue
            if pr["limits"] is not None:
                box += [(pr["iv"], pr["iq"], KIND_LOWER), (pr["iv"], pr["iq"], KIND_UPPER)]
                vals += list(pr["limits"])
            if pr["friction"] > 0.0:
                box.append((pr["iv"], pr["iq"], KIND_FRICTION))
                vals.append(pr["friction"])
            Dp[pr["iv"]] += pr["damping"]
        self.props = props
        self.Dp = Dp
        src = getattr(model, "source", None)
        shapes = (read_shapes(model.urdf, pm, {w.name for w in model.wheels},
                              getattr(src, "root", None)) if body_contact else ())
        try:
            chain = KinematicChain(pm, sorted({s.joint_id for s in shapes})) if shapes else None
        except UnsupportedJoint as exc:
            warnings.warn(f"body contact: {exc}; no body contact", stacklevel=2)
            shapes, chain = (), None
        self.shapes = shapes
        links = []
        for s in shapes:
            if s.link not in links:
                links.append(s.link)
        self.body_names = tuple(links)
        body_slot = {}
        pts_i, pts_f, bod = [], [], []
        for s in shapes:
            b = links.index(s.link)
            body_slot[b] = int(chain.slot[sorted({x.joint_id for x in shapes}).index(s.joint_id)])
            for typ, c, a, r, k in _points(s):
                pts_i.append((b, typ))
                pts_f.append((*c, *a, r, k))
        for b, name in enumerate(links):
            jid = next(s.joint_id for s in shapes if s.link == name)
            mask = np.zeros(nv, np.int64)
            for j in pm.supports[jid]:
                if j > 0:
                    jm = pm.joints[j]
                    mask[jm.idx_v:jm.idx_v + jm.nv] = 1
            bod.append([body_slot[b], *mask])
        self.point_body = np.array([b for b, _ in pts_i], np.int64)
        ci = chain.ci if chain is not None else np.zeros((0, N_INT), np.int64)
        cf = chain.cf if chain is not None else np.zeros((0, N_FLOAT))
        n_box, n_pts, n_ch, n_bod = len(box), len(pts_i), ci.shape[0], len(links)
        self.n_box, self.n_pts, self.nv = n_box, n_pts, nv
        if plane:
            n0 = terrain.normal(np.zeros(1), np.zeros(1))[0]
            gx, gy = terrain.gradient(np.zeros(1), np.zeros(1))
            pl = [*n0, terrain.z0, gx[0], gy[0]]
        else:
            pl = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        self.plane = bool(plane)
        self.xi = np.concatenate([
            np.array([n_box, n_pts, n_ch, n_bod, int(plane), nv], np.int64),
            np.array(box, np.int64).reshape(-1), ci.reshape(-1),
            np.array(bod, np.int64).reshape(-1), np.array(pts_i, np.int64).reshape(-1)]).astype(np.int64)
        self.xf = np.concatenate([
            np.array([params.mu, params.k_n, params.d_n, params.k_t, 0.0, *pl, alpha]),
            np.array(vals, float), Dp, cf.reshape(-1), np.array(pts_f, float).reshape(-1)])
        self.n_work = work_size(nv, n_pts, n_box)
        self.active = bool(n_box or n_pts or np.any(Dp))

    def workspace(self, xw):
        """The views of a step's workspace (:func:`_wunpack`): p, depth, points, frames, forces
        (t, l, n), A_C, box μ, flags."""
        return _wunpack(xw, self.nv, self.n_pts, self.n_box)

    def body_state(self, xw) -> tuple[np.ndarray, np.ndarray]:
        """Per body: in contact (nb,) and the total contact force on it in world (nb, 3) [N], over
        the step whose workspace is ``xw`` (for the trace)."""
        _, depth, _, fr, frc, _, _, _ = self.workspace(xw)
        nb = len(self.body_names)
        inc = np.zeros(nb, dtype=bool)
        F = np.zeros((nb, 3))
        on = depth > 0.0
        np.logical_or.at(inc, self.point_body[on], True)
        np.add.at(F, self.point_body, np.einsum("iab,ib->ia", fr, frc))
        return inc, F

    def box_impulses(self, xw) -> np.ndarray:
        """μ of every box row (n_box,) over the step (0 for rows not in the solve), N·s or N·m·s."""
        return self.workspace(xw)[6].copy()

    def limit_of(self, name):
        pr = self.props.get(name)
        return None if pr is None else pr["limits"]


def _points(s: Shape):
    """(type, centre in the joint frame, axis, radius, k) of each contact point of a shape."""
    R, p = s.R, s.p
    z = np.zeros(3)
    if s.kind == "sphere":
        return [(PT_SPHERE, p, z, s.size[0], 0.0)]
    if s.kind == "box":
        e = np.asarray(s.size, float)
        out = []
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                for k in (-1, 0, 1):
                    if i == j == k == 0:
                        continue
                    out.append((PT_FIXED, p + R @ (e * np.array([i, j, k])), z, 0.0, 0.0))
        return out
    r, L = s.size
    a = R[:, 2]
    return [(PT_DISC, p + sgn * L * a, a, r, float(k)) for sgn in (-1.0, 1.0) for k in range(4)]


def work_size(nv, n_pts, n_box):
    return nv + n_pts * (1 + 3 + 9 + 3 + 3 * nv) + n_box + 2


# ------------------------------------------------------------------------------------ kernels
@njit
def _xunpack(xi, xf):
    n_box, n_pts, n_ch, n_bod, plane, nv = xi[0], xi[1], xi[2], xi[3], xi[4], xi[5]
    o = _XI_HEAD
    box = xi[o:o + 3 * n_box].reshape(n_box, 3)
    o += 3 * n_box
    ci = xi[o:o + N_INT * n_ch].reshape(n_ch, N_INT)
    o += N_INT * n_ch
    bod = xi[o:o + (1 + nv) * n_bod].reshape(n_bod, 1 + nv)
    o += (1 + nv) * n_bod
    pti = xi[o:o + 2 * n_pts].reshape(n_pts, 2)
    o = _XF_HEAD
    vals = xf[o:o + n_box]
    o += n_box
    Dp = xf[o:o + nv]
    o += nv
    cf = xf[o:o + N_FLOAT * n_ch].reshape(n_ch, N_FLOAT)
    o += N_FLOAT * n_ch
    ptf = xf[o:o + 8 * n_pts].reshape(n_pts, 8)
    return n_box, n_pts, plane != 0, box, ci, bod, pti, vals, Dp, cf, ptf


@njit
def _wunpack(xw, nv, n_pts, n_box):
    """The workspace: p (nv), depth (np), point (np, 3), frame (np, 3, 3) columns t l n, force
    (np, 3) in (t, l, n), A_C (3 np, nv), box μ (n_box), flags (2)."""
    o = 0
    p = xw[o:o + nv]
    o += nv
    depth = xw[o:o + n_pts]
    o += n_pts
    pts = xw[o:o + 3 * n_pts].reshape(n_pts, 3)
    o += 3 * n_pts
    fr = xw[o:o + 9 * n_pts].reshape(n_pts, 3, 3)
    o += 9 * n_pts
    frc = xw[o:o + 3 * n_pts].reshape(n_pts, 3)
    o += 3 * n_pts
    A_C = xw[o:o + 3 * n_pts * nv].reshape(3 * n_pts, nv)
    o += 3 * n_pts * nv
    mu_b = xw[o:o + n_box]
    o += n_box
    flags = xw[o:o + 2]
    return p, depth, pts, fr, frc, A_C, mu_b, flags


@njit
def body_anchors(q, xi, xf, anchors):
    """World anchors (np, 3) of the contact points (where the terrain is asked)."""
    n_box, n_pts, plane, box, ci, bod, pti, vals, Dp, cf, ptf = _xunpack(xi, xf)
    Mb = np.empty((ci.shape[0], 3, 4))
    fk_placements(q, ci, cf, Mb)
    for i in range(n_pts):
        s = bod[pti[i, 0], 0]
        for a in range(3):
            anchors[i, a] = (Mb[s, a, 0] * ptf[i, 0] + Mb[s, a, 1] * ptf[i, 1]
                             + Mb[s, a, 2] * ptf[i, 2] + Mb[s, a, 3])


@njit
def _geometry(q, v, J, nH, xi, xf, depth, pts, fr, A_C, inc):
    """Depth, point, frame of every contact point and, for those in contact, its 3 rows of A_C
    (module docstring).  Returns the number in contact."""
    n_box, n_pts, plane, box, ci, bod, pti, vals, Dp, cf, ptf = _xunpack(xi, xf)
    nv = J.shape[1]
    Mb = np.empty((ci.shape[0], 3, 4))
    fk_placements(q, ci, cf, Mb)
    n_in = 0
    for i in range(n_pts):
        b, typ = pti[i, 0], pti[i, 1]
        s = bod[b, 0]
        c = np.empty(3)
        for a in range(3):
            c[a] = (Mb[s, a, 0] * ptf[i, 0] + Mb[s, a, 1] * ptf[i, 1] + Mb[s, a, 2] * ptf[i, 2]
                    + Mb[s, a, 3])
        if plane:
            nx, ny, nz = xf[5], xf[6], xf[7]
            H = xf[8] + xf[9] * c[0] + xf[10] * c[1]
        else:
            nx, ny, nz, H = nH[i, 0], nH[i, 1], nH[i, 2], nH[i, 3]
        px, py, pz = c[0], c[1], c[2]
        if typ == PT_SPHERE:
            r = ptf[i, 6]
            px, py, pz = px - r * nx, py - r * ny, pz - r * nz
        elif typ == PT_DISC:
            ax = Mb[s, 0, 0] * ptf[i, 3] + Mb[s, 0, 1] * ptf[i, 4] + Mb[s, 0, 2] * ptf[i, 5]
            ay = Mb[s, 1, 0] * ptf[i, 3] + Mb[s, 1, 1] * ptf[i, 4] + Mb[s, 1, 2] * ptf[i, 5]
            az = Mb[s, 2, 0] * ptf[i, 3] + Mb[s, 2, 1] * ptf[i, 4] + Mb[s, 2, 2] * ptf[i, 5]
            na = nx * ax + ny * ay + nz * az
            dx, dy, dz = -nx + na * ax, -ny + na * ay, -nz + na * az   # −n off the axis
            nd = math.sqrt(dx * dx + dy * dy + dz * dz)
            if nd < 1e-9:                     # disc flat on the ground: a fixed radial direction
                dx, dy, dz = ay, -ax, 0.0
                if abs(dx) + abs(dy) < 1e-9:
                    dx, dy, dz = 0.0, az, -ay
                nd = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / nd, dy / nd, dz / nd
            ex, ey, ez = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx   # a × d
            k = int(ptf[i, 7])
            if k == 1:
                dx, dy, dz = ex, ey, ez
            elif k == 2:
                dx, dy, dz = -dx, -dy, -dz
            elif k == 3:
                dx, dy, dz = -ex, -ey, -ez
            r = ptf[i, 6]
            px, py, pz = px + r * dx, py + r * dy, pz + r * dz
        d = (c[0] - px) * nx + (c[1] - py) * ny + (H - pz) * nz
        depth[i] = d
        pts[i, 0], pts[i, 1], pts[i, 2] = px, py, pz
        tx, ty, tz = 1.0 - nx * nx, -nx * ny, -nx * nz
        nt = math.sqrt(tx * tx + ty * ty + tz * tz)
        if nt < 1e-6:
            tx, ty, tz = -ny * nx, 1.0 - ny * ny, -ny * nz
            nt = math.sqrt(tx * tx + ty * ty + tz * tz)
        tx, ty, tz = tx / nt, ty / nt, tz / nt
        lx, ly, lz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
        fr[i, 0, 0], fr[i, 1, 0], fr[i, 2, 0] = tx, ty, tz
        fr[i, 0, 1], fr[i, 1, 1], fr[i, 2, 1] = lx, ly, lz
        fr[i, 0, 2], fr[i, 1, 2], fr[i, 2, 2] = nx, ny, nz
        inc[i] = d > 0.0
        if not inc[i]:
            continue
        row = 3 * n_in
        for col in range(nv):
            if bod[b, 1 + col] == 0:
                A_C[row, col] = A_C[row + 1, col] = A_C[row + 2, col] = 0.0
                continue
            wx, wy, wz = J[3, col], J[4, col], J[5, col]
            Lx = J[0, col] - (py * wz - pz * wy)      # J_v − p × J_ω: the point's velocity
            Ly = J[1, col] - (pz * wx - px * wz)
            Lz = J[2, col] - (px * wy - py * wx)
            A_C[row, col] = tx * Lx + ty * Ly + tz * Lz
            A_C[row + 1, col] = lx * Lx + ly * Ly + lz * Lz
            A_C[row + 2, col] = nx * Lx + ny * Ly + nz * Lz
        n_in += 1
    return n_in


@njit
def damp(v, xi, xf, f, D):
    """Joint damping taken implicitly: f −= d v, D += d (module docstring)."""
    nv = xi[5]
    o = _XF_HEAD + xi[0]
    for j in range(nv):
        d = xf[o + j]
        if d != 0.0:
            f[j] -= d * v[j]
            D[j] += d


@njit
def _solve_sub(S, idx, n_idx, B):
    """B ← (S[idx, idx] + ε I)⁻¹ B (S not modified).  False if singular."""
    Ssub = np.empty((n_idx, n_idx))
    for a in range(n_idx):
        for b in range(n_idx):
            Ssub[a, b] = S[idx[a], idx[b]]
    return small_solve(Ssub, B)


@njit(inline=True)
def _box_candidates(q, v, h, box, vals, cand):
    """The box rows in this step's solve: every friction row, and the limit rows whose gap is
    below LIMIT_ZONE plus twice the step's travel.  Returns their number (indices in cand)."""
    nB = 0
    for k in range(box.shape[0]):
        iv, iq, kind = box[k, 0], box[k, 1], box[k, 2]
        g = q[iq] - vals[k] if kind == KIND_LOWER else vals[k] - q[iq]
        if kind == KIND_FRICTION or g < 2.0 * h * abs(v[iv]) + LIMIT_ZONE:
            cand[nB] = k
            nB += 1
    return nB


@njit(inline=True)
def _stack_rows(q, h, alpha, A_J, b_J, box, vals, cand, nB, A_C, nC, A, bb, lo, hi):
    """Â = [A_J; box rows; body rows], targets b̂ and the box rows' impulse bounds."""
    nJ = A_J.shape[0]
    copy2(A[:nJ], A_J)
    copy1(bb[:nJ], b_J)
    for a in range(nB):
        k = cand[a]
        iv, iq, kind = box[k, 0], box[k, 1], box[k, 2]
        r_ = nJ + a
        if kind == KIND_FRICTION:                  # |μ| ≤ h F on q̇ = 0
            A[r_, iv] = 1.0
            lo[r_], hi[r_] = -h * vals[k], h * vals[k]
        else:                                      # μ ≥ 0 on ±q̇ ≥ −g/h (or −α g/h past it)
            sgn = 1.0 if kind == KIND_LOWER else -1.0
            g = sgn * (q[iq] - vals[k])
            A[r_, iv] = sgn
            bb[r_] = -g / h if g >= 0.0 else min(-alpha * g / h, LIMIT_RECOVERY_MAX)
            lo[r_], hi[r_] = 0.0, np.inf
    copy2(A[nJ + nB:], A_C[:nC])


@njit(inline=True)
def _schur_all(M, nle, f, D, h, A_w, lam_w, G, use_G, sup, A, bb, v):
    """S = Â M̃⁻¹ Âᵀ and g = b̂ − Â v − Â M̃⁻¹ r, with M̃ and r as the KKT solve forms them.
    Returns (ok, S, g)."""
    n, m = M.shape[0], A.shape[0]
    Mt = np.empty((n, n))
    r = np.empty(n)
    assemble(M, nle, f, D, h, Mt, r)
    sym = True
    if use_G:
        sym = add_G(Mt, A_w, G, sup, h)
    add_AwT_lam(r, A_w, lam_w, h)
    piv = np.empty(n, np.int64)
    kind_f = factor(Mt, sym, piv)
    S = np.empty((m, m))
    g2 = np.empty((m, 1))
    if kind_f == 0:
        return False, S, g2[:, 0]
    X = np.empty((n, 1 + m))
    copy1(X[:, 0], r)
    copy2(X[:, 1:], A.T)
    fsolve(Mt, kind_f, piv, X)
    _schur_solve(X, A, bb, v, S, g2)
    return True, S, g2[:, 0]


@njit(inline=True)
def _equality_rhs(S, g_, st, mu, n0, nB, nC, idxE, nE, gE):
    """gE = [g_E − S_EK μ_K, S_EC] over the equality rows E (joint rows and free box rows; the
    clamped box rows K carry their bound μ_K), before S_EE⁻¹ is applied."""
    for a in range(nE):
        e = idxE[a]
        s_ = g_[e]
        for k in range(n0, n0 + nB):
            if st[k] != 0:
                s_ -= S[e, k] * mu[k]
        gE[a, 0] = s_
        for cc in range(nC):
            gE[a, 1 + cc] = S[e, n0 + nB + cc]


@njit(inline=True)
def _body_delassus(S, g_, st, mu, n0, nB, nC, idxE, nE, gE, W, u_free):
    """W = S_CC − S_CE S_EE⁻¹ S_EC and u_free = −g_C + S_CK μ_K + S_CE S_EE⁻¹ (g_E − S_EK μ_K)
    (gE already multiplied by S_EE⁻¹), W symmetrised."""
    c0 = n0 + nB
    for a in range(nC):
        ra = c0 + a
        s_ = -g_[ra]
        for k in range(n0, c0):
            if st[k] != 0:
                s_ += S[ra, k] * mu[k]
        for e in range(nE):
            s_ += S[ra, idxE[e]] * gE[e, 0]
        u_free[a // 3, a % 3] = s_
        for b2 in range(nC):
            w_ = S[ra, c0 + b2]
            for e in range(nE):
                w_ -= S[ra, idxE[e]] * gE[e, 1 + b2]
            W[a, b2] = w_
    for a in range(nC):
        for b2 in range(a + 1, nC):
            s_ = 0.5 * (W[a, b2] + W[b2, a])
            W[a, b2] = s_
            W[b2, a] = s_


@njit
def _body_solve(S, g_, st, mu, n0, nB, nC, idxE, nE, gE, W, u_free, z, inc_c, delta, s_dir, h, xf,
                x, act, mode):
    """The body points' rows of one pass of the box active set: their Delassus operator, the
    coulomb law's own active set on it, μ_C = h x.  Returns False if that solve failed."""
    _body_delassus(S, g_, st, mu, n0, nB, nC, idxE, nE, gE, W, u_free)
    ns, _fb = _coulomb_iterate(W, u_free, z, inc_c, delta, s_dir.copy(), h, xf[0], xf[1], xf[2],
                               xf[3], xf[4], BODY_MAX_ITER, BODY_SLIP_TOL, BODY_DIR_TOL, x, act,
                               mode)
    if ns < 0:
        return False
    for i in range(x.shape[0]):
        if not act[i]:
            x[i, 0] = x[i, 1] = x[i, 2] = 0.0
        for a in range(3):
            mu[n0 + nB + 3 * i + a] = h * x[i, a]
    return True


@njit
def _no_body_solve(S, g_, st, mu, n0, nB, nC, idxE, nE, gE, W, u_free, z, inc_c, delta, s_dir, h,
                   xf, x, act, mode):
    return True


@njit
def _no_geometry(q, v, J, nH, xi, xf, depth, pts, fr, A_C, inc):
    return 0


@njit(inline=True)
def _box_update(S, g_, st, mu, lo, hi, n0, nB):
    """Dantzig's step of the box LCP: a free row past a bound clamps to it; a clamped row whose
    velocity w = (S μ − g)_k points back into the bound is freed.  Returns whether any changed."""
    m = S.shape[0]
    changed = False
    for k in range(n0, n0 + nB):
        if st[k] == 0:
            if mu[k] < lo[k] - BOX_TOL:
                st[k] = 1
                changed = True
            elif mu[k] > hi[k] + BOX_TOL:
                st[k] = 2
                changed = True
        else:
            w = -g_[k]
            for j in range(m):
                w += S[k, j] * mu[j]
            if (st[k] == 1 and w < -BOX_TOL) or (st[k] == 2 and w > BOX_TOL):
                st[k] = 0
                changed = True
    return changed


def _extras_stage(q, v, M, nle, f, D, h, A_w, lam_w, G, use_G, sup, A_J, b_J, J, nH, xi, xf,
                  bst, xw):
    """The box rows and the body contacts of one step (module docstring).  Writes the impulse p,
    the per-point geometry and forces, the box μ into ``xw``; returns 0, or 1 if singular.
    ``xw`` flags[0] = 1 when p ≠ 0 (the caller then adds p/h to f).

    A template (:func:`contact_laws._jit.specialise`): :data:`extras_stage` with the body points (GEOMETRY,
    BODY_SOLVE), :data:`extras_stage_box` for a model without any, which then compiles none of
    their kernels (a fifth of a first run's compile time)."""
    n_box, n_pts, plane, box, ci, bod, pti, vals, Dp, cf, ptf = _xunpack(xi, xf)
    n = M.shape[0]
    nJ = A_J.shape[0]
    p, depth, pts, fr, frc, A_C, mu_b, flags = _wunpack(xw, n, n_pts, n_box)
    p[:] = 0.0
    frc[:, :] = 0.0
    mu_b[:] = 0.0
    flags[0] = 0.0
    inc = np.zeros(n_pts, np.bool_)
    n_in = GEOMETRY(q, v, J, nH, xi, xf, depth, pts, fr, A_C, inc) if n_pts else 0
    cand = np.empty(n_box, np.int64)
    nB = _box_candidates(q, v, h, box, vals, cand)
    if nB == 0 and n_in == 0:
        return 0
    nC = 3 * n_in
    m = nJ + nB + nC
    A = np.zeros((m, n))
    bb = np.zeros(m)
    lo = np.zeros(m)
    hi = np.zeros(m)
    _stack_rows(q, h, xf[11], A_J, b_J, box, vals, cand, nB, A_C, nC, A, bb, lo, hi)
    ok, S, g_ = _schur_all(M, nle, f, D, h, A_w, lam_w, G, use_G, sup, A, bb, v)
    if not ok:
        return 1
    # box states: 0 free (equality), 1 at lo, 2 at hi; limits start at lo (μ = 0), friction free
    st = np.zeros(m, np.int64)
    for a in range(nB):
        st[nJ + a] = 0 if box[cand[a], 2] == KIND_FRICTION else 1
    mu = np.zeros(m)
    x = np.zeros((n_in, 3))
    delta = np.zeros((n_in, 2))
    s_dir = np.zeros((n_in, 2))
    z = np.empty(n_in)
    c = 0
    for i in range(n_pts):                     # the points in contact, with their anchors
        if inc[i]:
            delta[c, 0], delta[c, 1] = bst[i, 0], bst[i, 1]
            s_dir[c, 0], s_dir[c, 1] = bst[i, 2], bst[i, 3]
            z[c] = depth[i]
            c += 1
    inc_c = np.ones(n_in, np.bool_)
    act = np.empty(n_in, np.bool_)
    mode = np.empty(n_in, np.int64)
    idxE = np.empty(nJ + nB, np.int64)
    W = np.empty((nC, nC))
    u_free = np.empty((n_in, 3))
    for _ in range(BOX_ITER):
        nE = 0
        for k in range(nJ + nB):
            if st[k] == 0:
                idxE[nE] = k
                nE += 1
        for k in range(nJ, nJ + nB):
            mu[k] = lo[k] if st[k] == 1 else (hi[k] if st[k] == 2 else 0.0)
        gE = np.empty((nE, 1 + nC))
        _equality_rhs(S, g_, st, mu, nJ, nB, nC, idxE, nE, gE)
        if nE and not _solve_sub(S, idxE, nE, gE):
            return 1
        if n_in and not BODY_SOLVE(S, g_, st, mu, nJ, nB, nC, idxE, nE, gE, W, u_free, z, inc_c,
                                   delta, s_dir, h, xf, x, act, mode):
            return 1
        for a in range(nE):                    # μ_E = S_EE⁻¹ (g_E − S_EK μ_K − S_EC μ_C)
            s_ = gE[a, 0]
            for cc in range(nC):
                s_ -= gE[a, 1 + cc] * mu[nJ + nB + cc]
            mu[idxE[a]] = s_
        if not _box_update(S, g_, st, mu, lo, hi, nJ, nB):
            break
    # p = Σ a_k μ_k over the box and body rows (the joint rows are the KKT solve's)
    nz = False
    for a in range(nB):
        k = nJ + a
        mu_b[cand[a]] = mu[k]
        if mu[k] != 0.0:
            nz = True
            p[box[cand[a], 0]] += A[k, box[cand[a], 0]] * mu[k]
    c = 0
    for i in range(n_pts):
        if inc[i]:
            for a in range(3):
                frc[i, a] = x[c, a]
                mu_k = mu[nJ + nB + 3 * c + a]
                if mu_k != 0.0:
                    nz = True
                    for j in range(n):
                        p[j] += A[nJ + nB + 3 * c + a, j] * mu_k
            c += 1
    flags[0] = 1.0 if nz else 0.0
    return 0


@njit
def add_impulse(f, xw, h, nv):
    """f += p/h when the stage produced an impulse (flags[0])."""
    o_flag = xw.shape[0] - 2
    if xw[o_flag] != 0.0:
        for j in range(nv):
            f[j] += xw[j] / h


def _extras_finish(v_next, h, xi, xf, xw, bst, bst_next, tau, power):
    """τ without the stage's impulse and the damping; the body points' anchors advanced with the
    coulomb law's rule (:func:`_body_advance`; BODY_ADVANCE of the template).  Returns τ·v_{k+1}."""
    n_box, n_pts, plane, box, ci, bod, pti, vals, Dp, cf, ptf = _xunpack(xi, xf)
    nv = v_next.shape[0]
    p, depth, pts, fr, frc, A_C, mu_b, flags = _wunpack(xw, nv, n_pts, n_box)
    fix = flags[0] != 0.0
    for j in range(nv):
        if Dp[j] != 0.0:
            fix = True
    if fix:
        power = 0.0
        for j in range(nv):
            tau[j] += Dp[j] * v_next[j] - (p[j] / h if flags[0] != 0.0 else 0.0)
            power += tau[j] * v_next[j]
    n_in = 0
    for i in range(n_pts):
        if depth[i] > 0.0:
            n_in += 1
    for i in range(n_pts):
        for a in range(4):
            bst_next[i, a] = 0.0
    if n_in:
        BODY_ADVANCE(v_next, h, xf, bst, bst_next, n_pts, n_in, depth, frc, A_C)
    return power


@njit
def _body_advance(v_next, h, xf, bst, bst_next, n_pts, n_in, depth, frc, A_C):
    """The stick anchors of the n_in body points in contact, advanced by the coulomb law's rule
    (:func:`contact_laws.simple._coulomb_advance_kernel`)."""
    nv = v_next.shape[0]
    delta = np.empty((n_in, 2))
    u = np.zeros((n_in, 3))
    lam = np.empty((n_in, 3))
    inc = np.ones(n_in, np.bool_)
    c = 0
    for i in range(n_pts):
        if depth[i] > 0.0:
            delta[c, 0], delta[c, 1] = bst[i, 0], bst[i, 1]
            for a in range(3):
                s_ = 0.0
                for j in range(nv):
                    s_ += A_C[3 * c + a, j] * v_next[j]
                u[c, a] = s_
                lam[c, a] = frc[i, a]
            c += 1
    dnew, sdir, ok = _coulomb_advance_kernel(delta, u, lam, inc, h, xf[0], xf[3])
    c = 0
    for i in range(n_pts):
        if depth[i] > 0.0:
            if lam[c, 2] > 0.0:
                bst_next[i, 0], bst_next[i, 1] = dnew[c, 0], dnew[c, 1]
                bst_next[i, 2], bst_next[i, 3] = sdir[c, 0], sdir[c, 1]
            c += 1


@njit
def _no_body_advance(v_next, h, xf, bst, bst_next, n_pts, n_in, depth, frc, A_C):
    pass


extras_stage = specialise(_extras_stage, "extras_stage", GEOMETRY=_geometry,
                          BODY_SOLVE=_body_solve)
extras_stage_box = specialise(_extras_stage, "extras_stage_box", GEOMETRY=_no_geometry,
                              BODY_SOLVE=_no_body_solve)
extras_finish = specialise(_extras_finish, "extras_finish", BODY_ADVANCE=_body_advance)
extras_finish_box = specialise(_extras_finish, "extras_finish_box", BODY_ADVANCE=_no_body_advance)


def deepest_point(sim, q) -> float:
    """The largest depth below the terrain of any body point at q (m; negative: all clear)."""
    ex = sim.extras
    if not ex.n_pts:
        return -np.inf
    nH = np.zeros((ex.n_pts, 4))
    if not ex.plane:
        anchors = np.empty((ex.n_pts, 3))
        body_anchors(q, ex.xi, ex.xf, anchors)
        nH[:, :3] = sim.terrain.normal(anchors[:, 0], anchors[:, 1])
        nH[:, 3] = sim.terrain.height(anchors[:, 0], anchors[:, 1])
    nv = sim.model.nv
    depth, pts = np.empty(ex.n_pts), np.empty((ex.n_pts, 3))
    fr, A_C = np.empty((ex.n_pts, 3, 3)), np.empty((3 * ex.n_pts, nv))
    _geometry(np.ascontiguousarray(q, float), np.zeros(nv), np.zeros((6, nv)), nH, ex.xi, ex.xf,
              depth, pts, fr, A_C, np.zeros(ex.n_pts, np.bool_))
    return float(depth.max())


def clear_of_terrain(sim, q, margin: float = 0.0):
    """q with a floating base raised (along z) until no body point is below the terrain: a rover
    whose caster or belly reaches lower than its wheels starts touching, not buried (a buried
    point's stiff spring would launch it).  Returns (q, how much it was raised, m)."""
    q = np.array(q, dtype=float)
    raised = 0.0
    if not sim.model.floating:
        return q, raised
    for _ in range(4):
        dz = deepest_point(sim, q) + margin
        if not dz > 1e-12:
            break
        q[2] += dz
        raised += dz
    return q, raised


# ------------------------------------------------------------------------- reports of a run
def joint_lines(sim) -> list[str]:
    """One line per movable joint that is not a wheel: how the step treats it (``rover-sim run``)."""
    m = sim.model
    ex = sim.extras
    wheels = {w.joint for w in m.wheels}
    mimic = {mm.joint: mm.mimicked for mm in m.mimics}
    driven = {}
    for c in sim.commands:
        for j in c.joints:
            driven[j] = c.kind
    out = []
    for name, pr in ex.props.items():
        if name in wheels:
            continue
        unit = "m" if pr["kind"] == "prismatic" else "rad"
        mode = sim.joint_modes.get(name, "passive")
        lim = pr["limits"]
        what = []
        if name in mimic:
            what.append(f"mimics {mimic[name]} (a row)")
        kind = driven.get(name)
        if kind == "hold":
            what.append("held at its initial position (a hold row)")
        elif kind is not None:
            what.append(f"driven by a {kind} command")
        if mode == "passive":
            what.append("limits " + (f"[{lim[0]:g}, {lim[1]:g}] {unit} enforced" if lim else "none"))
            if pr["damping"] or pr["friction"]:
                what.append(f"damping {pr['damping']:g}, friction {pr['friction']:g}")
            if kind is None and name not in mimic:
                what.insert(0, "passive (moves under the loads)")
        elif mode == "free":
            what.append("free (URDF limits, damping and friction ignored)")
        out.append(f"  joint  {name:<24} {pr['kind']:<10} " + "; ".join(what))
    return out


def limit_warnings(sim, trace, fraction: float = 0.5, tol: float = 1e-3) -> list[str]:
    """A joint whose position sits within ``tol`` (rad or m) of a limit in more than ``fraction``
    of the recorded samples (a run that leans on a stop, not one that touches it)."""
    q = trace.channels["q"]
    out = []
    if len(q) == 0:
        return out
    for name, pr in sim.extras.props.items():
        lim = pr["limits"]
        if lim is None or sim.joint_modes.get(name) != "passive":
            continue
        qj = q[:, pr["iq"]]
        for side, val in (("lower", lim[0]), ("upper", lim[1])):
            share = float(np.mean(np.abs(qj - val) <= tol))
            if share > fraction:
                out.append(f"joint '{name}' sat at its {side} limit {val:g} for {100 * share:.0f} % "
                           "of the run")
    return out


def body_warnings(trace, sim=None, fraction: float = 0.05) -> list[str]:
    """A body other than a wheel touching the ground in more than ``fraction`` of the samples:
    a belly high-centred, an arm dragging (a body whose shapes are all spheres, a caster, is
    expected to and is not reported when ``sim`` is given)."""
    ch = trace.channels
    out = []
    if "body_in_contact" not in ch or not len(ch["time"]):
        return out
    t = ch["time"]
    casters = set()
    if sim is not None:
        kinds = {}
        for sh in sim.extras.shapes:
            kinds.setdefault(sh.link, set()).add(sh.kind)
        casters = {k for k, v in kinds.items() if v == {"sphere"}}
    for b, name in enumerate(trace.body_names):
        if name in casters:
            continue
        on = ch["body_in_contact"][:, b]
        share = float(on.mean())
        if share > fraction:
            k = int(np.argmax(on))
            load = float(np.mean(np.linalg.norm(ch["body_force"][on, b], axis=1)))
            msg = (f"body '{name}' touched the ground in {100 * share:.0f} % of the run (from "
                   f"t = {t[k]:.2f} s, mean contact force {load:.1f} N)")
            tail = t >= t[0] + 0.75 * (t[-1] - t[0])
            moved = np.ptp(ch["base_position"][tail, :2], axis=0).max() if tail.any() else 0.0
            if on[tail].all() and moved < 0.01:
                msg += f"; the rover stopped on it (moved {moved * 1e3:.1f} mm in the last quarter): high-centred"
            out.append(msg)
    return out


# The KKT pieces this stage shares with the step; imported last because rover_sim.step imports
# this module at its end (either may be imported first).
from .step import _schur_solve, add_AwT_lam, add_G, assemble, small_solve  # noqa: E402
